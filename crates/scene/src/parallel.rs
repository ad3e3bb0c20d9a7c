//! Decoding the records of many TFRecord shards on several threads while handing the results
//! out in file and record order: one thread reads the framing (cheap), batches of records are
//! decoded in parallel, and a bounded channel keeps at most a few batches in memory.
//!
//! Parallelism is within a shard, so one large file uses every core too, and the order (and so
//! everything computed from it) does not depend on the number of threads.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, sync_channel};

use rayon::prelude::*;

use crate::error::{Result, SceneError};
use crate::shard::RecordFilter;
use crate::tfrecord::{Record, RecordReader};

/// Decodes one record of the file at the given path.
pub type DecodeRecord<T> = fn(&Path, &Record) -> Result<T>;

/// The ordered stream of decoded records (see the module docs).
pub struct OrderedDecoder<T> {
    batches: Receiver<Vec<Result<T>>>,
    current: std::vec::IntoIter<Result<T>>,
    skipped: Arc<AtomicUsize>,
    failed: bool,
}

impl<T: Send + 'static> OrderedDecoder<T> {
    /// Starts decoding `shards` in order on `threads` threads. With `skip_corrupt`, records
    /// that [`SceneError::is_skippable_record`] (bad data CRC, undecodable) are skipped and
    /// counted; any other error (I/O, broken framing) is handed out in its place and ends the
    /// stream, as it ends the file for the sequential readers.
    pub fn start(
        shards: Vec<PathBuf>,
        skip_corrupt: bool,
        threads: usize,
        decode: DecodeRecord<T>,
    ) -> Result<Self> {
        let all = shards.into_iter().map(|p| (p, RecordFilter::ALL)).collect();
        Self::start_filtered(all, skip_corrupt, threads, decode)
    }

    /// [`OrderedDecoder::start`] on the records each filter keeps (a job shard's part of its
    /// files: [`crate::shard::Shard::select`]).
    pub fn start_filtered(
        shards: Vec<(PathBuf, RecordFilter)>,
        skip_corrupt: bool,
        threads: usize,
        decode: DecodeRecord<T>,
    ) -> Result<Self> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("redmotion-decode-{i}"))
            .build()
            .map_err(|e| SceneError::BadFile {
                path: PathBuf::from("<threads>"),
                what: format!("cannot start {threads} decoding threads: {e}"),
            })?;
        // Records per batch: enough to keep every thread busy, few enough to bound memory.
        let batch = 4 * threads;
        // Two stages, so that reading the framing (I/O and CRCs) overlaps decoding: the reading
        // thread sends batches of raw records, the decoding thread decodes each in parallel.
        let (raw_tx, raw_rx) = sync_channel::<RawBatch>(2);
        let (tx, rx) = sync_channel::<Vec<Result<T>>>(2);
        let skipped = Arc::new(AtomicUsize::new(0));
        let counter = skipped.clone();
        let spawn_error = |e: std::io::Error| SceneError::BadFile {
            path: PathBuf::from("<threads>"),
            what: format!("cannot start a reading thread: {e}"),
        };
        std::thread::Builder::new()
            .name("redmotion-read".into())
            .spawn(move || read_batches(&shards, skip_corrupt, batch, &counter, &raw_tx))
            .map_err(spawn_error)?;
        let counter = skipped.clone();
        std::thread::Builder::new()
            .name("redmotion-decode".into())
            .spawn(move || {
                for raw in raw_rx {
                    let mut items = decode_batch(
                        &pool,
                        &raw.path,
                        &raw.records,
                        skip_corrupt,
                        decode,
                        &counter,
                    );
                    let stop = raw.error.is_some();
                    // A decoding error inside the batch comes first and ends the stream anyway.
                    if let Some(e) = raw.error
                        && !items.last().is_some_and(|i| i.is_err())
                    {
                        items.push(Err(e));
                    }
                    if tx.send(items).is_err() || stop {
                        return;
                    }
                }
            })
            .map_err(spawn_error)?;
        Ok(Self {
            batches: rx,
            current: Vec::new().into_iter(),
            skipped,
            failed: false,
        })
    }

    /// Records skipped so far under `skip_corrupt`.
    pub fn skipped(&self) -> usize {
        self.skipped.load(Ordering::Relaxed)
    }
}

/// Raw records of one shard, and the error that ended the shard's reading, if any.
struct RawBatch {
    path: PathBuf,
    records: Vec<Record>,
    error: Option<SceneError>,
}

/// The reading stage: the records of every shard in order, in batches of `batch`.
fn read_batches(
    shards: &[(PathBuf, RecordFilter)],
    skip_corrupt: bool,
    batch: usize,
    skipped: &AtomicUsize,
    out: &std::sync::mpsc::SyncSender<RawBatch>,
) {
    for (shard, filter) in shards {
        let mut raw = RawBatch {
            path: shard.clone(),
            records: Vec::with_capacity(batch),
            error: None,
        };
        match RecordReader::open(shard) {
            Ok(records) => {
                for rec in records.only(*filter) {
                    match rec {
                        Ok(r) => raw.records.push(r),
                        Err(e) if skip_corrupt && e.is_skippable_record() => {
                            tracing::warn!("skipping corrupt record: {e}");
                            skipped.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => {
                            raw.error = Some(e);
                            break;
                        }
                    }
                    if raw.records.len() == batch {
                        let full = std::mem::replace(&mut raw.records, Vec::with_capacity(batch));
                        let part = RawBatch {
                            path: shard.clone(),
                            records: full,
                            error: None,
                        };
                        if out.send(part).is_err() {
                            return;
                        }
                    }
                }
            }
            Err(e) => raw.error = Some(e),
        }
        let stop = raw.error.is_some();
        if out.send(raw).is_err() || stop {
            return;
        }
    }
}

/// Decodes `records` in parallel, in order; skippable failures are dropped and counted when
/// `skip_corrupt`, and the batch ends at the first failure that is not.
fn decode_batch<T: Send>(
    pool: &rayon::ThreadPool,
    path: &Path,
    records: &[Record],
    skip_corrupt: bool,
    decode: DecodeRecord<T>,
    skipped: &AtomicUsize,
) -> Vec<Result<T>> {
    let decoded: Vec<Result<T>> =
        pool.install(|| records.par_iter().map(|r| decode(path, r)).collect());
    let mut out = Vec::with_capacity(decoded.len());
    for item in decoded {
        match item {
            Err(e) if skip_corrupt && e.is_skippable_record() => {
                tracing::warn!("skipping corrupt record: {e}");
                skipped.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                out.push(Err(e));
                break;
            }
            Ok(x) => out.push(Ok(x)),
        }
    }
    out
}

impl<T> Iterator for OrderedDecoder<T> {
    type Item = Result<T>;

    fn next(&mut self) -> Option<Result<T>> {
        if self.failed {
            return None;
        }
        loop {
            if let Some(item) = self.current.next() {
                self.failed = item.is_err();
                return Some(item);
            }
            self.current = self.batches.recv().ok()?.into_iter();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tfrecord::RecordWriter;

    fn decode_u32(path: &Path, r: &Record) -> Result<u32> {
        let bytes: [u8; 4] = r
            .data
            .as_slice()
            .try_into()
            .map_err(|_| SceneError::Decode {
                path: path.to_path_buf(),
                record: r.index,
                offset: r.offset,
                message: "u32",
                detail: format!("{} bytes", r.data.len()),
            })?;
        Ok(u32::from_le_bytes(bytes))
    }

    fn shard(dir: &Path, name: &str, values: &[&[u8]]) -> PathBuf {
        let p = dir.join(name);
        let mut w = RecordWriter::create(&p).unwrap();
        for v in values {
            w.write(v).unwrap();
        }
        w.finish().unwrap();
        p
    }

    #[test]
    fn order_is_file_then_record_order_for_any_thread_count() {
        let dir = std::env::temp_dir().join(format!("redmotion-ordered-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut shards = Vec::new();
        let mut want = Vec::new();
        for s in 0..3u32 {
            let values: Vec<[u8; 4]> = (0..37u32).map(|i| (s * 100 + i).to_le_bytes()).collect();
            want.extend((0..37u32).map(|i| s * 100 + i));
            let refs: Vec<&[u8]> = values.iter().map(|v| v.as_slice()).collect();
            shards.push(shard(&dir, &format!("s{s}"), &refs));
        }
        for threads in [1, 2, 5] {
            let got: Vec<u32> = OrderedDecoder::start(shards.clone(), false, threads, decode_u32)
                .unwrap()
                .collect::<Result<_>>()
                .unwrap();
            assert_eq!(got, want, "threads {threads}");
        }
        // A record that does not decode: an error in its place (then the end), or skipped.
        let bad = shard(
            &dir,
            "bad",
            &[&1u32.to_le_bytes(), b"xx", &3u32.to_le_bytes()],
        );
        let items: Vec<Result<u32>> =
            OrderedDecoder::start(vec![bad.clone()], false, 2, decode_u32)
                .unwrap()
                .collect();
        assert_eq!(items.len(), 2);
        assert!(
            items[1]
                .as_ref()
                .unwrap_err()
                .to_string()
                .contains("record 1")
        );
        let mut skipping = OrderedDecoder::start(vec![bad], true, 2, decode_u32).unwrap();
        let got: Vec<u32> = skipping.by_ref().collect::<Result<_>>().unwrap();
        assert_eq!(got, vec![1, 3]);
        assert_eq!(skipping.skipped(), 1);
        std::fs::remove_dir_all(&dir).ok();
    }
}
