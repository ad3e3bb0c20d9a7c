//! The paper's label-efficiency protocol (Table 1) on the synthetic world.
//!
//! For every method and replica: pre-train on 100 % of the training scenes (no future
//! trajectories), then fine-tune a fresh network initialised from it (every weight but the
//! motion head) on the deterministic 12.5 % scene subset, and evaluate the final network on a
//! held-out split with Table 1's protocol (`train::validate::ValMetrics::min_ade_3s`): L5Kit
//! minADE and minFDE at the predicted points up to 3 s and up to 5 s against the ground truth
//! at those steps (no upsampling), averaged per class (vehicle, pedestrian, cyclist), then
//! over the classes, then over the two horizons. Methods without pre-training fine-tune from a
//! random initialisation. Replicas differ in the seed of initialisation, data order, dropout
//! and augmentation; the scenes are the same.
//!
//! Splits: scenes `0..test` are held out, the next `val` validate, the training scenes come
//! after them, so no two splits share a scene whatever the sizes, and the held-out split does
//! not change with `train_scenes`.
//!
//! Layout of `out`: `runs/<method>/r<k>/{pretrain,finetune}` (ordinary run folders),
//! `runs/<method>/r<k>/result.json` (the replica's numbers; an existing one is reused, so an
//! interrupted experiment continues where it stopped), `label-efficiency.{md,json,png}`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use features::stream::ABatch;
use model::baseline::{BaselineConfig, BaselinePretrain};
use model::{ModelConfig, Projector};
use serde::{Deserialize, Serialize};
use train::config::{Objective, Targets};
use train::data::{DataSource, synthetic_rows};
use train::net::TrainedNetwork;
use train::{LoadedModel, RunOptions, TrainConfig, TrainData};

use crate::error::{ExperimentError, Result};
use crate::table::{MeanStd, markdown, relative_change};

/// A pre-training method of the comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// RedMotion without pre-training (the reference row of the RedMotion methods).
    None,
    /// RedMotion pre-trained with a Road Barlow Twins head (mean-ag, learned-ag, env-traj,
    /// red-mae).
    RedMotion(Projector),
    /// The baseline model without pre-training (the reference row of the baseline methods).
    BaselineNone,
    /// The baseline model pre-trained with a comparison method (PreTraM, Traj-MAE, GraphDINO).
    Baseline(BaselinePretrain),
}

impl Method {
    /// All methods of the comparison, in table order.
    pub fn all() -> Vec<Method> {
        let mut v = vec![Method::None];
        v.extend(
            train::config::PRETRAIN_METHODS
                .iter()
                .map(|(_, p)| Method::RedMotion(*p)),
        );
        v.push(Method::BaselineNone);
        v.extend(
            [
                BaselinePretrain::PreTraM,
                BaselinePretrain::TrajMae,
                BaselinePretrain::GraphDino,
            ]
            .map(Method::Baseline),
        );
        v
    }

    /// A method by its key (`none`, `mean-ag`, `learned-ag`, `env-traj`, `red-mae`,
    /// `baseline`, `pretram`, `traj-mae`, `graph-dino`).
    pub fn parse(name: &str) -> Result<Method> {
        Method::all()
            .into_iter()
            .find(|m| m.key() == name)
            .ok_or_else(|| {
                ExperimentError::Settings(format!(
                    "unknown method `{name}` (expected one of {})",
                    Method::all()
                        .iter()
                        .map(|m| m.key())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
    }

    /// The unique key (command line, folders, results).
    pub fn key(&self) -> &'static str {
        match self {
            Method::BaselineNone => "baseline",
            Method::Baseline(BaselinePretrain::PreTraM) => "pretram",
            Method::Baseline(BaselinePretrain::TrajMae) => "traj-mae",
            Method::Baseline(BaselinePretrain::GraphDino) => "graph-dino",
            Method::Baseline(BaselinePretrain::None) => "baseline",
            other => other.name(),
        }
    }

    /// The pre-training column of the table.
    pub fn name(&self) -> &'static str {
        match self {
            Method::None | Method::BaselineNone => "none",
            Method::RedMotion(p) => p.method_name(),
            Method::Baseline(b) => b.method_name(),
        }
    }

    /// The model family (the relative change is against `none` of the same family).
    pub fn family(&self) -> &'static str {
        match self {
            Method::None | Method::RedMotion(_) => "RedMotion",
            Method::BaselineNone | Method::Baseline(_) => "baseline",
        }
    }

    /// The method of the same family without pre-training.
    pub fn reference(&self) -> Method {
        match self {
            Method::None | Method::RedMotion(_) => Method::None,
            Method::BaselineNone | Method::Baseline(_) => Method::BaselineNone,
        }
    }

    /// The fine-tuning configuration of this method's family without pre-training.
    fn finetune_base(&self, s: &Settings) -> TrainConfig {
        let mut c = s.base.clone();
        if self.family() == "baseline" {
            c.model = ModelConfig::Baseline(s.baseline.clone());
        }
        c
    }

    /// The pre-training configuration of this method from the fine-tuning one.
    fn pretrain_config(&self, base: &TrainConfig) -> Result<Option<TrainConfig>> {
        let ctx = format!("{} pre-training", self.key());
        match self {
            Method::None | Method::BaselineNone => Ok(None),
            Method::RedMotion(p) => base
                .clone()
                .into_pretraining(*p)
                .map(Some)
                .map_err(ExperimentError::train(ctx)),
            Method::Baseline(b) => base
                .clone()
                .into_baseline_pretraining(*b)
                .map(Some)
                .map_err(ExperimentError::train(ctx)),
        }
    }
}

/// Sizes and budgets of the experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// The fine-tuning configuration (variant A, motion objective); pre-training derives from
    /// it ([`TrainConfig::into_pretraining`]) with the same model and optimiser.
    pub base: TrainConfig,
    /// The synthetic world.
    pub world: synth::SynthConfig,
    /// World seed.
    pub world_seed: u64,
    /// Training scenes (pre-training uses all, fine-tuning `fraction` of them).
    pub train_scenes: u64,
    /// Validation scenes (fine-tuning curves; pre-training validation loss).
    pub val_scenes: u64,
    /// Held-out scenes of the final numbers.
    pub test_scenes: u64,
    /// Fine-tuning fraction of the training scenes (0.125).
    pub fraction: f64,
    /// Replicas per method (3).
    pub replicas: usize,
    /// Pre-training optimiser steps.
    pub pretrain_steps: u64,
    /// Fine-tuning optimiser steps.
    pub finetune_steps: u64,
    /// Validations during fine-tuning (for the curves).
    pub finetune_validations: u64,
    /// The baseline model of the baseline rows (sized like `base`'s model as the paper's
    /// d = 192 baseline is to its d = 128 RedMotion).
    pub baseline: BaselineConfig,
    /// Methods, in table order.
    pub methods: Vec<Method>,
}

impl Settings {
    /// A size that runs on a 2-core CPU in about an hour for the five RedMotion rows:
    /// `demo-small` (width 64, 316 k parameters) with 128 tokens, 320 training scenes, 600
    /// pre-training and 500 fine-tuning steps of 16 samples, 3 replicas.
    pub fn small() -> Self {
        let mut base = TrainConfig::demo_small();
        base.preset = "label-efficiency-small".into();
        // Table 1 compares pre-training methods under the reference's own loss (unit variance),
        // not the demo's σ.
        base.loss = train::config::LossConfig::default();
        base.data.max_tokens = 128;
        if let ModelConfig::A(m) = &mut base.model {
            m.mae_tokens = 128;
        }
        base.limits.max_minutes = None;
        base.limits.epochs = None;
        base.schedule.warmup_steps = 20;
        Self {
            base,
            world: synth::SynthConfig::default(),
            world_seed: 2024,
            train_scenes: 320,
            val_scenes: 24,
            test_scenes: 80,
            fraction: 0.125,
            replicas: 3,
            pretrain_steps: 600,
            finetune_steps: 500,
            finetune_validations: 5,
            baseline: small_baseline(),
            methods: Method::all(),
        }
    }

    /// A tiny size for tests (seconds).
    pub fn tiny() -> Self {
        let mut s = Self::small();
        let mut m = model::ModelAConfig::small_a();
        m.projector = Projector::None;
        m.horizon = 50;
        m.subsampling = 5;
        m.mae_tokens = 64;
        s.base.model = ModelConfig::A(m);
        s.base.data.max_tokens = 64;
        s.base.data.batch_size = 4;
        s.base.schedule.warmup_steps = 0;
        s.train_scenes = 16;
        s.val_scenes = 2;
        s.test_scenes = 3;
        s.fraction = 0.5;
        s.replicas = 2;
        s.pretrain_steps = 3;
        s.finetune_steps = 3;
        s.finetune_validations = 1;
        let mut b = BaselineConfig::small_baseline();
        b.horizon = 50;
        b.subsampling = 5;
        s.baseline = b;
        s
    }

    fn check(&self) -> Result<()> {
        let bad = |m: &str| Err(ExperimentError::Settings(m.into()));
        if !matches!(self.base.model, ModelConfig::A(_)) {
            return bad(
                "the label-efficiency protocol uses model A (the reference pre-trains only A)",
            );
        }
        if self.base.objective != Objective::Motion || self.base.init_from.is_some() {
            return bad("base must be a motion-prediction configuration without init_from");
        }
        if let ModelConfig::A(m) = &self.base.model
            && (m.horizon < 50 || self.baseline.horizon < 50)
        {
            return bad("the 5 s metrics need a horizon >= 50 (model and baseline)");
        }
        if self.replicas == 0 || self.pretrain_steps == 0 || self.finetune_steps == 0 {
            return bad("replicas and step budgets must be > 0");
        }
        if !(self.fraction > 0.0 && self.fraction <= 1.0) {
            return bad("fraction must lie in (0, 1]");
        }
        if self.methods.is_empty() {
            return bad("no method");
        }
        Ok(())
    }
}

/// The baseline at the scale of `demo-small` (width 64): width 96 (the paper's 192 : 128),
/// trajectory width 64, 2 local layers, one trajectory and one fusion layer, projector 256 -> 128.
fn small_baseline() -> BaselineConfig {
    BaselineConfig {
        dim: 96,
        window: 16,
        env_layers: 2,
        env_ffn: 256,
        traj_dim: 64,
        traj_layers: 1,
        traj_heads: 4,
        traj_ffn: 256,
        fusion_layers: 1,
        fusion_heads: 4,
        fusion_ffn: 256,
        proposals: 6,
        horizon: 80,
        subsampling: 5,
        projector_hidden: 256,
        z_dim: 128,
        mae_layers: 1,
        mae_ffn: 256,
        ..BaselineConfig::paper_baseline()
    }
}

/// The numbers of one replica of one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplicaResult {
    /// Method name.
    pub method: String,
    /// Replica index.
    pub replica: usize,
    /// Seed of this replica.
    pub seed: u64,
    /// minADE averaged over the 3 s and 5 s horizons (m).
    pub min_ade: f64,
    /// minFDE averaged over 3 s and 5 s (m).
    pub min_fde: f64,
    /// The four values behind them: minADE 3 s, minADE 5 s, minFDE 3 s, minFDE 5 s.
    pub at_3s_5s: [f64; 4],
    /// The same four per class (vehicle, pedestrian, cyclist; NaN, written `null`, where a
    /// class has no held-out sample).
    #[serde(default)]
    pub per_class: std::collections::BTreeMap<String, [Option<f64>; 4]>,
    /// Held-out samples evaluated.
    pub samples: usize,
    /// Final validation pre-training loss (None without pre-training).
    pub pretrain_val_loss: Option<f64>,
    /// Fine-tuning samples (the fraction's scenes).
    pub finetune_samples: u64,
    /// Fine-tuning validation curve: (step, minADE 10 Hz).
    pub curve: Vec<(f64, f64)>,
    /// Wall time of pre-training + fine-tuning + evaluation (s).
    pub wall_s: f64,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Model family.
    pub family: String,
    /// Method name.
    pub method: String,
    /// minADE (3 s / 5 s mean) over replicas.
    pub min_ade: MeanStd,
    /// minFDE (3 s / 5 s mean) over replicas.
    pub min_fde: MeanStd,
    /// Relative change of the mean minADE against no pre-training (%).
    pub min_ade_change_pct: Option<f64>,
    /// Relative change of the mean minFDE against no pre-training (%).
    pub min_fde_change_pct: Option<f64>,
}

/// The experiment's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The settings it ran with.
    pub settings: Settings,
    /// Training / fine-tuning / held-out samples.
    pub samples: [usize; 3],
    /// Every replica.
    pub replicas: Vec<ReplicaResult>,
    /// The table rows.
    pub summary: Vec<MethodSummary>,
    /// `label-efficiency.md`.
    pub table_md: PathBuf,
    /// `label-efficiency.png`.
    pub plot_png: PathBuf,
}

fn rows(s: &Settings, first: u64, count: u64, targets: Targets) -> Result<Arc<Vec<ABatch>>> {
    let mut dc = s.base.data.clone();
    dc.targets = targets;
    let (rows, _) = synthetic_rows(&s.world, s.world_seed, first, count, &dc)
        .map_err(ExperimentError::train("generating the synthetic scenes"))?;
    if rows.is_empty() {
        return Err(ExperimentError::Settings(format!(
            "scenes {first}..{} hold no usable sample",
            first + count
        )));
    }
    Ok(Arc::new(rows))
}

/// The scene ranges of the held-out, validation and training splits (module docs).
pub fn split_ranges(s: &Settings) -> [std::ops::Range<u64>; 3] {
    let val_start = s.test_scenes;
    let train_start = val_start + s.val_scenes;
    [
        0..s.test_scenes,
        val_start..train_start,
        train_start..train_start + s.train_scenes,
    ]
}

fn run_opts(verbose: bool) -> RunOptions {
    RunOptions {
        resume: false,
        progress: verbose,
        verbose: false,
        ..RunOptions::default()
    }
}

/// Runs the experiment into `out` (see the module docs); `log` receives one line per finished
/// run.
pub fn run(settings: &Settings, out: &Path, log: &mut dyn FnMut(&str)) -> Result<Report> {
    settings.check()?;
    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out, e))?;
    let s = settings;
    let [test, val, train] = split_ranges(s);
    let test_rows = rows(
        s,
        test.start,
        test.end - test.start,
        Targets::TracksToPredict,
    )?;
    let val_rows = rows(s, val.start, val.end - val.start, Targets::TracksToPredict)?;
    let train_rows = rows(s, train.start, train.end - train.start, s.base.data.targets)?;
    let finetune_samples = train_rows
        .iter()
        .filter(|r| train::data::in_scene_subset(&r.scenario_id[0], s.fraction))
        .count();
    if finetune_samples < s.base.data.batch_size {
        return Err(ExperimentError::Settings(format!(
            "the {} fraction holds {finetune_samples} samples, fewer than a batch",
            s.fraction
        )));
    }
    log(&format!(
        "label efficiency: {} methods x {} replicas; {} training samples ({} scenes), {} for fine-tuning ({} %), {} held-out",
        s.methods.len(),
        s.replicas,
        train_rows.len(),
        s.train_scenes,
        finetune_samples,
        s.fraction * 100.0,
        test_rows.len()
    ));
    let mut results = Vec::new();
    for method in &s.methods {
        for r in 0..s.replicas {
            let dir = out.join("runs").join(method.key()).join(format!("r{r}"));
            let result_path = dir.join("result.json");
            if let Some(done) = read_result(&result_path)? {
                log(&format!(
                    "{} r{r}: reusing {}",
                    method.key(),
                    result_path.display()
                ));
                results.push(done);
                continue;
            }
            let res = run_replica(s, *method, r, &dir, &train_rows, &val_rows, &test_rows)?;
            let text = serde_json::to_vec_pretty(&res)
                .map_err(|e| ExperimentError::Settings(e.to_string()))?;
            std::fs::write(&result_path, text).map_err(|e| ExperimentError::io(&result_path, e))?;
            log(&format!(
                "{} r{r}: minADE {:.3} m, minFDE {:.3} m ({:.0} s)",
                method.key(),
                res.min_ade,
                res.min_fde,
                res.wall_s
            ));
            results.push(res);
        }
    }
    let summary = summarise(s, &results);
    let table_md = out.join("label-efficiency.md");
    let md = render_markdown(
        s,
        [train_rows.len(), finetune_samples, test_rows.len()],
        &summary,
    );
    std::fs::write(&table_md, &md).map_err(|e| ExperimentError::io(&table_md, e))?;
    let plot_png = out.join("label-efficiency.png");
    write_plot(&plot_png, s, &results)?;
    let report = Report {
        settings: s.clone(),
        samples: [train_rows.len(), finetune_samples, test_rows.len()],
        replicas: results,
        summary,
        table_md,
        plot_png,
    };
    let json = out.join("label-efficiency.json");
    let text =
        serde_json::to_vec_pretty(&report).map_err(|e| ExperimentError::Settings(e.to_string()))?;
    std::fs::write(&json, text).map_err(|e| ExperimentError::io(&json, e))?;
    Ok(report)
}

fn read_result(path: &Path) -> Result<Option<ReplicaResult>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read(path).map_err(|e| ExperimentError::io(path, e))?;
    serde_json::from_slice(&text)
        .map(Some)
        .map_err(|e| ExperimentError::Settings(format!("{}: {e}", path.display())))
}

#[allow(clippy::too_many_arguments)]
fn run_replica(
    s: &Settings,
    method: Method,
    replica: usize,
    dir: &Path,
    train_rows: &Arc<Vec<ABatch>>,
    val_rows: &Arc<Vec<ABatch>>,
    test_rows: &Arc<Vec<ABatch>>,
) -> Result<ReplicaResult> {
    let t0 = Instant::now();
    let seed = 1000 + replica as u64;
    let ctx = |phase: &str| format!("{} r{replica} {phase}", method.key());
    // a folder from an interrupted attempt is started again from scratch
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| ExperimentError::io(dir, e))?;
    }
    let data = TrainData {
        train: DataSource::Rows(train_rows.clone()),
        val: Some(DataSource::Rows(val_rows.clone())),
    };
    let base = method.finetune_base(s);
    let mut finetune = base.clone();
    finetune.seed = seed;
    finetune.data.train_fraction = s.fraction;
    finetune.limits.max_steps = Some(s.finetune_steps);
    finetune.schedule.t_max = s.finetune_steps;
    finetune.validation.every_steps = (s.finetune_steps / s.finetune_validations.max(1)).max(1);
    finetune.checkpoint.every_steps = finetune.validation.every_steps;
    let mut pretrain_val_loss = None;
    if let Some(mut pre) = method.pretrain_config(&base)? {
        pre.seed = seed;
        pre.limits.max_steps = Some(s.pretrain_steps);
        pre.schedule.t_max = s.pretrain_steps;
        pre.validation.every_steps = 0;
        pre.checkpoint.every_steps = s.pretrain_steps;
        let pre_dir = dir.join("pretrain");
        let summary = train::run(&pre, &data, &pre_dir, &run_opts(false))
            .map_err(ExperimentError::train(ctx("pre-training")))?;
        pretrain_val_loss = summary.final_val.map(|v| v.val_loss);
        // the fine-tuning network carries the same (unused) pre-training head, as the reference
        finetune.model = pre.model.clone();
        finetune.init_from = Some(pre_dir);
    }
    let ft_dir = dir.join("finetune");
    let summary = train::run(&finetune, &data, &ft_dir, &run_opts(false))
        .map_err(ExperimentError::train(ctx("fine-tuning")))?;
    let last = ft_dir.join("checkpoints").join("last");
    let net =
        match train::load_model(&last, None).map_err(ExperimentError::train(ctx("loading")))? {
            LoadedModel::A { model, .. } => TrainedNetwork::A(model),
            LoadedModel::B { model, .. } => TrainedNetwork::B(model),
            LoadedModel::Baseline { model, .. } => TrainedNetwork::Baseline(model),
        };
    let held_out = DataSource::Rows(test_rows.clone());
    let m = train::validate::evaluate(&net, &finetune, &held_out, 0, &model::cpu())
        .map_err(ExperimentError::train(ctx("evaluation")))?
        .ok_or_else(|| ExperimentError::Settings("no held-out sample".into()))?;
    let four = [m.min_ade_3s, m.min_ade_5s, m.min_fde_3s, m.min_fde_5s];
    let [a3, a5, f3, f5] = four.map(|v| v.unwrap_or(f64::NAN));
    Ok(ReplicaResult {
        method: method.key().into(),
        replica,
        seed,
        min_ade: (a3 + a5) / 2.0,
        min_fde: (f3 + f5) / 2.0,
        at_3s_5s: [a3, a5, f3, f5],
        per_class: m
            .table1_per_class
            .unwrap_or_default()
            .into_iter()
            .map(|(class, v)| (class, v.map(|x| x.is_finite().then_some(x))))
            .collect(),
        samples: m.samples,
        pretrain_val_loss,
        finetune_samples: summary.samples,
        curve: read_curve(&ft_dir)?,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// (step, validation minADE 10 Hz) of a run's `metrics.jsonl`.
fn read_curve(run: &Path) -> Result<Vec<(f64, f64)>> {
    let path = run.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| ExperimentError::io(&path, e))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "val")
        .filter_map(|v| Some((v["step"].as_f64()?, v["min_ade_10hz"].as_f64()?)))
        .collect())
}

fn summarise(s: &Settings, results: &[ReplicaResult]) -> Vec<MethodSummary> {
    let stats = |m: Method| {
        let of = |f: fn(&ReplicaResult) -> f64| {
            let v: Vec<f64> = results
                .iter()
                .filter(|r| r.method == m.key())
                .map(f)
                .collect();
            MeanStd::of(&v)
        };
        (of(|r| r.min_ade), of(|r| r.min_fde))
    };
    s.methods
        .iter()
        .map(|&m| {
            let (ade, fde) = stats(m);
            let reference = m.reference();
            let (ref_ade, ref_fde) = stats(reference);
            let change = |v: &MeanStd, r: &MeanStd| {
                (m != reference && r.n > 0 && v.n > 0).then(|| relative_change(v.mean, r.mean))
            };
            MethodSummary {
                family: m.family().into(),
                method: m.name().into(),
                min_ade_change_pct: change(&ade, &ref_ade),
                min_fde_change_pct: change(&fde, &ref_fde),
                min_ade: ade,
                min_fde: fde,
            }
        })
        .collect()
}

fn render_markdown(s: &Settings, samples: [usize; 3], summary: &[MethodSummary]) -> String {
    let pct = |v: Option<f64>| v.map_or("–".to_string(), |p| format!("{p:+.1} %"));
    let body: Vec<Vec<String>> = summary
        .iter()
        .map(|r| {
            vec![
                r.family.clone(),
                r.method.clone(),
                r.min_ade.display(3),
                pct(r.min_ade_change_pct),
                r.min_fde.display(3),
                pct(r.min_fde_change_pct),
                r.min_ade.n.to_string(),
            ]
        })
        .collect();
    let params = match &s.base.model {
        ModelConfig::A(m) => format!(
            "model A width {}, {} RED tokens, K = {}, H = {} (subsampling {})",
            m.dim, m.red_tokens, m.proposals, m.horizon, m.subsampling
        ),
        _ => "model A".into(),
    };
    let b = &s.baseline;
    let params = format!(
        "{params}; baseline width {} (trajectory {}), {} local layers",
        b.dim, b.traj_dim, b.env_layers
    );
    format!(
        "# Label efficiency (paper Table 1 protocol, synthetic world)\n\n\
         Pre-training on 100 % of {} training scenes ({} samples), fine-tuning on the deterministic \
         {} % scene subset ({} samples), evaluation of the final fine-tuned network on {} held-out \
         samples (tracks to predict). minADE / minFDE: L5Kit, agent frame, at the predicted points \
         up to 3 s and up to 5 s against the ground truth at those steps, averaged per class \
         (vehicle, pedestrian, cyclist), then over the classes, then over the two horizons; mean ± \
         sample std over replicas; change relative to no pre-training.\n\n\
         Settings: {params}; {} tokens; batch {}; AdamW lr {:e}; {} pre-training and {} fine-tuning \
         steps; {} replicas (seeds 1000…); world seed {}.\n\n{}",
        s.train_scenes,
        samples[0],
        s.fraction * 100.0,
        samples[1],
        samples[2],
        s.base.data.max_tokens,
        s.base.data.batch_size,
        s.base.optimizer.lr,
        s.pretrain_steps,
        s.finetune_steps,
        s.replicas,
        s.world_seed,
        markdown(
            &[
                "model",
                "pre-training",
                "minADE (m)",
                "Δ minADE",
                "minFDE (m)",
                "Δ minFDE",
                "replicas"
            ],
            &body
        )
    )
}

fn write_plot(path: &Path, s: &Settings, results: &[ReplicaResult]) -> Result<()> {
    let mut series = Vec::new();
    for (i, m) in s.methods.iter().enumerate() {
        let curves: Vec<&Vec<(f64, f64)>> = results
            .iter()
            .filter(|r| r.method == m.key())
            .map(|r| &r.curve)
            .collect();
        let Some(first) = curves.first() else {
            continue;
        };
        // mean over replicas at the steps all of them validated
        let points: Vec<(f64, f64)> = first
            .iter()
            .filter_map(|&(step, _)| {
                let v: Vec<f64> = curves
                    .iter()
                    .filter_map(|c| c.iter().find(|p| p.0 == step).map(|p| p.1))
                    .collect();
                (v.len() == curves.len()).then(|| (step, v.iter().sum::<f64>() / v.len() as f64))
            })
            .collect();
        // one colour per method: the palette, then darker shades of it
        let palette = &render::color::SERIES;
        let colour = palette[i % palette.len()].darker(0.45 * (i / palette.len()) as f64);
        let mut line = render::Series::new(format!("{} {}", m.family(), m.name()), points);
        line.colour = Some(colour);
        series.push(line);
    }
    let opts = render::PlotOptions {
        title: Some(format!(
            "fine-tuning on {} % of the scenes (mean of {} replica{})",
            s.fraction * 100.0,
            s.replicas,
            if s.replicas == 1 { "" } else { "s" }
        )),
        x_label: "fine-tuning step".into(),
        y_label: "validation minADE, 10 Hz (m)".into(),
        ..render::PlotOptions::default()
    };
    render::write_plot(path, &series, &opts).map_err(|e| ExperimentError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_never_share_a_scene_and_the_held_out_split_is_fixed() {
        let mut s = Settings::tiny();
        let held_out = split_ranges(&s)[0].clone();
        for train in [1, 16, 100_000, 250_000] {
            s.train_scenes = train;
            let [test, val, tr] = split_ranges(&s);
            assert_eq!(test, held_out);
            assert!(
                test.end <= val.start && val.end <= tr.start,
                "{test:?} {val:?} {tr:?}"
            );
            assert_eq!(tr.end - tr.start, train);
        }
    }
}
