//! The scene model and the readers/writers of the WOMD formats.
//!
//! - [`scenario`]: the in-memory [`Scenario`] every source maps into.
//! - [`tfrecord`]: TFRecord framing with both masked CRC-32C checks.
//! - [`womd`]: WOMD `Scenario` protos (reader, writer, streaming over shards) and WOMD v1.0
//!   `tf.Example` records.
//! - [`parallel`]: decoding shards on several threads, results in file and record order.
//! - [`inputs`]: expansion of files, directories and globs into shard lists.
//! - [`shard`]: splitting inputs into the shards of a cluster job (`--shard I/N`, SLURM, Kubernetes).
//!
//! Argoverse 2 lives in the `av2` crate so that the parquet/arrow stack is compiled only where
//! it is needed.

pub mod error;
pub mod inputs;
pub mod parallel;
pub mod scenario;
pub mod shard;
pub mod summary;
pub mod tfrecord;
pub mod womd;

pub use error::{Result, SceneError};
pub use scenario::*;
