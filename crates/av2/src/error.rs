//! Typed errors of the AV2 reader and writer. Every variant names the file and, where there is
//! one, the parquet column (and row) or the JSON path, and says what was expected.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing an Argoverse 2 scenario.
#[derive(Debug, thiserror::Error)]
pub enum Av2Error {
    /// The file system refused (missing file, permissions, ...).
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a readable parquet file (empty, garbage, truncated, unsupported codec).
    #[error("{path}: not a readable parquet file: {source}")]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// Decoding the parquet columns into arrow arrays failed.
    /// A malformed parquet file that the parquet crate would panic on (see `parquet_guard`).
    #[error("{path}: not a readable parquet file: {what}")]
    ParquetLayout { path: PathBuf, what: String },
    #[error("{path}: decoding parquet data failed: {source}")]
    Arrow {
        path: PathBuf,
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// A column the AV2 schema requires is absent.
    #[error("{path}: missing column `{column}` (the AV2 scenario schema requires it)")]
    MissingColumn { path: PathBuf, column: &'static str },
    /// A column has a type the reader cannot interpret as the AV2 type.
    #[error("{path}: column `{column}` has type {found}, expected {expected}")]
    ColumnType {
        path: PathBuf,
        column: &'static str,
        expected: &'static str,
        found: String,
    },
    /// A null where the AV2 schema needs a value.
    #[error("{path}: column `{column}` row {row}: null value (every row needs one)")]
    NullValue {
        path: PathBuf,
        column: &'static str,
        row: usize,
    },
    /// A value that is present but not acceptable (NaN, out of range, unknown enum string, ...).
    #[error("{path}: column `{column}` row {row}: {what}")]
    BadValue {
        path: PathBuf,
        column: &'static str,
        row: usize,
        what: String,
    },
    /// The parquet holds no rows at all, so no scenario can be built from it.
    #[error("{path}: the scenario parquet has no rows")]
    NoRows { path: PathBuf },
    /// The map JSON does not parse into the AV2 map schema; `json_path` says where
    /// (e.g. `lane_segments.123.left_lane_boundary[4].z`).
    #[error("{path}: at `{json_path}`: {source}")]
    Json {
        path: PathBuf,
        json_path: String,
        #[source]
        source: serde_json::Error,
    },
    /// The map JSON parses but breaks a rule the AV2 API relies on.
    #[error("{path}: at `{json_path}`: {what}")]
    BadMap {
        path: PathBuf,
        json_path: String,
        what: String,
    },
    /// A directory given as a scenario folder is not one (missing or ambiguous files).
    #[error("{path}: {what}")]
    ScenarioDir { path: PathBuf, what: String },
    /// The assembled scenario breaks an invariant of the scene model.
    #[error("{path}: {source}")]
    Invalid {
        path: PathBuf,
        #[source]
        source: scene::SceneError,
    },
    /// A scene cannot be expressed in the AV2 format (writer side).
    #[error("cannot write scenario {scenario} as AV2: {what}")]
    Unwritable { scenario: String, what: String },
    /// The parquet writer failed.
    #[error("{path}: writing parquet failed: {source}")]
    ParquetWrite {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
}

impl Av2Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Av2Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result with [`Av2Error`] as the default error.
pub type Result<T, E = Av2Error> = std::result::Result<T, E>;
