//! `redmotion demo`: the first thing a new user runs. Generates a synthetic world (train,
//! validation and held-out splits), trains a small RedMotion (variant A, or with `--variant b`
//! the tra-dec variant B) on the CPU for a fixed number of steps, evaluates it and two
//! baselines on the held-out split with the official WOMD metrics, renders held-out scenes with
//! its predictions, and writes `report.json`.
//!
//! The baselines: constant velocity (one mode) and the multimodal kinematic baseline (six
//! manoeuvres scored by a fixed prior), so that six modes alone cannot explain the model's
//! K = 6 numbers; the most confident mode of each (K = 1) is scored too.
//!
//! The validation split picks the best checkpoint; the held-out split is only used for the
//! final numbers, so they are not tuned on. Training is bounded by a step budget (the minutes
//! are only a guard), so the same seed and thread count give the same report everywhere, apart
//! from its `timing` section.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use predict::evaluate::Evaluation;
use predict::{ConstantVelocity, KinematicModes, Predictor};
use scene::Scenario;
use serde_json::json;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (data, training run, pictures, report.json).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Training steps (default: the preset's `limits.max_steps`, 6000 for variant A and 700
    /// for B: 7 to 11 and 4 to 7 minutes on a 2-core VM); the cosine schedule's `t_max` follows
    /// unless `--set schedule.t_max=...` is given.
    #[arg(long)]
    pub steps: Option<u64>,
    /// A guard on the training time in minutes: a run stopped by it is not reproducible (the
    /// report says so).
    #[arg(long, default_value_t = 30.0)]
    pub max_minutes: f64,
    /// Synthetic training scenes.
    #[arg(long, default_value_t = 400)]
    pub train_scenes: usize,
    /// Synthetic validation scenes (best-checkpoint selection).
    #[arg(long, default_value_t = 40)]
    pub val_scenes: usize,
    /// Synthetic held-out scenes (the reported metrics). 400 scenes hold about 35 cyclists and
    /// 450 pedestrians to predict (100 held 9 and 115): each class is a third of the metrics'
    /// mean, so fewer scenes make the report a matter of luck.
    #[arg(long, default_value_t = 400)]
    pub heldout_scenes: usize,
    /// Held-out scenes rendered with predictions.
    #[arg(long, default_value_t = 4)]
    pub render: usize,
    /// World seed (the splits use disjoint scene indices of one world).
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Which RedMotion: `a` (mlp-dec, preset demo-small) or `b` (tra-dec, preset
    /// demo-small-b).
    #[arg(long, value_enum, default_value_t = DemoVariant::A)]
    pub variant: DemoVariant,
    /// Training configuration: a preset name or a TOML file (default: the variant's demo
    /// preset).
    #[arg(long)]
    pub config: Option<String>,
    /// Overrides of the training configuration, `key=value` (repeatable).
    #[arg(long = "set")]
    pub sets: Vec<String>,
}

/// The network the demo trains.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoVariant {
    /// Variant A (mlp-dec).
    A,
    /// Variant B (tra-dec).
    B,
}

impl DemoVariant {
    fn preset(self) -> &'static str {
        match self {
            DemoVariant::A => "demo-small",
            DemoVariant::B => "demo-small-b",
        }
    }
}

/// One split of the synthetic world written as WOMD Scenario shards.
struct Split {
    name: &'static str,
    dir: PathBuf,
    first: u64,
    count: usize,
}

fn write_split(world: &synth::SynthConfig, seed: u64, split: &Split) -> Result<Vec<Scenario>> {
    // Scenes `first..first+count` of the world; written so that users can inspect, render
    // and evaluate them with the other commands.
    std::fs::create_dir_all(&split.dir)
        .with_context(|| format!("creating {}", split.dir.display()))?;
    let scenes: Vec<Scenario> = (0..split.count as u64)
        .map(|i| synth::generate_scenario(world, seed, split.first + i))
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("generating the {} split", split.name))?;
    let path = split.dir.join(format!("{}.tfrecord", split.name));
    scene::womd::write_scenarios(&path, &scenes)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(scenes)
}

/// The held-out metrics of one predictor: K = 6 (the challenge) and its most confident mode
/// alone (K = 1).
struct Scored {
    six: Evaluation,
    top1: Evaluation,
}

/// WOMD metrics of `predictor` on the held-out scenes, and its forecasts.
fn evaluate_on(
    predictor: &dyn Predictor,
    scenes: &[Scenario],
) -> Result<(Scored, Vec<predict::SceneForecast>)> {
    let config = metrics::MotionMetricsConfig::challenge();
    let (six, forecasts) = predict::evaluate::evaluate(predictor, scenes, &config, &mut |_| {})?;
    // Modes are sorted by confidence, and only the first `max_predictions` count.
    let top1_config = metrics::MotionMetricsConfig {
        max_predictions: 1,
        ..config
    };
    let mut top1 = predict::evaluate::Evaluator::new(&top1_config, false)?;
    top1.add_forecasts(scenes, forecasts.clone())?;
    Ok((
        Scored {
            six,
            top1: top1.finish(),
        },
        forecasts,
    ))
}

fn summary_json(s: &Scored) -> serde_json::Value {
    json!({
        "min_ade": s.six.min_ade(),
        "min_fde": s.six.min_fde(),
        "miss_rate": s.six.miss_rate(),
        "map": s.six.map(),
        "soft_map": s.six.soft_map(),
        "top1_min_ade": s.top1.min_ade(),
        "top1_min_fde": s.top1.min_fde(),
        "metrics": s.six.to_json(),
        "top1_metrics": s.top1.to_json(),
    })
}

/// The demo's claim: at K = 6 the model's minADE is at most this share of the multimodal
/// kinematic baseline's, and its most confident mode beats constant velocity.
const MULTIMODAL_RATIO_TARGET: f64 = 0.7;

fn rel(out: &Path, p: &Path) -> String {
    p.strip_prefix(out).unwrap_or(p).display().to_string()
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let out = args.out.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let world = synth::SynthConfig::default();

    // 1. The synthetic world: disjoint scene ranges for the three splits.
    let splits = [
        Split {
            name: "train",
            dir: out.join("data/train"),
            first: 0,
            count: args.train_scenes,
        },
        Split {
            name: "val",
            dir: out.join("data/val"),
            first: args.train_scenes as u64,
            count: args.val_scenes,
        },
        Split {
            name: "heldout",
            dir: out.join("data/heldout"),
            first: (args.train_scenes + args.val_scenes) as u64,
            count: args.heldout_scenes,
        },
    ];
    eprintln!(
        "[1/5] synthetic world: {} train, {} validation, {} held-out scenes -> {}",
        args.train_scenes,
        args.val_scenes,
        args.heldout_scenes,
        out.join("data").display()
    );
    let mut written = Vec::new();
    for s in &splits {
        written.push(write_split(&world, args.seed, s)?);
    }
    let heldout = written.pop().unwrap_or_default();
    let synth_s = started.elapsed().as_secs_f64();

    // 2. Training, bounded in time.
    let config_name = args
        .config
        .clone()
        .unwrap_or_else(|| args.variant.preset().to_string());
    let mut config =
        train::TrainConfig::from_name_or_file(&config_name)?.with_overrides(&args.sets)?;
    if let Some(steps) = args.steps {
        config.limits.max_steps = Some(steps);
        // The presets' cosine spans their step budget; another budget gets one that spans it
        // too, unless the schedule is set explicitly.
        if !args
            .sets
            .iter()
            .any(|s| s.trim_start().starts_with("schedule.t_max"))
        {
            config.schedule.t_max = steps;
        }
    }
    let Some(steps) = config.limits.max_steps else {
        anyhow::bail!(
            "the configuration {config_name} sets no limits.max_steps; give --steps (the demo \
             trains for a step budget)"
        );
    };
    config.limits.epochs = None;
    config.limits.max_minutes = Some(args.max_minutes);
    let expected = match args.variant {
        DemoVariant::A => "a",
        DemoVariant::B => "b",
    };
    if config.variant() != expected {
        anyhow::bail!(
            "--variant {expected} but the configuration {config_name} trains variant {}",
            config.variant()
        );
    }
    let run_dir = out.join("run");
    // Training reads the shards just written (the same path a user's data takes).
    let shard = |split: &Split| vec![split.dir.join(format!("{}.tfrecord", split.name))];
    let data = train::TrainData {
        train: train::DataSource::Shards(shard(&splits[0])),
        val: Some(train::DataSource::Shards(shard(&splits[1]))),
    };
    if run_dir.exists() {
        std::fs::remove_dir_all(&run_dir)
            .with_context(|| format!("removing the previous run {}", run_dir.display()))?;
    }
    eprintln!(
        "[2/5] training {} ({}) for {steps} steps (guard: {:.0} min) -> {}",
        config.preset,
        config.variant(),
        args.max_minutes,
        run_dir.display()
    );
    let summary =
        train::run(&config, &data, &run_dir, &train::RunOptions::default()).context("training")?;
    let reproducible = summary.stop == train::StopReason::MaxSteps;
    if !reproducible {
        eprintln!(
            "warning: training stopped at step {} of {steps} ({:?}): this report depends on the \
             machine's speed",
            summary.steps, summary.stop
        );
    }

    // 3. Held-out evaluation of the best checkpoint and of the baseline.
    eprintln!(
        "[3/5] evaluating on {} held-out scenes (WOMD metrics)",
        heldout.len()
    );
    // The run's best checkpoint, through the same loader as `eval` and `predict`.
    let predictor = crate::predictors::load_predictor(
        &run_dir,
        None,
        64,
        model::device::DeviceSpec::Cpu,
        model::precision::Precision::F32,
    )?;
    let (model_eval, forecasts) = evaluate_on(predictor.as_ref(), &heldout)?;
    let (cv_eval, _) = evaluate_on(&ConstantVelocity::default(), &heldout)?;
    let (kin_eval, _) = evaluate_on(&KinematicModes::default(), &heldout)?;
    let ratio = model_eval.six.min_ade() / kin_eval.six.min_ade();
    let top1_beats_cv = model_eval.top1.min_ade() < cv_eval.six.min_ade();
    let learned = ratio <= MULTIMODAL_RATIO_TARGET && top1_beats_cv;

    // 4. Pictures of held-out scenes with the model's predictions.
    eprintln!(
        "[4/5] rendering {} held-out scenes",
        args.render.min(heldout.len())
    );
    let render_dir = out.join("render");
    std::fs::create_dir_all(&render_dir)?;
    let metrics_config = metrics::MotionMetricsConfig::challenge();
    let mut pictures = Vec::new();
    for (s, f) in heldout.iter().zip(&forecasts).take(args.render) {
        let p = f.to_womd(&metrics_config)?;
        let path = render_dir.join(format!("{}.png", s.id));
        // Confidences are on the colour bar; per-mode labels clutter a scene with 8 targets.
        let opts = render::SceneRender {
            label_confidences: false,
            ..Default::default()
        };
        render::write_scene(&path, s, Some(&p), &opts)
            .with_context(|| format!("rendering {}", path.display()))?;
        pictures.push(path);
    }

    // 5. The report: everything but `timing` is a function of the arguments and the thread
    // count.
    let total_s = started.elapsed().as_secs_f64();
    let report = json!({
        "out_dir": out,
        "synthetic_world": {
            "seed": args.seed,
            "train_scenes": args.train_scenes,
            "val_scenes": args.val_scenes,
            "heldout_scenes": args.heldout_scenes,
            "data_dir": out.join("data"),
        },
        "training": {
            "run_dir": summary.run_dir,
            "variant": config.variant(),
            "preset": config.preset,
            "parameters": summary.num_params,
            "step_budget": steps,
            "steps": summary.steps,
            "samples": summary.samples,
            "stop": summary.stop,
            "reproducible": reproducible,
            "threads": rayon::current_num_threads(),
            "best": summary.best,
            "curve_png": summary.curve_png,
        },
        "model": summary_json(&model_eval),
        "model_fallbacks": predictor.fallbacks(),
        "constant_velocity": summary_json(&cv_eval),
        "multimodal_baseline": summary_json(&kin_eval),
        "min_ade_ratio_to_multimodal": ratio,
        "ratio_target": MULTIMODAL_RATIO_TARGET,
        "top1_min_ade_below_constant_velocity": top1_beats_cv,
        "learned": learned,
        "renders": pictures,
        "timing": {
            "wall_s": total_s,
            "generate_s": synth_s,
            "training_wall_s": summary.wall_s,
            "samples_per_s": summary.samples_per_s,
            "steps_per_s": summary.steps_this_run as f64 / summary.wall_s.max(1e-9),
        },
    });
    let report_path = out.join("report.json");
    std::fs::write(&report_path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", report_path.display()))?;

    let mut text = String::new();
    text.push_str(&format!(
        "\nredmotion demo: {:.1} min in all ({:.1} min training, {} steps, {:.1} {}/s, {} parameters)\n\n",
        total_s / 60.0,
        summary.wall_s / 60.0,
        summary.steps,
        summary.samples_per_s,
        // A variant-B sample is a scene of 8 targets.
        if config.variant() == "b" { "scenes" } else { "samples" },
        summary.num_params
    ));
    text.push_str(&format!(
        "held-out split ({} scenes), WOMD metrics, mean over the breakdowns:\n",
        heldout.len()
    ));
    text.push_str(&format!(
        "{:25}{:-^44}  {:-^16}\n",
        "", " K = 6 ", " K = 1 "
    ));
    text.push_str(&format!(
        "{:25}{:>7}  {:>7}  {:>9}  {:>5}  {:>8}  {:>7}  {:>7}\n",
        "", "minADE", "minFDE", "miss rate", "mAP", "soft mAP", "minADE", "minFDE"
    ));
    let model_name = format!("RedMotion ({})", config.preset);
    for (name, e) in [
        (model_name.as_str(), &model_eval),
        ("constant velocity", &cv_eval),
        ("kinematic, 6 modes", &kin_eval),
    ] {
        text.push_str(&format!(
            "  {name:<22} {:>7.3}  {:>7.3}  {:>9.3}  {:>5.3}  {:>8.3}  {:>7.3}  {:>7.3}\n",
            e.six.min_ade(),
            e.six.min_fde(),
            e.six.miss_rate(),
            e.six.map(),
            e.six.soft_map(),
            e.top1.min_ade(),
            e.top1.min_fde(),
        ));
    }
    text.push_str(&format!(
        "\nK = 6 minADE ratio model / kinematic baseline: {ratio:.3} ({} the {MULTIMODAL_RATIO_TARGET} target)\n\
         K = 1 minADE model {:.3} vs constant velocity {:.3} ({})\n\n",
        if ratio <= MULTIMODAL_RATIO_TARGET { "meets" } else { "MISSES" },
        model_eval.top1.min_ade(),
        cv_eval.six.min_ade(),
        if top1_beats_cv { "below" } else { "NOT below" },
    ));
    text.push_str(&format!("  data        {}\n", rel(&out, &out.join("data"))));
    text.push_str(&format!("  run         {}\n", rel(&out, &summary.run_dir)));
    if let Some(c) = &summary.curve_png {
        text.push_str(&format!("  curve       {}\n", rel(&out, c)));
    }
    for p in &pictures {
        text.push_str(&format!("  picture     {}\n", rel(&out, p)));
    }
    text.push_str(&format!("  report      {}\n", report_path.display()));
    text.push_str(&format!(
        "\nnext: redmotion eval --checkpoint {} --data {} --baseline\n",
        summary.run_dir.display(),
        splits[2].dir.display()
    ));
    eprintln!("[5/5] done");
    crate::output::print(&text)?;
    Ok(())
}
