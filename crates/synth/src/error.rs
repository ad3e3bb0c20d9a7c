//! Typed errors of the synthetic-world generator and dataset writer.

use std::path::PathBuf;

/// Everything that can go wrong generating or writing synthetic scenarios.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A configuration value is out of range (the message names the field).
    #[error("invalid synth configuration: {0}")]
    Config(String),
    /// A dataset request that cannot be written (zero shard size, ...).
    #[error("invalid dataset request: {0}")]
    Request(String),
    /// A generated scenario failed `Scenario::validate` (a generator bug, reported not hidden).
    #[error("generated scenario is invalid: {0}")]
    InvalidScenario(#[from] scene::SceneError),
    /// Creating the output folder failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Writing a WOMD shard failed.
    #[error("writing WOMD shard {path}: {source}")]
    WriteWomd {
        path: PathBuf,
        #[source]
        source: scene::SceneError,
    },
    /// Writing an AV2 scenario folder failed.
    #[cfg(feature = "av2")]
    #[error("writing AV2 scenario {scenario} under {dir}: {source}")]
    WriteAv2 {
        dir: PathBuf,
        scenario: String,
        /// Boxed: the AV2 error carries parquet details and would bloat every `Result`.
        #[source]
        source: Box<av2::Av2Error>,
    },
}
