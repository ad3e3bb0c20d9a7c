//! One module per subcommand.

pub mod evaluate;
pub mod inspect;
pub mod synth;
pub mod validate_submission;
