//! Python exceptions of the bindings: every library error becomes a `RedmotionError` (a
//! `ValueError`) carrying the library's message, which names the file, record, scenario, object
//! or field involved; I/O failures become `OSError`.

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    _redmotion,
    RedmotionError,
    PyValueError,
    "Bad input for redmotion: the message names the file, record, scenario, object or field."
);
pyo3::create_exception!(
    _redmotion,
    InvalidSubmissionError,
    RedmotionError,
    "A submission with errors in its predictions; `problems` lists them (as `validate` does)."
);

/// Converts a library error into the Python exception that fits it.
pub trait ToPyErr {
    fn to_py(self) -> PyErr;
}

impl ToPyErr for scene::SceneError {
    fn to_py(self) -> PyErr {
        match &self {
            scene::SceneError::Io { .. } => PyOSError::new_err(self.to_string()),
            _ => RedmotionError::new_err(self.to_string()),
        }
    }
}

impl ToPyErr for av2::Av2Error {
    fn to_py(self) -> PyErr {
        RedmotionError::new_err(self.to_string())
    }
}

impl ToPyErr for features::FeatureError {
    fn to_py(self) -> PyErr {
        RedmotionError::new_err(self.to_string())
    }
}

impl ToPyErr for metrics::MetricsError {
    fn to_py(self) -> PyErr {
        match self {
            metrics::MetricsError::Io { .. } => PyOSError::new_err(self.to_string()),
            metrics::MetricsError::Scene(e) => e.to_py(),
            metrics::MetricsError::InvalidSubmission { ref report } => {
                let text = self.to_string();
                let problems: Vec<String> = report.problems.iter().map(|p| p.to_string()).collect();
                Python::attach(|py| {
                    let err = InvalidSubmissionError::new_err(text);
                    // Best effort: the list of problems as an attribute of the exception.
                    let _ = err.value(py).setattr("problems", problems);
                    err
                })
            }
            other => RedmotionError::new_err(other.to_string()),
        }
    }
}

/// `result.map_err(ToPyErr::to_py)` for every library error type.
pub trait PyResultExt<T> {
    fn py(self) -> PyResult<T>;
}

impl<T, E: ToPyErr> PyResultExt<T> for Result<T, E> {
    fn py(self) -> PyResult<T> {
        self.map_err(ToPyErr::to_py)
    }
}

/// A `RedmotionError` with `what`.
pub fn invalid(what: impl Into<String>) -> PyErr {
    RedmotionError::new_err(what.into())
}
