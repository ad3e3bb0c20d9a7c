//! Training sample stream for variant A: TFRecord shards -> (parallel) decode + features ->
//! shuffle buffer -> fixed-shape batches of plain arrays. No on-disk cache.
//!
//! Determinism: shard order is shuffled from (seed, epoch); records are read sequentially and
//! processed in chunks whose results keep record order (rayon `collect`), and the shuffle
//! buffer draws from its own (seed, epoch) stream, so a batch sequence depends only on the
//! inputs, seed and epoch, never on the thread count. Memory is bounded by
//! `shuffle_buffer + chunk` samples (plus one chunk of raw records).

use std::path::PathBuf;

use rayon::prelude::*;
use scene::tfrecord::{Record, RecordReader};
use scene::womd::tf_example::ExampleScene;

use crate::a::example::{ExampleArrays, FUTURE_STEPS, HISTORY_STEPS};
use crate::a::sample::{AOptions, ASample, a_samples};
use crate::error::{FeatureError, Result};
use crate::rng::Rng;

/// Configuration of [`ABatchStream`].
#[derive(Debug, Clone)]
pub struct StreamConfig {
    pub shards: Vec<PathBuf>,
    pub batch_size: usize,
    /// Samples held for shuffling (0 = no shuffling, input order).
    pub shuffle_buffer: usize,
    pub seed: u64,
    pub epoch: u64,
    /// Worker threads for decode + features (0 = rayon's default).
    pub threads: usize,
    /// Records decoded per parallel chunk.
    pub chunk_records: usize,
    /// Drop a final incomplete batch.
    pub drop_last: bool,
    /// Feature options. Token sequences longer than `tokens.max_len` are truncated to the
    /// nearest `max_len` tokens in the stream (batches need one shape; the reference crashes).
    pub options: AOptions,
}

impl StreamConfig {
    /// Defaults: batch 32, buffer 2048, 4 records per chunk and thread.
    pub fn new(shards: Vec<PathBuf>) -> Self {
        StreamConfig {
            shards,
            batch_size: 32,
            shuffle_buffer: 2048,
            seed: 0,
            epoch: 0,
            threads: 0,
            chunk_records: 16,
            drop_last: false,
            options: AOptions::default(),
        }
    }
}

/// One sample in batch layout (padded to `max_len`).
#[derive(Debug, Clone, PartialEq)]
struct Item {
    env_idx: Vec<i32>,
    env_pos: Vec<f32>,
    env_mask: Vec<bool>,
    env_pos_b: Option<Vec<f32>>,
    ego_idx: Vec<i32>,
    ego_pos: Vec<f32>,
    gt_future: Vec<f32>,
    gt_avail: Vec<i64>,
    frame: [f32; 3],
}

/// A batch of variant-A samples: row-major arrays with their shapes in the field docs.
#[derive(Debug, Clone, PartialEq)]
pub struct ABatch {
    /// B.
    pub size: usize,
    /// L (the padded length).
    pub max_len: usize,
    /// `[B, L]` token types (pad 10).
    pub env_idx: Vec<i32>,
    /// `[B, L, 2]` metres, target frame.
    pub env_pos: Vec<f32>,
    /// `[B, L]` True = real token.
    pub env_mask: Vec<bool>,
    /// `[B, L, 2]` RBT view B when an augmentation seed is set.
    pub env_pos_b: Option<Vec<f32>>,
    /// `[B, 11]`.
    pub ego_idx: Vec<i32>,
    /// `[B, 11, 2]`.
    pub ego_pos: Vec<f32>,
    /// `[B, 80, 2]`.
    pub gt_future: Vec<f32>,
    /// `[B, 80]` 0/1.
    pub gt_future_avail: Vec<i64>,
    /// `[B, 3]` frame (shift x, shift y, yaw) to map predictions back to world.
    pub frame: Vec<f32>,
}

fn to_item(s: &ASample, max_len: usize) -> Item {
    let p = s.env.padded(max_len);
    let flat = |v: &[[f32; 2]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    Item {
        env_idx: p.idx,
        env_pos: flat(&p.pos),
        env_mask: p.mask,
        env_pos_b: s.view_b.as_ref().map(|(_, pos)| {
            let pb = crate::a::tokens::pad_positions(&s.env.idx, pos, max_len);
            flat(&pb.pos)
        }),
        ego_idx: s.ego.idx.to_vec(),
        ego_pos: flat(&s.ego.pos),
        gt_future: flat(&s.stage1.gt_future),
        gt_avail: s.stage1.gt_future_avail.clone(),
        frame: [
            s.stage1.frame.shift[0],
            s.stage1.frame.shift[1],
            s.stage1.frame.yaw,
        ],
    }
}

/// Iterator of [`ABatch`]es (see the module docs).
pub struct ABatchStream {
    cfg: StreamConfig,
    shards: Vec<PathBuf>,
    next_shard: usize,
    reader: Option<RecordReader>,
    buffer: Vec<Item>,
    rng: Rng,
    pool: rayon::ThreadPool,
    exhausted: bool,
    failed: bool,
}

impl ABatchStream {
    /// A stream over `cfg.shards` for `cfg.epoch`.
    pub fn new(mut cfg: StreamConfig) -> Result<Self> {
        if cfg.batch_size == 0 {
            return Err(FeatureError::bad_input("-", "batch_size", "must be > 0"));
        }
        cfg.options.tokens.truncate_nearest = true;
        let mut shards = cfg.shards.clone();
        let mut rng = Rng::derive(cfg.seed, &[cfg.epoch, 0x5a4d]);
        if cfg.shuffle_buffer > 0 {
            for i in (1..shards.len()).rev() {
                shards.swap(i, rng.below(i + 1));
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.threads)
            .build()
            .map_err(|e| FeatureError::bad_input("-", "threads", e.to_string()))?;
        Ok(ABatchStream {
            rng: Rng::derive(cfg.seed, &[cfg.epoch, 0xb0f]),
            cfg,
            shards,
            next_shard: 0,
            reader: None,
            buffer: Vec::new(),
            pool,
            exhausted: false,
            failed: false,
        })
    }

    /// Reads up to `chunk_records` raw records (across shard boundaries).
    fn read_chunk(&mut self) -> Result<Vec<(PathBuf, Record)>> {
        let mut out = Vec::new();
        while out.len() < self.cfg.chunk_records.max(1) {
            if self.reader.is_none() {
                if self.next_shard == self.shards.len() {
                    self.exhausted = true;
                    break;
                }
                self.reader = Some(RecordReader::open(&self.shards[self.next_shard])?);
                self.next_shard += 1;
            }
            let reader = self.reader.as_mut().expect("opened above");
            match reader.next() {
                Some(r) => out.push((reader.path().to_path_buf(), r?)),
                None => self.reader = None,
            }
        }
        Ok(out)
    }

    fn fill(&mut self) -> Result<()> {
        let want = self.cfg.shuffle_buffer.max(self.cfg.batch_size);
        while self.buffer.len() < want && !self.exhausted {
            let chunk = self.read_chunk()?;
            let opts = &self.cfg.options;
            let max_len = opts.tokens.max_len;
            let results: Vec<Result<Vec<Item>>> = self.pool.install(|| {
                chunk
                    .par_iter()
                    .map(|(path, rec)| {
                        let ex = ExampleScene::decode(path, rec)?;
                        let arrays = ExampleArrays::from_example(&ex)?;
                        Ok(a_samples(&arrays, opts)?
                            .iter()
                            .map(|s| to_item(s, max_len))
                            .collect())
                    })
                    .collect()
            });
            for r in results {
                self.buffer.extend(r?);
            }
        }
        Ok(())
    }

    fn take_batch(&mut self) -> Option<ABatch> {
        let n = self.cfg.batch_size.min(self.buffer.len());
        if n == 0 || (n < self.cfg.batch_size && (self.cfg.drop_last || !self.exhausted)) {
            return None;
        }
        let items: Vec<Item> = (0..n)
            .map(|_| {
                if self.cfg.shuffle_buffer > 0 {
                    let i = self.rng.below(self.buffer.len());
                    self.buffer.swap_remove(i)
                } else {
                    self.buffer.remove(0)
                }
            })
            .collect();
        let max_len = self.cfg.options.tokens.max_len;
        let cat_f =
            |f: &dyn Fn(&Item) -> &[f32]| items.iter().flat_map(|i| f(i).to_vec()).collect();
        Some(ABatch {
            size: n,
            max_len,
            env_idx: items.iter().flat_map(|i| i.env_idx.clone()).collect(),
            env_pos: cat_f(&|i| &i.env_pos),
            env_mask: items.iter().flat_map(|i| i.env_mask.clone()).collect(),
            env_pos_b: items
                .iter()
                .map(|i| i.env_pos_b.clone())
                .collect::<Option<Vec<_>>>()
                .map(|v| v.concat()),
            ego_idx: items.iter().flat_map(|i| i.ego_idx.clone()).collect(),
            ego_pos: cat_f(&|i| &i.ego_pos),
            gt_future: cat_f(&|i| &i.gt_future),
            gt_future_avail: items.iter().flat_map(|i| i.gt_avail.clone()).collect(),
            frame: items.iter().flat_map(|i| i.frame).collect(),
        })
    }
}

impl Iterator for ABatchStream {
    type Item = Result<ABatch>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Err(e) = self.fill() {
            self.failed = true;
            return Some(Err(e));
        }
        let b = self.take_batch()?;
        debug_assert_eq!(b.ego_idx.len(), b.size * HISTORY_STEPS);
        debug_assert_eq!(b.gt_future_avail.len(), b.size * FUTURE_STEPS);
        Some(Ok(b))
    }
}
