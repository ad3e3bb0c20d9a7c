//! Training sample streams for both variants: TFRecord shards -> (parallel) decode + features
//! -> shuffle buffer -> fixed-shape batches of plain arrays. No on-disk cache.
//!
//! - [`ABatchStream`]: variant-A samples (one per target agent), [`ABatch`].
//! - [`BBatchStream`]: variant-B samples (one per scene, 8 targets each), [`BBatch`].
//!
//! Input: the record kind is detected per shard from its first record ([`RecordKind`]): WOMD
//! v1.0 `tf.Example` or WOMD `Scenario` protos (the synthetic world writes the latter). AV2
//! folders are not read here (that would pull the parquet stack into this crate); convert them
//! with `redmotion synth`/the `av2` crate first.
//!
//! Determinism: shard order is shuffled from (seed, epoch); records are read sequentially and
//! processed in chunks whose results keep record order (rayon `collect`), and the shuffle
//! buffer draws from its own (seed, epoch) stream, so a batch sequence depends only on the
//! inputs, seed and epoch, never on the thread count. Memory is bounded by
//! `shuffle_buffer + chunk` samples (plus one chunk of raw records).
//!
//! Resumption: [`StreamPosition`] { epoch, batches } is what a checkpoint stores;
//! `ABatchStream::resume` / `BBatchStream::resume` rebuild the stream of that epoch and skip
//! (compute and drop) the batches already consumed, so the next batch is exactly the one an
//! uninterrupted stream would yield next.

use std::ops::Range;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use scene::tfrecord::{Record, RecordReader};

use crate::a::example::{FUTURE_STEPS, HISTORY_STEPS};
use crate::a::sample::{AOptions, ASample, a_samples};
use crate::b::batch::BBatch;
use crate::b::pack::{PackOptions, SceneJitter, pack_scenario};
use crate::b::preprocess::{HistoryDropout, PreprocessOptions, preprocess};
use crate::error::{FeatureError, Result};
use crate::rng::Rng;
pub use crate::source::RecordKind;
use crate::tensor::take_rows;

/// Computes and drops the next `n` batches of `stream` (what `resume` skips); stops early at
/// the end of the epoch.
fn skip_batches<T>(stream: &mut impl Iterator<Item = Result<T>>, n: u64) -> Result<()> {
    for _ in 0..n {
        match stream.next() {
            Some(Ok(_)) => {}
            Some(Err(e)) => return Err(e),
            None => break,
        }
    }
    Ok(())
}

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
    /// Use only the scenes of this deterministic subset fraction
    /// ([`crate::subset::in_scene_subset`]; 1 = all).
    pub scene_fraction: f64,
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
            scene_fraction: 1.0,
        }
    }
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
    /// `[B, 2]` the target's current velocity in its frame (m/s), for the constant-velocity
    /// baseline of validation.
    pub ego_velocity: Vec<f32>,
    /// `[B, 3]` frame (shift x, shift y, yaw) to map predictions back to world
    /// (`crate::frame::Frame::new([x, y], yaw).to_world`).
    pub frame: Vec<f32>,
    /// `[B]` scenario id of each sample.
    pub scenario_id: Vec<String>,
    /// `[B]` WOMD object id of each sample's target agent.
    pub object_id: Vec<i64>,
}

impl ABatch {
    /// One sample as a batch of one, its tokens padded (or truncated to the nearest) to
    /// `max_len`.
    pub fn of_sample(s: &ASample, max_len: usize) -> ABatch {
        let p = s.env.padded(max_len);
        let flat = |v: &[[f32; 2]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        ABatch {
            size: 1,
            max_len,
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
            gt_future_avail: s.stage1.gt_future_avail.clone(),
            ego_velocity: s.stage1.velocity.to_vec(),
            frame: vec![
                s.stage1.frame.shift[0],
                s.stage1.frame.shift[1],
                s.stage1.frame.yaw,
            ],
            scenario_id: vec![s.stage1.scenario_id.clone()],
            object_id: vec![s.stage1.object_id as i64],
        }
    }

    /// The batches' samples in one batch. They must share one padded length (the first's is
    /// taken); the RBT view B is kept when every part has one.
    pub fn concat(parts: &[&ABatch]) -> ABatch {
        fn cat<T: Clone>(parts: &[&ABatch], f: impl Fn(&ABatch) -> &Vec<T>) -> Vec<T> {
            parts.iter().flat_map(|b| f(b).iter().cloned()).collect()
        }
        ABatch {
            size: parts.iter().map(|b| b.size).sum(),
            max_len: parts.first().map_or(0, |b| b.max_len),
            env_idx: cat(parts, |b| &b.env_idx),
            env_pos: cat(parts, |b| &b.env_pos),
            env_mask: cat(parts, |b| &b.env_mask),
            env_pos_b: parts
                .iter()
                .map(|b| b.env_pos_b.as_deref())
                .collect::<Option<Vec<_>>>()
                .map(|v| v.concat()),
            ego_idx: cat(parts, |b| &b.ego_idx),
            ego_pos: cat(parts, |b| &b.ego_pos),
            gt_future: cat(parts, |b| &b.gt_future),
            gt_future_avail: cat(parts, |b| &b.gt_future_avail),
            ego_velocity: cat(parts, |b| &b.ego_velocity),
            frame: cat(parts, |b| &b.frame),
            scenario_id: cat(parts, |b| &b.scenario_id),
            object_id: cat(parts, |b| &b.object_id),
        }
    }

    /// Samples `r` (the padded length stays that of the batch).
    pub fn rows(&self, r: Range<usize>) -> ABatch {
        let n = self.size;
        ABatch {
            size: r.len(),
            max_len: self.max_len,
            env_idx: take_rows(&self.env_idx, n, &r),
            env_pos: take_rows(&self.env_pos, n, &r),
            env_mask: take_rows(&self.env_mask, n, &r),
            env_pos_b: self.env_pos_b.as_ref().map(|v| take_rows(v, n, &r)),
            ego_idx: take_rows(&self.ego_idx, n, &r),
            ego_pos: take_rows(&self.ego_pos, n, &r),
            gt_future: take_rows(&self.gt_future, n, &r),
            gt_future_avail: take_rows(&self.gt_future_avail, n, &r),
            ego_velocity: take_rows(&self.ego_velocity, n, &r),
            frame: take_rows(&self.frame, n, &r),
            scenario_id: take_rows(&self.scenario_id, n, &r),
            object_id: take_rows(&self.object_id, n, &r),
        }
    }

    /// One batch per sample.
    pub fn split(&self) -> Vec<ABatch> {
        (0..self.size).map(|i| self.rows(i..i + 1)).collect()
    }
}

/// Where a stream stands: the epoch and the number of batches already yielded in it. Store it
/// in a checkpoint and pass it to `resume` to continue exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct StreamPosition {
    pub epoch: u64,
    pub batches: u64,
}

/// Decodes one record into samples.
type Decode<'a, I> = dyn Fn(RecordKind, &Path, &Record) -> Result<Vec<I>> + Sync + 'a;

/// The variant-independent machinery: shard order, chunked parallel decoding, shuffle buffer.
struct Core<I> {
    batch_size: usize,
    shuffle_buffer: usize,
    chunk_records: usize,
    drop_last: bool,
    epoch: u64,
    batches: u64,
    shards: Vec<PathBuf>,
    next_shard: usize,
    reader: Option<(RecordReader, RecordKind)>,
    buffer: Vec<I>,
    rng: Rng,
    pool: rayon::ThreadPool,
    exhausted: bool,
    failed: bool,
}

/// The shared settings of both streams.
struct CoreConfig<'a> {
    shards: &'a [PathBuf],
    batch_size: usize,
    shuffle_buffer: usize,
    seed: u64,
    epoch: u64,
    threads: usize,
    chunk_records: usize,
    drop_last: bool,
}

impl<I: Send> Core<I> {
    fn new(c: CoreConfig) -> Result<Self> {
        if c.batch_size == 0 {
            return Err(FeatureError::bad_input("-", "batch_size", "must be > 0"));
        }
        let mut shards = c.shards.to_vec();
        let mut rng = Rng::derive(c.seed, &[c.epoch, 0x5a4d]);
        if c.shuffle_buffer > 0 {
            for i in (1..shards.len()).rev() {
                shards.swap(i, rng.below(i + 1));
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(c.threads)
            .build()
            .map_err(|e| FeatureError::bad_input("-", "threads", e.to_string()))?;
        Ok(Core {
            batch_size: c.batch_size,
            shuffle_buffer: c.shuffle_buffer,
            chunk_records: c.chunk_records,
            drop_last: c.drop_last,
            epoch: c.epoch,
            batches: 0,
            shards,
            next_shard: 0,
            reader: None,
            buffer: Vec::new(),
            rng: Rng::derive(c.seed, &[c.epoch, 0xb0f]),
            pool,
            exhausted: false,
            failed: false,
        })
    }

    /// Reads up to `chunk_records` raw records (across shard boundaries), detecting each
    /// shard's record kind from its first record.
    fn read_chunk(&mut self) -> Result<Vec<(PathBuf, RecordKind, Record)>> {
        let mut out = Vec::new();
        while out.len() < self.chunk_records.max(1) {
            if self.reader.is_none() {
                if self.next_shard == self.shards.len() {
                    self.exhausted = true;
                    break;
                }
                let path = &self.shards[self.next_shard];
                self.next_shard += 1;
                let mut reader = RecordReader::open(path)?;
                if let Some(first) = reader.next() {
                    let first = first?;
                    let kind = RecordKind::of_record(path, &first)?;
                    out.push((path.clone(), kind, first));
                    self.reader = Some((reader, kind));
                }
                continue;
            }
            let (reader, kind) = self.reader.as_mut().expect("opened above");
            match reader.next() {
                Some(r) => out.push((reader.path().to_path_buf(), *kind, r?)),
                None => self.reader = None,
            }
        }
        Ok(out)
    }

    fn fill(&mut self, decode: &Decode<I>) -> Result<()> {
        let want = self.shuffle_buffer.max(self.batch_size);
        while self.buffer.len() < want && !self.exhausted {
            let chunk = self.read_chunk()?;
            let results: Vec<Result<Vec<I>>> = self.pool.install(|| {
                chunk
                    .par_iter()
                    .map(|(path, kind, rec)| decode(*kind, path, rec))
                    .collect()
            });
            for r in results {
                self.buffer.extend(r?);
            }
        }
        Ok(())
    }

    fn take(&mut self) -> Option<Vec<I>> {
        let n = self.batch_size.min(self.buffer.len());
        if n == 0 || (n < self.batch_size && (self.drop_last || !self.exhausted)) {
            return None;
        }
        let items = (0..n)
            .map(|_| {
                if self.shuffle_buffer > 0 {
                    let i = self.rng.below(self.buffer.len());
                    self.buffer.swap_remove(i)
                } else {
                    self.buffer.remove(0)
                }
            })
            .collect();
        self.batches += 1;
        Some(items)
    }

    fn next_items(&mut self, decode: &Decode<I>) -> Option<Result<Vec<I>>> {
        if self.failed {
            return None;
        }
        if let Err(e) = self.fill(decode) {
            self.failed = true;
            return Some(Err(e));
        }
        self.take().map(Ok)
    }

    fn position(&self) -> StreamPosition {
        StreamPosition {
            epoch: self.epoch,
            batches: self.batches,
        }
    }
}

/// Iterator of [`ABatch`]es (see the module docs).
pub struct ABatchStream {
    options: AOptions,
    scene_fraction: f64,
    core: Core<ABatch>,
}

impl ABatchStream {
    /// A stream over `cfg.shards` for `cfg.epoch`.
    pub fn new(mut cfg: StreamConfig) -> Result<Self> {
        cfg.options.tokens.truncate_nearest = true;
        let core = Core::new(CoreConfig {
            shards: &cfg.shards,
            batch_size: cfg.batch_size,
            shuffle_buffer: cfg.shuffle_buffer,
            seed: cfg.seed,
            epoch: cfg.epoch,
            threads: cfg.threads,
            chunk_records: cfg.chunk_records,
            drop_last: cfg.drop_last,
        })?;
        Ok(ABatchStream {
            options: cfg.options,
            scene_fraction: cfg.scene_fraction,
            core,
        })
    }

    /// The stream of epoch `pos.epoch` (overriding `cfg.epoch`) after skipping the
    /// `pos.batches` batches already consumed (they are computed and dropped).
    pub fn resume(mut cfg: StreamConfig, pos: StreamPosition) -> Result<Self> {
        cfg.epoch = pos.epoch;
        let mut s = Self::new(cfg)?;
        skip_batches(&mut s, pos.batches)?;
        Ok(s)
    }

    /// Epoch and batches yielded so far (including skipped ones after `resume`).
    pub fn position(&self) -> StreamPosition {
        self.core.position()
    }
}

impl Iterator for ABatchStream {
    type Item = Result<ABatch>;

    fn next(&mut self) -> Option<Self::Item> {
        let opts = &self.options;
        let max_len = opts.tokens.max_len;
        let fraction = self.scene_fraction;
        let decode = |kind: RecordKind, path: &Path, rec: &Record| -> Result<Vec<ABatch>> {
            let arrays = crate::source::example_arrays(kind, path, rec)?;
            if !crate::subset::in_scene_subset(&arrays.scenario_id, fraction) {
                return Ok(Vec::new());
            }
            Ok(a_samples(&arrays, opts)?
                .iter()
                .map(|s| ABatch::of_sample(s, max_len))
                .collect())
        };
        let items = match self.core.next_items(&decode)? {
            Ok(items) => items,
            Err(e) => return Some(Err(e)),
        };
        let b = ABatch::concat(&items.iter().collect::<Vec<_>>());
        debug_assert_eq!(b.ego_idx.len(), b.size * HISTORY_STEPS);
        debug_assert_eq!(b.gt_future_avail.len(), b.size * FUTURE_STEPS);
        Some(Ok(b))
    }
}

/// Configuration of [`BBatchStream`]. One sample = one scene with its 8 targets (the unit of
/// the tra-dec model), so `batch_size` and `shuffle_buffer` count scenes; a scene's inputs take
/// about 4 MB, hence the smaller default buffer.
#[derive(Debug, Clone)]
pub struct BStreamConfig {
    pub shards: Vec<PathBuf>,
    /// Scenes per batch.
    pub batch_size: usize,
    /// Scenes held for shuffling (0 = input order).
    pub shuffle_buffer: usize,
    pub seed: u64,
    pub epoch: u64,
    /// Worker threads (0 = rayon's default).
    pub threads: usize,
    /// Records decoded per parallel chunk.
    pub chunk_records: usize,
    pub drop_last: bool,
    /// Stage-2 mode. `training = true` selects targets by the training rule and uses the
    /// 91-step arrays; `dropout` is the reference's history dropout (p = 0.15).
    pub preprocess: PreprocessOptions,
    /// Training-time random scene frame (reference packer: 50 m, 3.14 rad); its seed is mixed
    /// with (`seed`, `epoch`) so that every epoch draws new frames.
    pub scene_jitter: Option<SceneJitter>,
    /// Use only the scenes of this deterministic subset fraction
    /// ([`crate::subset::in_scene_subset`]; 1 = all).
    pub scene_fraction: f64,
}

impl BStreamConfig {
    /// Evaluation-mode defaults: batch 4 scenes, buffer 64 scenes, 4 records per chunk.
    pub fn new(shards: Vec<PathBuf>) -> Self {
        BStreamConfig {
            shards,
            batch_size: 4,
            shuffle_buffer: 64,
            seed: 0,
            epoch: 0,
            threads: 0,
            chunk_records: 4,
            drop_last: false,
            preprocess: PreprocessOptions::default(),
            scene_jitter: None,
            scene_fraction: 1.0,
        }
    }

    /// Training defaults of the reference: training-mode selection, history dropout 0.15,
    /// random scene frame ±50 m / ±3.14 rad.
    pub fn training(shards: Vec<PathBuf>) -> Self {
        let mut c = Self::new(shards);
        c.preprocess = PreprocessOptions {
            training: true,
            dropout: Some(HistoryDropout { p: 0.15, seed: 0 }),
        };
        // The reference packer's default `--rand-yaw 3.14` (a literal, not pi).
        #[allow(clippy::approx_constant)]
        let yaw = 3.14;
        c.scene_jitter = Some(SceneJitter {
            pos: 50.0,
            yaw,
            seed: 0,
        });
        c
    }
}

/// Iterator of [`BBatch`]es (see the module docs).
pub struct BBatchStream {
    pack: PackOptions,
    preprocess: PreprocessOptions,
    scene_fraction: f64,
    core: Core<BBatch>,
}

impl BBatchStream {
    /// A stream over `cfg.shards` for `cfg.epoch`.
    pub fn new(cfg: BStreamConfig) -> Result<Self> {
        let core = Core::new(CoreConfig {
            shards: &cfg.shards,
            batch_size: cfg.batch_size,
            shuffle_buffer: cfg.shuffle_buffer,
            seed: cfg.seed,
            epoch: cfg.epoch,
            threads: cfg.threads,
            chunk_records: cfg.chunk_records,
            drop_last: cfg.drop_last,
        })?;
        let epoch_seed = |s: u64| Rng::derive(cfg.seed, &[cfg.epoch, s, 0xbb]).next_u64();
        let pack = PackOptions {
            scene_jitter: cfg.scene_jitter.map(|j| SceneJitter {
                seed: epoch_seed(j.seed),
                ..j
            }),
        };
        let mut preprocess = cfg.preprocess;
        if let Some(d) = &mut preprocess.dropout {
            d.seed = epoch_seed(d.seed ^ 0xd409);
        }
        Ok(BBatchStream {
            pack,
            preprocess,
            scene_fraction: cfg.scene_fraction,
            core,
        })
    }

    /// The stream of epoch `pos.epoch` (overriding `cfg.epoch`) after skipping the
    /// `pos.batches` batches already consumed (they are computed and dropped).
    pub fn resume(mut cfg: BStreamConfig, pos: StreamPosition) -> Result<Self> {
        cfg.epoch = pos.epoch;
        let mut s = Self::new(cfg)?;
        skip_batches(&mut s, pos.batches)?;
        Ok(s)
    }

    /// Epoch and batches yielded so far (including skipped ones after `resume`).
    pub fn position(&self) -> StreamPosition {
        self.core.position()
    }
}

impl Iterator for BBatchStream {
    type Item = Result<BBatch>;

    fn next(&mut self) -> Option<Self::Item> {
        let (pack, pre) = (&self.pack, &self.preprocess);
        let fraction = self.scene_fraction;
        let decode = |kind: RecordKind, path: &Path, rec: &Record| -> Result<Vec<BBatch>> {
            let s = crate::source::scenario(kind, path, rec)?;
            if !crate::subset::in_scene_subset(&s.id, fraction) {
                return Ok(Vec::new());
            }
            let p = pack_scenario(&s, pack)?;
            Ok(vec![preprocess(&p, pre)])
        };
        Some(
            self.core
                .next_items(&decode)?
                .map(|items| BBatch::concat(&items.iter().collect::<Vec<_>>())),
        )
    }
}
