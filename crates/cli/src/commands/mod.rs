//! One module per subcommand.

pub mod bench;
pub mod evaluate;
pub mod features;
pub mod infer;
pub mod inspect;
pub mod synth;
pub mod validate_submission;
