//! Motion-prediction metrics without TensorFlow, equal to the official implementations.
//!
//! - WOMD ([`womd`], [`report`]): minADE, minFDE, miss rate, overlap rate, mAP and soft mAP per
//!   object type × measurement step, as the official `motion_metrics` op computes them
//!   (float32 ground truth, only the first `max_predictions` trajectories, ...).
//! - [`trajectory_type`]: the official trajectory classification (mAP buckets), public for
//!   reporting the mix of a data set.
//! - AV2 ([`av2_metrics`]): minADE_k (both conventions), minFDE_k, MR_k, brier-minFDE_k.
//! - [`l5kit`]: per-sample minADE/minFDE/NLL of the paper's Table 1 protocol.
//! - [`mpa`]: MPA confidence rescoring.
//! - [`nms`]: MTR-style NMS reducing more proposals to the 6 the challenge takes.
//! - [`resample`]: predicted points back to every track step (the one upsampling).
//! - [`submission`]: WOMD submission protos, `.binproto` and `.tar.gz` files; AV2 parquet.
//! - [`validate`]: the submission validator; [`problems`]: what it reports.
//! - [`op`]: the official `motion_metrics` op's interface on plain tensors.
//! - [`evaluate`]: file-level and in-memory entry points for the CLI and training code.

pub mod av2_metrics;
pub mod average_precision;
pub mod config;
pub mod error;
pub mod evaluate;
pub mod geometry;
pub mod ground_truth;
pub mod l5kit;
pub mod mpa;
pub mod nms;
pub mod op;
pub mod prediction;
pub mod problems;
pub mod report;
pub mod resample;
pub mod submission;
pub mod trajectory_type;
pub mod validate;
pub mod womd;

pub use config::{MotionMetricsConfig, StepConfig};
pub use error::{MetricsError, Result};
pub use evaluate::{
    Av2Partial, ValidatedEvaluation, WomdPartial, evaluate_av2, evaluate_av2_predictions,
    evaluate_av2_shard, evaluate_predictions, evaluate_womd, evaluate_womd_shard,
    evaluate_womd_validated, evaluate_womd_validated_shard, validate_submission,
    validate_submission_shard,
};
pub use prediction::{AgentTrajectory, JointMode, PredictionGroup, ScenarioPrediction};
pub use report::WomdReport;
pub use trajectory_type::{TrajectoryType, classify_track};
pub use validate::{Problem, ProblemKind, Severity, ValidationReport};
