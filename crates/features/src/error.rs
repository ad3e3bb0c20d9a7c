//! Typed errors of the feature pipelines. Each variant names the scene (and agent, tensor or
//! field) that was wrong and what was expected, so that bad input can be found again.

use std::path::PathBuf;

/// Everything that can go wrong while turning scenes into features.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The scene readers (`scene` crate) reported an error.
    #[error(transparent)]
    Scene(#[from] scene::SceneError),
    /// A raw input array is missing or has the wrong length or type.
    #[error("scene {scene}: input field `{field}`: {what}")]
    BadInput {
        scene: String,
        field: String,
        what: String,
    },
    /// A value that the pipeline cannot represent (NaN or infinite coordinates, ids out of range).
    #[error("scene {scene}: {what}")]
    BadValue { scene: String, what: String },
    /// A safetensors file could not be parsed, or a tensor in it has an unexpected dtype/shape.
    #[error("{path}: safetensors: {what}")]
    Tensor { path: PathBuf, what: String },
    /// A scene has no sample for the requested configuration (e.g. no valid target).
    #[error("scene {scene}: {what}")]
    NoSample { scene: String, what: String },
}

impl FeatureError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        FeatureError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn bad_input(scene: &str, field: &str, what: impl Into<String>) -> Self {
        FeatureError::BadInput {
            scene: scene.to_string(),
            field: field.to_string(),
            what: what.into(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = FeatureError> = std::result::Result<T, E>;
