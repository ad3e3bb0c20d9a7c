//! Typed errors of the readers and writers. Every variant says which file, which record (and at
//! which byte offset), and what was expected, so that a user can find the bad bytes.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: file is empty (expected at least one TFRecord)")]
    EmptyFile { path: PathBuf },
    #[error("{path}: record {record} at byte {offset}: truncated: {what}")]
    Truncated {
        path: PathBuf,
        record: usize,
        offset: u64,
        what: String,
    },
    #[error(
        "{path}: record {record} at byte {offset}: length CRC mismatch (stored {stored:#010x}, computed {computed:#010x}); not a TFRecord file or corrupted"
    )]
    LengthCrc {
        path: PathBuf,
        record: usize,
        offset: u64,
        stored: u32,
        computed: u32,
    },
    #[error(
        "{path}: record {record} at byte {offset}: data CRC mismatch (stored {stored:#010x}, computed {computed:#010x}); record corrupted"
    )]
    DataCrc {
        path: PathBuf,
        record: usize,
        offset: u64,
        stored: u32,
        computed: u32,
    },
    #[error(
        "{path}: record {record} at byte {offset}: record length {length} exceeds the limit of {limit} bytes"
    )]
    RecordTooLarge {
        path: PathBuf,
        record: usize,
        offset: u64,
        length: u64,
        limit: u64,
    },
    #[error("{path}: record {record} (starts at byte {offset}): not a valid {message}: {detail}")]
    Decode {
        path: PathBuf,
        record: usize,
        offset: u64,
        message: &'static str,
        detail: String,
    },
    #[error("{path}: record {record} at byte {offset}: {what}")]
    BadRecord {
        path: PathBuf,
        record: usize,
        offset: u64,
        what: String,
    },
    #[error("scenario {scenario}: {what}")]
    Invalid { scenario: String, what: String },
    #[error("{path}: {what}")]
    BadFile { path: PathBuf, what: String },
    #[error("no input files match {pattern}")]
    NoInputs { pattern: String },
    #[error("shard: {what}")]
    Shard { what: String },
}

impl SceneError {
    /// Whether the error concerns one record only while the file's framing is intact (a data
    /// CRC mismatch, a record that does not decode or is not a valid scenario), so that a
    /// reader can skip the record and go on. Everything else (I/O, truncation, a bad length
    /// CRC, an oversized record) ends the file.
    pub fn is_skippable_record(&self) -> bool {
        matches!(
            self,
            SceneError::DataCrc { .. }
                | SceneError::Decode { .. }
                | SceneError::BadRecord { .. }
                | SceneError::Invalid { .. }
        )
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SceneError::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T, E = SceneError> = std::result::Result<T, E>;
