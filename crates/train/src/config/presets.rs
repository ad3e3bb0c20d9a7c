//! The named presets (paper sizes, the demo's, pre-training and fine-tuning) and the method
//! names of the paper's tables.

use model::baseline::{BaselineConfig, BaselinePretrain};
use model::{ModelAConfig, ModelBConfig, ModelConfig, Projector};

use super::*;
use crate::error::{Result, TrainError};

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
            loss: LossConfig::default(),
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
                t_max: 6000,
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
                // The demo's step budget: about 7.5 minutes on a 2-core VM. 3000 steps missed the
                // demo's K = 6 target on three worlds (ratio 0.80-0.93 at 400 held-out scenes);
                // 6000 met both targets on the two measured (README).
                max_steps: Some(6000),
                max_minutes: Some(20.0),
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
            // Unit variance (the reference) leaves this small network's confidences unable to
            // pick a good mode: each sample teaches only its closest mode. At σ = 3 m the modes
            // near the truth share each sample; at 3000 steps on three synthetic worlds the
            // held-out K = 6 minADE fell by 8 % on average and the most confident mode beat constant velocity
            // on two of them (none at σ = 1; README, the demo).
            loss: LossConfig {
                mixture_sigma_m: 3.0,
            },
            init_from: None,
        }
    }

    /// A small variant-B (tra-dec) model for `redmotion demo --variant b`: the demo's
    /// optimiser, schedule and limits, a width-64 tra-dec with one block per stage, 2 Hz
    /// prediction points (16 predicted steps, upsampled to 80), 8 targets per scene.
    pub fn demo_small_b() -> Self {
        let mut c = Self::demo_small();
        c.preset = "demo-small-b".into();
        // HPTR's NLL learns its scales.
        c.loss = LossConfig::default();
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
