//! [`TrainConfig`]: everything a run needs besides its data, as TOML, with the presets
//! `paper-a`, `tra-dec-b`, `demo-small` and `key=value` overrides. A run saves its final
//! configuration as `RUN/config.toml`, so the folder alone reproduces it.

use model::ModelConfig;
use serde::{Deserialize, Serialize};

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

/// Settings of the motion loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// Variant A and the baseline: the standard deviation in metres of every mode's isotropic
    /// Gaussian in the MotionCNN mixture NLL ([`model::loss::mixture_nll`]). 1 is the
    /// reference's unit variance. Variant B's HPTR NLL learns its scales and takes no
    /// setting here.
    #[serde(default = "unit_sigma")]
    pub mixture_sigma_m: f64,
}

fn unit_sigma() -> f64 {
    1.0
}

impl Default for LossConfig {
    /// The reference's loss.
    fn default() -> Self {
        Self {
            mixture_sigma_m: unit_sigma(),
        }
    }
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
    /// The motion loss's settings (the reference's by default).
    #[serde(default)]
    pub loss: LossConfig,
    /// Initialise a new run from these pre-trained weights (a run folder: its best, else last
    /// checkpoint; a checkpoint folder; or a safetensors file): every tensor except the motion
    /// head (`motion_head.*`), as the reference's non-strict fine-tuning load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
}

mod checks;
mod overrides;
mod presets;

pub use presets::{
    BASELINE_PRETRAIN_METHODS, PRESETS, PRETRAIN_METHODS, baseline_pretrain_method, pretrain_method,
};

impl TrainConfig {
    /// `"a"`, `"b"` or `"baseline"`.
    pub fn variant(&self) -> &'static str {
        match self.model {
            ModelConfig::A(_) => "a",
            ModelConfig::B(_) => "b",
            ModelConfig::Baseline(_) => "baseline",
        }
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

    #[test]
    fn the_mixture_sigma_is_the_reference_s_unless_set_and_only_for_the_motion_cnn_nll() {
        assert_eq!(TrainConfig::paper_a().loss, LossConfig::default());
        assert_eq!(TrainConfig::paper_a().loss.mixture_sigma_m, 1.0);
        assert_eq!(TrainConfig::tra_dec_b().loss.mixture_sigma_m, 1.0);
        assert_eq!(TrainConfig::demo_small_b().loss.mixture_sigma_m, 1.0);
        // A configuration written before the setting existed reads as the reference's loss.
        let text = TrainConfig::paper_a().to_toml().unwrap();
        let mut old = String::new();
        let mut in_loss = false;
        for line in text.lines() {
            if line.starts_with('[') {
                in_loss = line.starts_with("[loss");
            }
            if !in_loss {
                old.push_str(line);
                old.push('\n');
            }
        }
        assert!(text.contains("mixture_sigma_m") && !old.contains("mixture_sigma_m"));
        assert_eq!(
            TrainConfig::from_toml(&old).unwrap().loss,
            LossConfig::default()
        );
        let c = TrainConfig::paper_a()
            .with_overrides(&["loss.mixture_sigma_m=2.5"])
            .unwrap();
        assert_eq!(c.loss.mixture_sigma_m, 2.5);
        for bad in ["0.0", "-1.0", "nan"] {
            let err = TrainConfig::paper_a()
                .with_overrides(&[&format!("loss.mixture_sigma_m={bad}")])
                .unwrap_err();
            assert!(err.to_string().contains("loss.mixture_sigma_m"), "{err}");
        }
        let err = TrainConfig::tra_dec_b()
            .with_overrides(&["loss.mixture_sigma_m=3.0"])
            .unwrap_err();
        assert!(err.to_string().contains("variant B"), "{err}");
    }
}
