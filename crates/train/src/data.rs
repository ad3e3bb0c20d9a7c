//! Training and validation data for variant A: TFRecord shards through the features crate's
//! [`ABatchStream`], or scenes of the synthetic world generated in memory, or rows already in
//! memory; batches of plain arrays ([`features::stream::ABatch`]) in an order that depends only
//! on (seed, epoch), with an optional in-memory cache after the first epoch.

use std::path::PathBuf;
use std::sync::Arc;

use features::a::augment::{RbtParams, RbtRanges};
use features::a::example::ExampleArrays;
use features::a::sample::{AOptions, a_samples, stable_hash};
use features::a::tokens::TokenOptions;
use features::a::vectorize::TargetSelection;
use features::rng::Rng;
use features::stream::{ABatch, ABatchStream, StreamConfig};
pub use features::subset::in_scene_subset;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{DataConfig, Targets};
use crate::error::{Result, TrainError};

/// Where samples come from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataSource {
    /// TFRecord shards in the formats the features stream reads.
    Shards(Vec<PathBuf>),
    /// Scenes `first..first+count` of the synthetic world, generated in memory.
    Synthetic {
        /// World configuration.
        config: synth::SynthConfig,
        /// World seed.
        seed: u64,
        /// First scene index.
        first: u64,
        /// Number of scenes.
        count: u64,
    },
    /// Samples already in memory, each a batch of one (not recorded in `RUN/data.json`).
    #[serde(skip)]
    Rows(Arc<Vec<ABatch>>),
}

/// The training set and an optional validation set.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainData {
    /// Training samples.
    pub train: DataSource,
    /// Validation samples (periodic validation and best-checkpoint selection need them).
    pub val: Option<DataSource>,
}

/// Where the sample stream is: epoch and batches already consumed in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StreamPosition {
    /// Epoch (0-based).
    pub epoch: u64,
    /// Batches of this epoch already used.
    pub batches: u64,
}

/// The feature options a data configuration implies.
pub fn a_options(cfg: &DataConfig) -> AOptions {
    AOptions {
        targets: match cfg.targets {
            Targets::TracksToPredict => TargetSelection::TracksToPredict,
            Targets::AllValidNow => TargetSelection::AllValidNow,
        },
        tokens: TokenOptions {
            lane_sampling_rate: cfg.lane_sampling_rate,
            truncate_nearest: true,
            max_len: cfg.max_tokens,
            ..TokenOptions::default()
        },
        augment_seed: None,
    }
}

/// Samples of scenes `first..first+count` of the synthetic world, in scene order, and the
/// number of samples left out because their target type has no model-A embedding
/// (`ego_idx` outside 0..=5: agents of type unset/other).
pub fn synthetic_rows(
    world: &synth::SynthConfig,
    seed: u64,
    first: u64,
    count: u64,
    cfg: &DataConfig,
) -> Result<(Vec<ABatch>, usize)> {
    let opts = a_options(cfg);
    let per_scene: Vec<Result<Vec<ABatch>>> = (first..first + count)
        .into_par_iter()
        .map(|i| {
            let scenario = synth::generate_scenario(world, seed, i)?;
            let ex = ExampleArrays::from_scenario(&scenario)?;
            let samples = a_samples(&ex, &opts)?;
            Ok(samples
                .iter()
                .map(|s| ABatch::of_sample(s, cfg.max_tokens))
                .collect())
        })
        .collect();
    let mut rows = Vec::new();
    let mut skipped = 0;
    for r in per_scene {
        for row in r? {
            if row_is_usable(&row) {
                rows.push(row);
            } else {
                skipped += 1;
            }
        }
    }
    Ok((rows, skipped))
}

/// A one-sample batch that variant A can train on: known token types and some future.
fn row_is_usable(r: &ABatch) -> bool {
    r.ego_idx.iter().all(|&t| (0..6).contains(&t))
        && r.env_idx.iter().all(|&t| (0..11).contains(&t))
        && r.gt_future_avail.iter().any(|&a| a != 0)
}

/// Add the Road Barlow Twins view B (spec section 3) to a batch: per sample a rotation
/// U(±10°) about the target then a shift U(±1 m), drawn from (`seed`, `epoch`, scene, agent), on
/// the positions of the real tokens; padding stays at its position. Validation (epoch 0,
/// fixed seed) always sees the same views; training draws new ones every epoch.
/// b.env_pos: [B, L, 2] -> b.env_pos_b: [B, L, 2]
pub fn add_view_b(b: &mut ABatch, seed: u64, epoch: u64) {
    let l = b.max_len;
    let mut out = b.env_pos.clone();
    for i in 0..b.size {
        let mut rng = Rng::derive(
            seed,
            &[
                epoch,
                stable_hash(&b.scenario_id[i]),
                b.object_id[i] as u64,
                0x7b7,
            ],
        );
        let p = RbtParams::draw(&mut rng, &RbtRanges::default());
        let real: Vec<usize> = (0..l).filter(|&t| b.env_mask[i * l + t]).collect();
        let pos: Vec<[f32; 2]> = real
            .iter()
            .map(|&t| [b.env_pos[(i * l + t) * 2], b.env_pos[(i * l + t) * 2 + 1]])
            .collect();
        for (&t, q) in real.iter().zip(p.apply(&pos)) {
            out[(i * l + t) * 2] = q[0];
            out[(i * l + t) * 2 + 1] = q[1];
        }
    }
    b.env_pos_b = Some(out);
}

/// The batch sequence of one data source.
pub(crate) struct Loader {
    source: DataSource,
    cfg: DataConfig,
    seed: u64,
    /// Shuffle and drop the last incomplete batch (training) or keep input order (validation).
    training: bool,
    cache: Option<Arc<Vec<ABatch>>>,
    /// Samples left out (no model-A embedding for the target type, or no future).
    pub(crate) skipped: usize,
    /// The epoch being read (seeds the RBT view B).
    epoch: u64,
    state: EpochState,
}

enum EpochState {
    Idle,
    Stream {
        stream: Box<ABatchStream>,
        collect: Option<Vec<ABatch>>,
    },
    Memory {
        rows: Arc<Vec<ABatch>>,
        order: Vec<usize>,
        next: usize,
    },
}

impl Loader {
    /// A loader; synthetic sources are generated here (once).
    pub(crate) fn new(
        source: DataSource,
        cfg: &DataConfig,
        seed: u64,
        training: bool,
    ) -> Result<Self> {
        let mut skipped = 0;
        let cache = match &source {
            DataSource::Shards(paths) => {
                if paths.is_empty() {
                    return Err(TrainError::Data("no data files given".into()));
                }
                for p in paths {
                    if !p.is_file() {
                        return Err(TrainError::Data(format!(
                            "{}: not a file (expected a TFRecord shard)",
                            p.display()
                        )));
                    }
                }
                None
            }
            DataSource::Synthetic {
                config,
                seed: world_seed,
                first,
                count,
            } => {
                let (rows, s) = synthetic_rows(config, *world_seed, *first, *count, cfg)?;
                skipped = s;
                Some(Arc::new(rows))
            }
            DataSource::Rows(rows) => Some(rows.clone()),
        };
        let fraction = if training { cfg.train_fraction } else { 1.0 };
        let cache = cache.map(|rows| {
            if fraction >= 1.0 {
                rows
            } else {
                Arc::new(
                    rows.iter()
                        .filter(|r| in_scene_subset(&r.scenario_id[0], fraction))
                        .cloned()
                        .collect(),
                )
            }
        });
        if let Some(rows) = &cache {
            if rows.is_empty() {
                return Err(TrainError::Data(
                    "the data source holds no usable sample".into(),
                ));
            }
            if let Some(r) = rows.iter().find(|r| r.env_idx.len() != cfg.max_tokens) {
                return Err(TrainError::Data(format!(
                    "a sample has {} tokens, data.max_tokens is {}",
                    r.env_idx.len(),
                    cfg.max_tokens
                )));
            }
        }
        Ok(Self {
            source,
            cfg: cfg.clone(),
            seed,
            training,
            cache,
            skipped,
            epoch: 0,
            state: EpochState::Idle,
        })
    }

    /// Samples held in memory (known once cached).
    pub(crate) fn cached_len(&self) -> Option<usize> {
        self.cache.as_ref().map(|c| c.len())
    }

    /// Batches per epoch when known (in memory).
    pub(crate) fn batches_per_epoch(&self) -> Option<u64> {
        let n = self.cached_len()? as u64;
        let bs = self.cfg.batch_size as u64;
        Some(if self.training && self.cfg.drop_last {
            n / bs
        } else {
            n.div_ceil(bs)
        })
    }

    fn stream(&self, epoch: u64) -> Result<ABatchStream> {
        let DataSource::Shards(paths) = &self.source else {
            return Err(TrainError::Data(
                "internal: stream over a memory source".into(),
            ));
        };
        let mut sc = StreamConfig::new(paths.clone());
        sc.batch_size = self.cfg.batch_size;
        sc.shuffle_buffer = if self.training {
            self.cfg.shuffle_buffer
        } else {
            0
        };
        sc.seed = self.seed;
        sc.epoch = epoch;
        sc.threads = self.cfg.threads;
        sc.drop_last = self.training && self.cfg.drop_last;
        sc.options = a_options(&self.cfg);
        sc.scene_fraction = if self.training {
            self.cfg.train_fraction
        } else {
            1.0
        };
        Ok(ABatchStream::new(sc)?)
    }

    /// Read the whole source once (epoch 0 order) into the cache, without yielding batches:
    /// what a resumed run does when it continues after the first epoch with
    /// `data.cache_in_memory`.
    fn fill_cache(&mut self) -> Result<()> {
        let mut rows = Vec::new();
        for b in self.stream(0)? {
            let b = b?;
            rows.extend(b.split().into_iter().filter(row_is_usable));
        }
        if rows.is_empty() {
            return Err(TrainError::Data(
                "the data files hold no usable sample".into(),
            ));
        }
        self.cache = Some(Arc::new(rows));
        Ok(())
    }

    /// Start `epoch` and skip its first `skip` batches.
    pub(crate) fn start_epoch(&mut self, epoch: u64, skip: u64) -> Result<()> {
        self.epoch = epoch;
        let use_memory = self.cache.is_some() || (self.cfg.cache_in_memory && epoch > 0);
        if use_memory {
            if self.cache.is_none() {
                self.fill_cache()?;
            }
            let rows = self.cache.clone().expect("filled above");
            let mut order: Vec<usize> = (0..rows.len()).collect();
            if self.training && self.cfg.shuffle_buffer > 0 {
                let mut rng = Rng::derive(self.seed, &[epoch, 0xca5e]);
                for i in (1..order.len()).rev() {
                    order.swap(i, rng.below(i + 1));
                }
            }
            let next = (skip as usize)
                .saturating_mul(self.cfg.batch_size)
                .min(order.len());
            self.state = EpochState::Memory { rows, order, next };
        } else {
            let stream = Box::new(self.stream(epoch)?);
            let collect = (self.cfg.cache_in_memory && epoch == 0 && skip == 0).then(Vec::new);
            self.state = EpochState::Stream { stream, collect };
            for _ in 0..skip {
                match self.next_batch() {
                    Some(r) => drop(r?),
                    None => break,
                }
            }
        }
        Ok(())
    }

    /// The next batch of the current epoch, or `None` at its end (with the RBT view B when
    /// `data.rbt_view`).
    pub(crate) fn next_batch(&mut self) -> Option<Result<ABatch>> {
        let mut b = self.next_plain_batch()?;
        if self.cfg.rbt_view
            && let Ok(b) = &mut b
        {
            add_view_b(b, self.seed, self.epoch);
        }
        Some(b)
    }

    fn next_plain_batch(&mut self) -> Option<Result<ABatch>> {
        let bs = self.cfg.batch_size;
        let drop_last = self.training && self.cfg.drop_last;
        match &mut self.state {
            EpochState::Idle => None,
            EpochState::Memory { rows, order, next } => {
                let left = order.len() - *next;
                if left == 0 || (left < bs && drop_last) {
                    return None;
                }
                let n = left.min(bs);
                let picked: Vec<&ABatch> =
                    order[*next..*next + n].iter().map(|&i| &rows[i]).collect();
                *next += n;
                Some(Ok(ABatch::concat(&picked)))
            }
            EpochState::Stream { stream, collect } => loop {
                match stream.next() {
                    None => {
                        if let Some(rows) = collect.take()
                            && !rows.is_empty()
                        {
                            self.cache = Some(Arc::new(rows));
                        }
                        self.state = EpochState::Idle;
                        return None;
                    }
                    Some(Err(e)) => return Some(Err(e.into())),
                    Some(Ok(b)) => {
                        let rows = b.split();
                        let usable: Vec<&ABatch> =
                            rows.iter().filter(|r| row_is_usable(r)).collect();
                        self.skipped += rows.len() - usable.len();
                        if usable.is_empty() {
                            continue;
                        }
                        if let Some(c) = collect {
                            c.extend(usable.iter().map(|r| (*r).clone()));
                        }
                        return Some(Ok(if usable.len() == rows.len() {
                            b
                        } else {
                            ABatch::concat(&usable)
                        }));
                    }
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;

    fn small_data() -> DataConfig {
        let mut c = TrainConfig::demo_small().data;
        c.batch_size = 4;
        c.max_tokens = 64;
        c
    }

    #[test]
    fn rows_and_batches_round_trip() {
        let cfg = small_data();
        let (rows, _) = synthetic_rows(&synth::SynthConfig::default(), 3, 0, 2, &cfg).unwrap();
        assert!(rows.len() >= 2);
        let refs: Vec<&ABatch> = rows.iter().collect();
        let b = ABatch::concat(&refs);
        assert_eq!(b.size, rows.len());
        assert_eq!(b.env_idx.len(), rows.len() * 64);
        assert_eq!(b.ego_velocity.len(), rows.len() * 2);
        assert_eq!(b.split(), rows);
        assert_eq!(b.rows(1..2), rows[1]);
    }

    #[test]
    fn memory_epochs_are_seeded_permutations_and_skip_resumes() {
        let cfg = small_data();
        let src = DataSource::Synthetic {
            config: synth::SynthConfig::default(),
            seed: 3,
            first: 0,
            count: 3,
        };
        let mut a = Loader::new(src.clone(), &cfg, 11, true).unwrap();
        let mut b = Loader::new(src, &cfg, 11, true).unwrap();
        let collect = |l: &mut Loader| {
            let mut v = Vec::new();
            while let Some(x) = l.next_batch() {
                v.push(x.unwrap());
            }
            v
        };
        a.start_epoch(1, 0).unwrap();
        let e1 = collect(&mut a);
        a.start_epoch(2, 0).unwrap();
        let e2 = collect(&mut a);
        assert_eq!(e1.len() as u64, a.batches_per_epoch().unwrap());
        assert_ne!(e1, e2, "epochs reshuffle");
        b.start_epoch(1, 2).unwrap();
        assert_eq!(collect(&mut b), e1[2..].to_vec());
    }
}
