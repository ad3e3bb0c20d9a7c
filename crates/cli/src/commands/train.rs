//! `redmotion train`: train a RedMotion network on CPU, or resume a run exactly.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// Initialise the new run from a pre-training run (its best, else last checkpoint), a
    /// checkpoint folder or a safetensors file: every weight except the motion head.
    #[arg(long, value_name = "PRETRAINED_RUN")]
    pub init_from: Option<PathBuf>,
    /// Train on this deterministic fraction of the training scenes (the paper's
    /// label-efficiency protocol: 0.125); validation keeps all its scenes.
    #[arg(long, value_name = "F")]
    pub train_fraction: Option<f64>,
}

/// What `train` and `pretrain` share: configuration, data, run folder, overrides, output.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Preset or a TOML file (train: paper-a, tra-dec-b, demo-small, finetune-a; pretrain:
    /// pretrain-mean-ag, pretrain-learned-ag, pretrain-env-traj, pretrain-red-mae, or any
    /// variant-A preset with --method). With --resume the run's own config.toml is used and
    /// this must be left out.
    #[arg(long)]
    pub config: Option<String>,
    /// Training data: WOMD TFRecord shards (files, directories or globs).
    #[arg(long, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Validation data (periodic validation and the best checkpoint need it).
    #[arg(long, num_args = 1..)]
    pub val: Vec<PathBuf>,
    /// Run folder to create (config.toml, metrics.jsonl, checkpoints/{last,best}).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder from checkpoints/last (same data unless --data/--val).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Override a config value, e.g. --set optimizer.lr=3e-4 --set limits.max_minutes=5.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// Device: cpu, cuda:N, vulkan:N or vulkan:cpu (Vulkan's software CPU adapter; GPU kinds
    /// need a build with `--features model/cuda` or `model/vulkan`); default
    /// $REDMOTION_DEVICE, else cpu.
    #[arg(long, conflicts_with = "devices")]
    pub device: Option<model::device::DeviceSpec>,
    /// Data-parallel training: each batch is split across these devices of one kind, e.g.
    /// cuda:0,cuda:1 (the first holds the optimiser, validation and checkpoints). `cpu,cpu`
    /// runs the shards one after another on the CPU, to check the sharding without a GPU;
    /// `vulkan:cpu,vulkan:cpu` runs them in threads on Vulkan's software adapter.
    #[arg(long, value_name = "LIST")]
    pub devices: Option<DeviceList>,
}

/// A `--devices` value: comma-separated devices of one kind.
#[derive(Debug, Clone)]
pub struct DeviceList(pub Vec<model::device::DeviceSpec>);

impl std::str::FromStr for DeviceList {
    type Err = model::device::DeviceSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        model::device::parse_device_list(s).map(DeviceList)
    }
}

fn shards(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let resolved = crate::datasets::resolve(inputs)?;
    let mut out = Vec::new();
    for i in resolved {
        if i.kind == crate::datasets::InputKind::Av2 {
            bail!(
                "{}: Argoverse 2 data; training reads WOMD TFRecord shards",
                i.path.display()
            );
        }
        out.push(i.path);
    }
    Ok(out)
}

pub fn run(args: Args) -> Result<()> {
    let (init_from, fraction) = (args.init_from.clone(), args.train_fraction);
    execute(&args.run, |mut c, resume| {
        if resume && (init_from.is_some() || fraction.is_some()) {
            bail!(
                "--init-from and --train-fraction belong to a new run (the resumed run keeps its own)"
            );
        }
        if let Some(p) = &init_from {
            if !p.exists() {
                bail!(
                    "--init-from {}: no such run, checkpoint or file",
                    p.display()
                );
            }
            c.init_from = Some(p.clone());
        }
        if let Some(f) = fraction {
            c.data.train_fraction = f;
        }
        c.validate()?;
        Ok(c)
    })
}

/// Run `train` or `pretrain`: resolve the configuration (a preset/file for a new run, the
/// run's own for --resume), apply --set, then `adjust` (told whether this is a resume).
pub fn execute(
    args: &RunArgs,
    adjust: impl FnOnce(train::TrainConfig, bool) -> Result<train::TrainConfig>,
) -> Result<()> {
    let (out, config, resume) = match (&args.resume, &args.out) {
        (Some(run), None) => {
            if args.config.is_some() {
                bail!(
                    "--resume uses the run's config.toml; change values with --set instead of --config"
                );
            }
            let config = train::run_config(run)
                .with_context(|| format!("reading the run in {}", run.display()))?;
            (run.clone(), config, true)
        }
        (None, Some(out)) => {
            let spec = args.config.as_deref().with_context(|| {
                format!(
                    "--config PRESET|FILE is required for a new run (presets: {})",
                    train::config::PRESETS.join(", ")
                )
            })?;
            (
                out.clone(),
                train::TrainConfig::from_name_or_file(spec)?,
                false,
            )
        }
        (Some(_), Some(_)) => {
            bail!("give either --out (new run) or --resume (existing run), not both")
        }
        (None, None) => bail!("give --out RUN for a new run or --resume RUN to continue one"),
    };
    let config = adjust(config.with_overrides(&args.sets)?, resume)?;
    let data = if args.data.is_empty() {
        if !resume {
            bail!("--data is required for a new run");
        }
        let mut d = train::run_data(&out).context("reading the run's data.json (pass --data)")?;
        if !args.val.is_empty() {
            d.val = Some(train::DataSource::Shards(shards(&args.val)?));
        }
        d
    } else {
        train::TrainData {
            train: train::DataSource::Shards(shards(&args.data)?),
            val: if args.val.is_empty() {
                None
            } else {
                Some(train::DataSource::Shards(shards(&args.val)?))
            },
        }
    };
    let opts = train::RunOptions {
        resume,
        progress: !args.no_progress,
        verbose: true,
        devices: match args.devices.clone() {
            Some(DeviceList(list)) => list,
            None => vec![crate::predictors::device_or_env(args.device)?],
        },
    };
    let s = train::run(&config, &data, &out, &opts)?;
    if args.json {
        crate::output::print(&format!("{}\n", serde_json::to_string_pretty(&s)?))?;
        return Ok(());
    }
    let mut text = format!(
        "trained {} steps ({} samples, {:.1} samples/s) in {:.1} s; stopped by {:?}\n",
        s.steps_this_run, s.samples, s.samples_per_s, s.wall_s, s.stop
    );
    if let Some(v) = s.final_val.as_ref().filter(|v| v.min_ade.is_nan()) {
        text += &format!("validation: pre-training loss {:.4}\n", v.val_loss);
    } else if let Some(v) = &s.final_val {
        text += &format!(
            "validation: loss {:.3}, minADE {:.3} m, minFDE {:.3} m",
            v.val_loss, v.min_ade, v.min_fde
        );
        if let (Some(cv), Some(r)) = (v.cv_min_ade_10hz, v.ratio_to_cv) {
            text += &format!(
                " (10 Hz minADE {:.3} m, constant velocity {cv:.3} m, ratio {r:.2})",
                v.min_ade_10hz
            );
        }
        text += "\n";
    }
    if let Some(b) = &s.best {
        text += &format!(
            "best {} {:.4} at step {}\n",
            b.metric.key(),
            b.value,
            b.step
        );
    }
    text += &format!("run folder: {}\n", s.run_dir.display());
    crate::output::print(&text)?;
    Ok(())
}
