//! Typed errors of the metric computations, the submission readers/writers and the file-level
//! evaluation. Each variant names the file, scenario, object or field involved and what was
//! expected, so that a user can find the offending input.

use std::path::PathBuf;

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// An I/O failure on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A protobuf message that does not decode.
    #[error("{path}: not a valid {message}: {detail}")]
    Decode {
        path: PathBuf,
        message: &'static str,
        detail: String,
    },
    /// A file whose content is structurally wrong (bad archive, wrong columns, ...).
    #[error("{path}: {what}")]
    BadFile { path: PathBuf, what: String },
    /// A metrics configuration that cannot be used.
    #[error("invalid motion-metrics config: {what}")]
    Config { what: String },
    /// A prediction that cannot be evaluated against its scenario.
    #[error("scenario {scenario_id}{}: {what}", object_suffix(*object_id))]
    Prediction {
        scenario_id: String,
        object_id: Option<i32>,
        what: String,
    },
    /// Ground truth that cannot be evaluated (e.g. too few steps).
    #[error("scenario {scenario_id}: ground truth: {what}")]
    GroundTruth { scenario_id: String, what: String },
    /// Plain-array inputs with inconsistent shapes or invalid values.
    #[error("{what}")]
    InvalidInput { what: String },
    /// The submission failed validation; the report lists every problem.
    #[error("submission has {} error(s); first: {}", report.error_count(), report.first_error_text())]
    InvalidSubmission {
        report: Box<crate::problems::ValidationReport>,
    },
    /// A scene reader failed.
    #[error(transparent)]
    Scene(#[from] scene::SceneError),
    /// The AV2 scenario reader failed.
    #[error(transparent)]
    Av2(#[from] av2::Av2Error),
}

fn object_suffix(object_id: Option<i32>) -> String {
    object_id
        .map(|id| format!(" object {id}"))
        .unwrap_or_default()
}

impl MetricsError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        MetricsError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn bad_file(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        MetricsError::BadFile {
            path: path.into(),
            what: what.into(),
        }
    }

    pub(crate) fn invalid(what: impl Into<String>) -> Self {
        MetricsError::InvalidInput { what: what.into() }
    }
}

/// Result alias of this crate.
pub type Result<T, E = MetricsError> = std::result::Result<T, E>;
