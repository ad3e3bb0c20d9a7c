//! Typed errors of the model crate.

use std::path::PathBuf;

/// Everything that can go wrong in this crate. Bad input never panics; it surfaces here.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A safetensors file is malformed.
    #[error("safetensors error in {path}: {message}")]
    Safetensors {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A PyTorch / Lightning checkpoint could not be parsed.
    #[error("checkpoint error in {path}: {message}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Weight import found missing, unexpected or mis-shaped keys.
    #[error("weight mismatch: {0}")]
    Weights(#[from] WeightMismatch),
    /// An input tensor is absent, of the wrong dtype or of the wrong shape.
    #[error("bad input `{name}`: {message}")]
    Input {
        /// Tensor name.
        name: String,
        /// What is wrong with it.
        message: String,
    },
    /// A configuration is invalid (or a TOML file does not parse).
    #[error("bad config: {0}")]
    Config(String),
    /// A tensor element type that this crate does not handle.
    #[error("unsupported dtype {dtype} for tensor `{name}`")]
    Dtype {
        /// Tensor name.
        name: String,
        /// The dtype, as text.
        dtype: String,
    },
}

/// The full list of problems found when loading weights into a model.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct WeightMismatch {
    /// Keys the model needs that the file lacks.
    pub missing: Vec<String>,
    /// Keys in the file that the model does not know.
    pub unexpected: Vec<String>,
    /// `(key, expected shape, shape in the file)`.
    pub mis_shaped: Vec<(String, Vec<usize>, Vec<usize>)>,
}

impl WeightMismatch {
    /// True when there is nothing to report.
    pub fn is_empty(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.mis_shaped.is_empty()
    }
}

impl std::fmt::Display for WeightMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} missing, {} unexpected, {} mis-shaped",
            self.missing.len(),
            self.unexpected.len(),
            self.mis_shaped.len()
        )?;
        for k in &self.missing {
            write!(f, "\n  missing: {k}")?;
        }
        for k in &self.unexpected {
            write!(f, "\n  unexpected: {k}")?;
        }
        for (k, want, got) in &self.mis_shaped {
            write!(
                f,
                "\n  mis-shaped: {k}: model expects {want:?}, file has {got:?}"
            )?;
        }
        Ok(())
    }
}

impl std::error::Error for WeightMismatch {}

/// Result alias.
pub type Result<T> = std::result::Result<T, ModelError>;
