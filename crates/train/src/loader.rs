//! The batches of a data source for either variant: variant A's [`Loader`] (shards,
//! synthetic scenes or samples in memory) or variant B's [`BLoader`] (Scenario shards), behind
//! one interface for the training loop and validation.

use crate::data::{DataSource, Loader};
use crate::error::{Result, TrainError};
use crate::net::Batch;
use crate::variant_b::BLoader;

/// The training or validation batches of either variant.
pub(crate) enum BatchLoader {
    /// Variant A (shards, synthetic scenes or rows).
    A(Loader),
    /// Variant B (Scenario shards).
    B(BLoader),
}

impl BatchLoader {
    pub(crate) fn new(
        source: &DataSource,
        cfg: &crate::config::DataConfig,
        seed: u64,
        training: bool,
        b: bool,
    ) -> Result<Self> {
        if !b {
            return Ok(BatchLoader::A(Loader::new(
                source.clone(),
                cfg,
                seed,
                training,
            )?));
        }
        match source {
            DataSource::Shards(paths) => Ok(BatchLoader::B(BLoader::new(
                paths.clone(),
                cfg,
                seed,
                training,
            )?)),
            _ => Err(TrainError::Data(
                "variant B trains from WOMD Scenario shards (write the synthetic world with `redmotion synth` first)".into(),
            )),
        }
    }

    pub(crate) fn start_epoch(&mut self, epoch: u64, skip: u64) -> Result<()> {
        match self {
            BatchLoader::A(l) => l.start_epoch(epoch, skip),
            BatchLoader::B(l) => l.start_epoch(epoch, skip),
        }
    }

    pub(crate) fn next_batch(&mut self) -> Option<Result<Batch>> {
        match self {
            BatchLoader::A(l) => l.next_batch().map(|r| r.map(Batch::A)),
            BatchLoader::B(l) => l.next_batch().map(|r| r.map(Batch::B)),
        }
    }

    pub(crate) fn batches_per_epoch(&self) -> Option<u64> {
        match self {
            BatchLoader::A(l) => l.batches_per_epoch(),
            BatchLoader::B(_) => None,
        }
    }

    pub(crate) fn skipped(&self) -> usize {
        match self {
            BatchLoader::A(l) => l.skipped,
            BatchLoader::B(_) => 0,
        }
    }
}
