//! Experiments that reproduce the paper's protocols on data this project generates itself.
//!
//! - [`label_efficiency`]: Table 1 — pre-train on 100 % of the training scenes, fine-tune on
//!   12.5 %, several replicas per method, mean ± std of minADE/minFDE (averaged over 3 s and
//!   5 s) and the relative change against no pre-training.

pub mod error;
pub mod label_efficiency;
pub mod table;

pub use error::{ExperimentError, Result};
