//! [`TrainConfig`]: everything a run needs besides its data, as TOML, with the presets
//! `paper-a`, `tra-dec-b`, `demo-small` and `key=value` overrides. A run saves its final
//! configuration as `RUN/config.toml`, so the folder alone reproduces it.

use model::baseline::{BaselineConfig, BaselinePretrain};
use model::{ModelAConfig, ModelBConfig, ModelConfig, Projector};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// AdamW settings (PyTorch defaults except where the reference sets them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Base learning rate.
    pub lr: f64,
    /// Decoupled weight decay (PyTorch AdamW default 0.01).
    pub weight_decay: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub epsilon: f32,
    /// Clip the global gradient norm (over all parameters, like `clip_grad_norm_`) to this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grad_clip_norm: Option<f32>,
}

/// Learning-rate schedule shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScheduleKind {
    /// Constant `lr`.
    Constant,
    /// Cosine annealing from `lr` to `lr · eta_min_factor` over `t_max` intervals, then flat.
    Cosine,
    /// `lr · gamma^(⌊i / step_size⌋)`.
    Step,
}

/// When the schedule advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interval {
    /// Once per epoch (the reference).
    Epoch,
    /// Once per optimiser step.
    Step,
}

/// Learning-rate schedule with an optional linear warm-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Shape.
    pub kind: ScheduleKind,
    /// Unit of `t_max` and `step_size`.
    pub interval: Interval,
    /// Cosine: intervals to reach the minimum.
    pub t_max: u64,
    /// Cosine: minimum = lr · eta_min_factor.
    pub eta_min_factor: f64,
    /// Step: intervals between decays.
    pub step_size: u64,
    /// Step: decay factor.
    pub gamma: f64,
    /// Linear warm-up over this many optimiser steps (from lr/warmup_steps), 0 = none.
    pub warmup_steps: u64,
}

/// Which agents of a scene become training samples (variant A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Targets {
    /// The scene's tracks to predict (the reference rule).
    TracksToPredict,
    /// Every vehicle, pedestrian or cyclist valid at the current step (more samples per scene).
    AllValidNow,
}

/// Batching and the sample pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Samples per batch (A: agents; B: scenes).
    pub batch_size: usize,
    /// Shuffle-buffer size of the file stream (0 = input order).
    pub shuffle_buffer: usize,
    /// Decode threads (0 = rayon default).
    pub threads: usize,
    /// A: padded token sequence length (1200 in the reference; the nearest are kept).
    pub max_tokens: usize,
    /// A: keep every n-th lane point (3 in the reference).
    pub lane_sampling_rate: usize,
    /// Which agents become training samples.
    pub targets: Targets,
    /// Keep the training set in memory after the first epoch (small datasets, many epochs).
    pub cache_in_memory: bool,
    /// Drop a final incomplete batch.
    pub drop_last: bool,
    /// Train on the deterministic subset of this fraction of the training scenes
    /// ([`features::subset::in_scene_subset`]; the paper's label-efficiency protocol uses
    /// 0.125). Validation always uses all of its scenes.
    #[serde(default = "full_fraction")]
    pub train_fraction: f64,
    /// Add the Road Barlow Twins view B to every batch (positions rotated by U(±10°) about the
    /// target, then shifted by U(±1 m); drawn per sample from the run seed and the epoch).
    /// Pre-training needs it.
    #[serde(default)]
    pub rbt_view: bool,
}

fn full_fraction() -> f64 {
    1.0
}

/// What the run optimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// Motion prediction (MotionCNN NLL for A, HPTR NLL for B).
    #[default]
    Motion,
    /// Self-supervised pre-training of model A with the objective of its pre-training head
    /// (`model.projector`: mean-var = mean-ag, learned = learned-ag, traj-env = env-traj,
    /// red-mae); no future trajectory is used.
    Pretrain,
}

/// When to stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Epochs (passes over the training data).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epochs: Option<u64>,
    /// Optimiser steps in total.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// Wall-clock budget of one invocation in minutes: stop after the current step, then
    /// validate and save.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_minutes: Option<f64>,
}

/// Metric that selects the best checkpoint (lower is better for all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SelectMetric {
    /// Validation loss (the variant's training loss on the validation batches).
    ValLoss,
    /// minADE over the predicted points (agent frame).
    MinAde,
    /// minFDE at the last predicted point (agent frame).
    MinFde,
}

impl SelectMetric {
    /// The key under which the metric appears in `metrics.jsonl`.
    pub fn key(self) -> &'static str {
        match self {
            SelectMetric::ValLoss => "val_loss",
            SelectMetric::MinAde => "min_ade",
            SelectMetric::MinFde => "min_fde",
        }
    }
}

/// Validation and checkpoint cadence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationConfig {
    /// Validate every n optimiser steps (0 = only at epoch ends / the end).
    pub every_steps: u64,
    /// Validate at the end of every n-th epoch (0 = never at epoch ends).
    pub every_epochs: u64,
    /// Use at most this many validation batches (0 = all).
    pub max_batches: usize,
    /// Best-checkpoint metric.
    pub metric: SelectMetric,
}

/// Checkpoint and log cadence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Write `checkpoints/last` every n optimiser steps (and at every epoch end and the end).
    pub every_steps: u64,
    /// Append a `train` line to `metrics.jsonl` every n steps.
    pub log_every_steps: u64,
}

/// A whole training configuration (`RUN/config.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Preset it started from (informational).
    pub preset: String,
    /// Seeds model initialisation, dropout and data order.
    pub seed: u64,
    /// The network (`variant = "a" | "b"` plus its fields).
    pub model: ModelConfig,
    /// AdamW.
    pub optimizer: OptimizerConfig,
    /// Learning-rate schedule.
    pub schedule: ScheduleConfig,
    /// Data pipeline.
    pub data: DataConfig,
    /// Stopping.
    pub limits: LimitsConfig,
    /// Validation.
    pub validation: ValidationConfig,
    /// Checkpoints and logging.
    pub checkpoint: CheckpointConfig,
    /// What is optimised (motion prediction or pre-training).
    #[serde(default)]
    pub objective: Objective,
    /// Initialise a new run from these pre-trained weights (a run folder: its best, else last
    /// checkpoint; a checkpoint folder; or a safetensors file): every tensor except the motion
    /// head (`motion_head.*`), as the reference's non-strict fine-tuning load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
}

/// Names accepted by [`TrainConfig::preset`].
pub const PRESETS: [&str; 10] = [
    "paper-a",
    "tra-dec-b",
    "paper-baseline",
    "demo-small",
    "demo-small-b",
    "pretrain-mean-ag",
    "pretrain-learned-ag",
    "pretrain-env-traj",
    "pretrain-red-mae",
    "finetune-a",
];

/// The pre-training methods of model A by their paper names, and the head each needs.
pub const PRETRAIN_METHODS: [(&str, Projector); 4] = [
    ("mean-ag", Projector::MeanVar),
    ("learned-ag", Projector::Learned),
    ("env-traj", Projector::TrajEnv),
    ("red-mae", Projector::RedMae),
];

/// The baseline's comparison methods by their configuration names.
pub const BASELINE_PRETRAIN_METHODS: [(&str, BaselinePretrain); 3] = [
    ("pretram", BaselinePretrain::PreTraM),
    ("traj-mae", BaselinePretrain::TrajMae),
    ("graph-dino", BaselinePretrain::GraphDino),
];

/// A comparison method of the baseline by name (pretram, traj-mae, graph-dino).
pub fn baseline_pretrain_method(name: &str) -> Result<BaselinePretrain> {
    lookup(
        &BASELINE_PRETRAIN_METHODS,
        name,
        "baseline pre-training method",
    )
}

/// The value named `name` in a (name, value) table, or an error listing the names.
fn lookup<T: Copy>(table: &[(&str, T)], name: &str, what: &str) -> Result<T> {
    table
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
            TrainError::Config(format!(
                "unknown {what} `{name}` (expected one of {})",
                names.join(", ")
            ))
        })
}

/// The pre-training head of a method named as in the paper (mean-ag, learned-ag, env-traj,
/// red-mae).
pub fn pretrain_method(name: &str) -> Result<Projector> {
    lookup(&PRETRAIN_METHODS, name, "pre-training method")
}

impl TrainConfig {
    /// Variant A as in the paper: full model (K = 6, H = 80), AdamW lr 1e-4, weight decay
    /// 0.01, cosine per epoch over 190 epochs to lr·1e-2, batch 32, 4.5 h budget, no clipping.
    pub fn paper_a() -> Self {
        Self {
            preset: "paper-a".into(),
            seed: 0,
            model: ModelConfig::A(ModelAConfig::paper_a()),
            optimizer: OptimizerConfig {
                lr: 1e-4,
                weight_decay: 0.01,
                beta1: 0.9,
                beta2: 0.999,
                epsilon: 1e-8,
                grad_clip_norm: None,
            },
            schedule: ScheduleConfig {
                kind: ScheduleKind::Cosine,
                interval: Interval::Epoch,
                t_max: 190,
                eta_min_factor: 1e-2,
                step_size: 20,
                gamma: 0.5,
                warmup_steps: 0,
            },
            data: DataConfig {
                batch_size: 32,
                shuffle_buffer: 2048,
                threads: 0,
                max_tokens: 1200,
                lane_sampling_rate: 3,
                targets: Targets::TracksToPredict,
                cache_in_memory: false,
                drop_last: true,
                train_fraction: 1.0,
                rbt_view: false,
            },
            limits: LimitsConfig {
                epochs: Some(190),
                max_steps: None,
                max_minutes: Some(270.0),
            },
            validation: ValidationConfig {
                every_steps: 0,
                every_epochs: 1,
                max_batches: 0,
                metric: SelectMetric::MinAde,
            },
            checkpoint: CheckpointConfig {
                every_steps: 500,
                log_every_steps: 10,
            },
            objective: Objective::Motion,
            init_from: None,
        }
    }

    /// This configuration turned into pre-training with `method`'s head (spec section 3): the
    /// model gets the head (the paper's widths when the model is the paper's), batches get the
    /// RBT view B, the best checkpoint is the lowest validation pre-training loss.
    pub fn into_pretraining(mut self, method: Projector) -> Result<Self> {
        let ModelConfig::A(m) = &mut self.model else {
            return Err(TrainError::Config(
                "pre-training exists for model A only (the reference has none for B)".into(),
            ));
        };
        if method == Projector::None {
            return Err(TrainError::Config("pre-training needs a method".into()));
        }
        if *m == ModelAConfig::paper_a() {
            *m = ModelAConfig::paper_a_pretrain(method);
        } else {
            m.projector = method;
        }
        self.objective = Objective::Pretrain;
        self.data.rbt_view = true;
        self.validation.metric = SelectMetric::ValLoss;
        self.preset = format!("{}+pretrain-{}", self.preset, method.method_name());
        Ok(self)
    }

    /// Paper pre-training with `method`: 100 % of the training samples, 4 h budget
    /// (the paper: 4 h on 4 A100), lr 1e-4, batch 32.
    pub fn paper_pretrain(method: Projector) -> Result<Self> {
        let mut c = Self::paper_a().into_pretraining(method)?;
        c.limits.max_minutes = Some(240.0);
        c.preset = format!("pretrain-{}", method.method_name());
        Ok(c)
    }

    /// Paper fine-tuning: model A on 12.5 % of the training scenes, 8 h budget; start it
    /// with `init_from` set to a pre-training run.
    pub fn finetune_a() -> Self {
        let mut c = Self::paper_a();
        c.preset = "finetune-a".into();
        c.data.train_fraction = 0.125;
        c.limits.max_minutes = Some(480.0);
        c
    }

    /// Variant B (tra-dec): AdamW lr 2e-4, StepLR ×0.5 every 20 epochs, clipping by norm 0.5,
    /// seed 2023, batch 28 scenes.
    pub fn tra_dec_b() -> Self {
        let mut c = Self::paper_a();
        c.preset = "tra-dec-b".into();
        c.seed = 2023;
        c.model = ModelConfig::B(ModelBConfig::tra_dec_b());
        c.optimizer.lr = 2e-4;
        c.optimizer.grad_clip_norm = Some(0.5);
        c.schedule.kind = ScheduleKind::Step;
        c.schedule.step_size = 20;
        c.schedule.gamma = 0.5;
        c.data.batch_size = 28;
        c.limits = LimitsConfig {
            epochs: Some(1000),
            max_steps: None,
            max_minutes: None,
        };
        c
    }

    /// A small variant-A model for the `redmotion demo` on a synthetic world: trains on 2
    /// CPU cores in minutes (width 64, short token sequences, 2 Hz prediction points, the
    /// training set cached in memory, warm-up then cosine per step).
    pub fn demo_small() -> Self {
        let mut m = ModelAConfig::paper_a();
        m.dim = 64;
        m.window = 16;
        m.env_layers = 2;
        m.env_ffn = 256;
        m.decoder_layers = 1;
        m.decoder_heads = 4;
        m.decoder_ffn = 256;
        m.red_tokens = 16;
        m.red_pos_dim = 8;
        m.traj_layers = 1;
        m.traj_heads = 4;
        m.traj_ffn = 256;
        m.fusion_layers = 1;
        m.fusion_heads = 4;
        m.fusion_ffn = 256;
        m.cross_depth = 1;
        m.cross_heads = 4;
        m.proposals = 6;
        m.horizon = 80;
        m.subsampling = 5;
        m.projector = model::Projector::None;
        Self {
            preset: "demo-small".into(),
            seed: 7,
            model: ModelConfig::A(m),
            optimizer: OptimizerConfig {
                lr: 1e-3,
                weight_decay: 0.01,
                beta1: 0.9,
                beta2: 0.999,
                epsilon: 1e-8,
                grad_clip_norm: Some(5.0),
            },
            schedule: ScheduleConfig {
                kind: ScheduleKind::Cosine,
                interval: Interval::Step,
                t_max: 3000,
                eta_min_factor: 1e-2,
                step_size: 20,
                gamma: 0.5,
                warmup_steps: 50,
            },
            data: DataConfig {
                batch_size: 16,
                shuffle_buffer: 512,
                threads: 0,
                max_tokens: 256,
                lane_sampling_rate: 3,
                targets: Targets::AllValidNow,
                cache_in_memory: true,
                drop_last: true,
                train_fraction: 1.0,
                rbt_view: false,
            },
            limits: LimitsConfig {
                epochs: None,
                max_steps: Some(3000),
                max_minutes: Some(8.0),
            },
            validation: ValidationConfig {
                every_steps: 250,
                every_epochs: 0,
                max_batches: 0,
                metric: SelectMetric::MinAde,
            },
            checkpoint: CheckpointConfig {
                every_steps: 250,
                log_every_steps: 10,
            },
            objective: Objective::Motion,
            init_from: None,
        }
    }

    /// A small variant-B (tra-dec) model for `redmotion demo --variant b`: the demo's
    /// optimiser, schedule and limits, a width-64 tra-dec with one block per stage, 2 Hz
    /// prediction points (16 predicted steps, upsampled to 80), 8 targets per scene.
    pub fn demo_small_b() -> Self {
        let mut c = Self::demo_small();
        c.preset = "demo-small-b".into();
        c.model = ModelConfig::B(ModelBConfig {
            hidden: 64,
            tf_heads: 4,
            traj_blocks: 1,
            local_blocks: 1,
            local_heads: 4,
            local_window: 16,
            geglu_inner: 170,
            red_tokens: 16,
            red_layers: 1,
            cross_depth: 1,
            cross_heads: 4,
            latents: 32,
            latent_self_layers: 1,
            anchor_layers: 2,
            proposals: 6,
            nms_dist_m: 2.5,
            horizon: 80,
            subsampling: 5,
            // A network this small, trained for minutes, does not overfit: dropout only
            // slows it (its random masks were ~8 % of a step in a profile).
            dropout: 0.0,
            geglu_dropout: 0.0,
            ..ModelBConfig::tra_dec_b()
        });
        // Scenes per batch (8 targets each). With dropout off, one scene per step trained at
        // 1.47 scenes/s on 2 cores against 0.76 for four scenes with dropout: 4x the steps
        // in the demo's budget, which is what reaches the demo's target.
        c.data.batch_size = 1;
        // The demo's step budget: about 7 minutes on a 2-core VM (1.5 steps/s), the cosine
        // schedule spanning it.
        c.limits.max_steps = Some(700);
        c.schedule.t_max = 700;
        c
    }

    /// A named preset (see [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper-a" => Ok(Self::paper_a()),
            "tra-dec-b" => Ok(Self::tra_dec_b()),
            "demo-small" => Ok(Self::demo_small()),
            "demo-small-b" => Ok(Self::demo_small_b()),
            "finetune-a" => Ok(Self::finetune_a()),
            "paper-baseline" => Ok(Self::paper_baseline()),
            other if other.starts_with("pretrain-") => {
                Self::paper_pretrain(pretrain_method(&other["pretrain-".len()..])?)
            }
            other => Err(TrainError::Config(format!(
                "unknown preset `{other}` (expected one of {})",
                PRESETS.join(", ")
            ))),
        }
    }

    /// A preset name, or the path of a TOML file.
    pub fn from_name_or_file(spec: &str) -> Result<Self> {
        if PRESETS.contains(&spec) {
            return Self::preset(spec);
        }
        let path = std::path::Path::new(spec);
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::from_toml(&text).map_err(|e| TrainError::Config(format!("{spec}: {e}")))
    }

    /// Parse and validate TOML.
    pub fn from_toml(text: &str) -> Result<Self> {
        let c: Self = toml::from_str(text).map_err(|e| TrainError::Config(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Serialise to TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| TrainError::Config(e.to_string()))
    }

    /// Apply `key=value` overrides, keys dotted paths into the TOML document
    /// (`optimizer.lr=3e-4`, `model.dim=64`, `limits.max_minutes=5`). The value is parsed as a
    /// TOML value (number, boolean, string, array), or taken as a string when that fails.
    pub fn with_overrides<S: AsRef<str>>(&self, sets: &[S]) -> Result<Self> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut doc: toml::Table = toml::Table::try_from(self)
            .map_err(|e| TrainError::Config(format!("cannot represent the config: {e}")))?;
        for set in sets {
            let set = set.as_ref();
            let (key, raw) = set.split_once('=').ok_or_else(|| {
                TrainError::Config(format!("override `{set}` is not of the form key=value"))
            })?;
            let value = parse_value(raw.trim());
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut table = &mut doc;
            for (i, part) in parts.iter().enumerate() {
                if i + 1 == parts.len() {
                    table.insert((*part).to_string(), value.clone());
                } else {
                    let next = table
                        .entry((*part).to_string())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    table = next.as_table_mut().ok_or_else(|| {
                        TrainError::Config(format!(
                            "override `{set}`: `{}` is not a table",
                            parts[..=i].join(".")
                        ))
                    })?;
                }
            }
        }
        let c: Self = doc.try_into().map_err(|e| {
            TrainError::Config(format!(
                "after overrides {sets:?}: {e}",
                sets = sets.iter().map(|s| s.as_ref()).collect::<Vec<_>>()
            ))
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Check ranges and the model configuration.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(TrainError::Config(m));
        self.model.validate()?;
        let o = &self.optimizer;
        if !(o.lr.is_finite() && o.lr > 0.0) {
            return bad(format!("optimizer.lr must be > 0, got {}", o.lr));
        }
        if !(0.0..1.0).contains(&o.beta1) || !(0.0..1.0).contains(&o.beta2) {
            return bad("optimizer.beta1/beta2 must lie in [0, 1)".into());
        }
        if o.epsilon <= 0.0 || o.weight_decay < 0.0 {
            return bad("optimizer.epsilon must be > 0 and weight_decay >= 0".into());
        }
        if let Some(c) = o.grad_clip_norm
            && !(c.is_finite() && c > 0.0)
        {
            return bad(format!("optimizer.grad_clip_norm must be > 0, got {c}"));
        }
        let s = &self.schedule;
        if s.kind == ScheduleKind::Cosine && (s.t_max == 0 || s.eta_min_factor < 0.0) {
            return bad("schedule.t_max must be > 0 and eta_min_factor >= 0 for cosine".into());
        }
        if s.kind == ScheduleKind::Step && (s.step_size == 0 || s.gamma <= 0.0) {
            return bad("schedule.step_size and gamma must be > 0 for step".into());
        }
        if self.data.batch_size == 0 || self.data.max_tokens == 0 {
            return bad("data.batch_size and data.max_tokens must be > 0".into());
        }
        if self.data.lane_sampling_rate == 0 {
            return bad("data.lane_sampling_rate must be > 0".into());
        }
        let f = self.data.train_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return bad(format!("data.train_fraction must lie in (0, 1], got {f}"));
        }
        if self.objective == Objective::Pretrain {
            match &self.model {
                ModelConfig::A(a) if a.projector != Projector::None => {}
                ModelConfig::A(_) => {
                    return bad("objective = \"pretrain\" needs model.projector = \"mean-var\", \"learned\", \"traj-env\" or \"red-mae\"".into());
                }
                ModelConfig::Baseline(c) if c.pretrain != BaselinePretrain::None => {}
                ModelConfig::Baseline(_) => {
                    return bad("objective = \"pretrain\" needs model.pretrain = \"pretram\", \"traj-mae\" or \"graph-dino\" for the baseline".into());
                }
                ModelConfig::B(_) => {
                    return bad(
                        "pre-training exists for model A only (the reference has none for B)"
                            .into(),
                    );
                }
            }
            if !self.data.rbt_view {
                return bad(
                    "objective = \"pretrain\" needs data.rbt_view = true (the second view)".into(),
                );
            }
        }
        let l = &self.limits;
        if l.epochs.is_none() && l.max_steps.is_none() && l.max_minutes.is_none() {
            return bad(
                "set at least one of limits.epochs, limits.max_steps, limits.max_minutes".into(),
            );
        }
        if let Some(m) = l.max_minutes
            && !(m.is_finite() && m > 0.0)
        {
            return bad(format!("limits.max_minutes must be > 0, got {m}"));
        }
        if self.checkpoint.every_steps == 0 || self.checkpoint.log_every_steps == 0 {
            return bad("checkpoint.every_steps and log_every_steps must be > 0".into());
        }
        Ok(())
    }

    /// `"a"`, `"b"` or `"baseline"`.
    pub fn variant(&self) -> &'static str {
        match self.model {
            ModelConfig::A(_) => "a",
            ModelConfig::B(_) => "b",
            ModelConfig::Baseline(_) => "baseline",
        }
    }

    /// The RedMotion baseline of the paper (d = 192, 10,067,850 parameters for H = 80) with the
    /// training settings of `paper-a`.
    pub fn paper_baseline() -> Self {
        let mut c = Self::paper_a();
        c.preset = "paper-baseline".into();
        c.model = ModelConfig::Baseline(BaselineConfig::paper_baseline());
        c
    }

    /// This baseline configuration turned into pre-training with one of the paper's comparison
    /// methods (PreTraM, Traj-MAE, GraphDINO); batches get the second view (PreTraM's MCL and
    /// GraphDINO compare two views; Traj-MAE ignores it).
    pub fn into_baseline_pretraining(mut self, method: BaselinePretrain) -> Result<Self> {
        let ModelConfig::Baseline(m) = &mut self.model else {
            return Err(TrainError::Config(
                "PreTraM, Traj-MAE and GraphDINO pre-train the baseline model".into(),
            ));
        };
        if method == BaselinePretrain::None {
            return Err(TrainError::Config("pre-training needs a method".into()));
        }
        m.pretrain = method;
        self.objective = Objective::Pretrain;
        self.data.rbt_view = true;
        self.validation.metric = SelectMetric::ValLoss;
        self.preset = format!("{}+pretrain-{}", self.preset, method.method_name());
        Ok(self)
    }
}

fn parse_value(raw: &str) -> toml::Value {
    match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_through_toml() {
        for name in PRESETS {
            let c = TrainConfig::preset(name).unwrap();
            let text = c.to_toml().unwrap();
            assert_eq!(TrainConfig::from_toml(&text).unwrap(), c, "{name}");
        }
    }

    #[test]
    fn overrides_reach_nested_fields_and_are_validated() {
        let c = TrainConfig::demo_small()
            .with_overrides(&[
                "optimizer.lr=3e-4",
                "model.dim=32",
                "limits.epochs=2",
                "validation.metric=\"val-loss\"",
            ])
            .unwrap();
        assert_eq!(c.optimizer.lr, 3e-4);
        assert_eq!(c.limits.epochs, Some(2));
        assert_eq!(c.validation.metric, SelectMetric::ValLoss);
        match c.model {
            ModelConfig::A(a) => assert_eq!(a.dim, 32),
            _ => panic!("variant changed"),
        }
        let err = TrainConfig::demo_small()
            .with_overrides(&["optimizer.lr=-1"])
            .unwrap_err();
        assert!(err.to_string().contains("optimizer.lr"), "{err}");
        let err = TrainConfig::demo_small()
            .with_overrides(&["optimizer.no_such_field=1"])
            .unwrap_err();
        assert!(err.to_string().contains("no_such_field"), "{err}");
        assert!(TrainConfig::demo_small().with_overrides(&["lr"]).is_err());
    }
}
