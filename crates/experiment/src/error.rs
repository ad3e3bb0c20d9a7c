//! Errors of the experiment runners.

use std::path::PathBuf;

/// What can go wrong in an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Training, pre-training or evaluation failed.
    #[error("{context}: {source}")]
    Train {
        /// Which run.
        context: String,
        /// The failure (boxed: training errors are large).
        #[source]
        source: Box<train::TrainError>,
    },
    /// Reading or writing a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The failure.
        #[source]
        source: std::io::Error,
    },
    /// The plot could not be drawn.
    #[error("plot {}: {message}", path.display())]
    Plot {
        /// The picture.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Settings that cannot work.
    #[error("settings: {0}")]
    Settings(String),
}

impl ExperimentError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn train(context: impl Into<String>) -> impl FnOnce(train::TrainError) -> Self {
        let context = context.into();
        move |source| Self::Train {
            context,
            source: Box::new(source),
        }
    }
}

/// Result of the experiment crate.
pub type Result<T> = std::result::Result<T, ExperimentError>;
