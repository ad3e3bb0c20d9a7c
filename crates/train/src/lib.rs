//! Training RedMotion on CPU (burn autodiff over the `flex` backend).
//!
//! - [`config`]: [`TrainConfig`] (TOML, presets `paper-a`, `tra-dec-b`, `demo-small`,
//!   `key=value` overrides).
//! - [`data`]: [`TrainData`] — TFRecord shards, synthetic scenes in memory, or rows; seeded
//!   batch order, stream positions, in-memory cache.
//! - [`schedule`]: cosine / step / constant learning rate with warm-up, as a pure function
//!   of the run position.
//! - [`net`]: the network under training, its loss, AdamW, global-norm clipping.
//! - [`validate`]: validation loss, minADE/minFDE and a constant-velocity baseline.
//! - [`checkpoint`]: the run folder layout and atomic checkpoints.
//! - [`run`](mod@run): the training loop ([`run()`]) with exact resume.
//! - [`data_parallel`]: one batch split across several devices (`--devices cuda:0,cuda:1`).
//! - [`curve`]: the training-curve PNG.
//! - [`throughput`]: training steps per second on a synthetic batch (`redmotion bench --train`).
//! - [`load`]: [`load_run_model`] for evaluation and prediction (runs, checkpoints, reference
//!   weights).
//!
//! - [`variant_b`]: variant-B batches (WOMD Scenario shards), HPTR NLL, validation.

pub mod checkpoint;
pub mod config;
pub mod curve;
pub mod data;
pub mod data_parallel;
pub mod error;
pub mod load;
mod loader;
pub mod net;
pub mod run;
pub mod schedule;
pub mod throughput;
pub mod validate;
pub mod variant_b;

pub use config::TrainConfig;
pub use data::{DataSource, StreamPosition, TrainData};
pub use error::{Result, TrainError};
pub use load::{LoadedModel, load_model, load_run_model};
pub use run::{RunOptions, StopReason, TrainSummary, run, run_config, run_data};
pub use validate::ValMetrics;
