//! One module per subcommand.

pub mod bench;
pub mod demo;
pub mod eval;
pub mod evaluate;
pub mod experiment;
pub mod features;
pub mod infer;
pub mod inspect;
pub mod merge_metrics;
pub mod merge_submission;
pub mod predict;
pub mod pretrain;
pub mod render;
pub mod synth;
pub mod train;
pub mod validate_submission;
