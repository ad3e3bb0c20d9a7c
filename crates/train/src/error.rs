//! Typed errors of the training crate. Each names the file, step or field involved.

use std::path::PathBuf;

/// Everything that can go wrong while training, checkpointing or loading a run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The training configuration is invalid (the message names the field).
    #[error("training config: {0}")]
    Config(String),
    /// A checkpoint or run folder is missing a file or holds something unexpected.
    #[error("checkpoint {path}: {what}")]
    Checkpoint {
        /// The checkpoint folder or file.
        path: PathBuf,
        /// What was expected.
        what: String,
    },
    /// The training data could not be read or has no usable sample.
    #[error("data: {0}")]
    Data(String),
    /// The loss became NaN or infinite.
    #[error(
        "loss became {loss} at step {step} (epoch {epoch}, batch {batch} of the epoch); \
         lower the learning rate or enable gradient clipping (optimizer.grad_clip_norm)"
    )]
    NonFinite {
        /// Optimiser step that produced it (1-based: the step being taken).
        step: u64,
        /// Epoch.
        epoch: u64,
        /// Batch index within the epoch (0-based).
        batch: u64,
        /// The loss value.
        loss: f32,
    },
    /// The model crate reported an error.
    #[error(transparent)]
    Model(#[from] model::ModelError),
    /// The feature pipeline reported an error.
    #[error(transparent)]
    Features(#[from] features::FeatureError),
    /// The metrics crate reported an error.
    #[error(transparent)]
    Metrics(#[from] metrics::MetricsError),
    /// The synthetic world generator reported an error.
    #[error(transparent)]
    Synth(#[from] synth::SynthError),
}

impl TrainError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TrainError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn ckpt(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        TrainError::Checkpoint {
            path: path.into(),
            what: what.into(),
        }
    }
}

/// Result with [`TrainError`].
pub type Result<T> = std::result::Result<T, TrainError>;
