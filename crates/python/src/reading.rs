//! Streaming readers: WOMD `Scenario` shards, WOMD v1.0 `tf.Example` shards and AV2 scenario
//! folders, decoded on our own threads while Python works on what has arrived; items come in
//! file and record order whatever the threads' timing. The GIL is released while waiting.
//! TFRecord shards go through `scene::parallel::OrderedDecoder` (records of one file decoded in
//! parallel); AV2 folders are spread over threads here, one folder per item.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, sync_channel};

use pyo3::prelude::*;
use scene::parallel::OrderedDecoder;
use scene::shard::{RecordFilter, Shard};
use scene::womd::tf_example::ExampleScene;

use crate::errors::{PyResultExt, ToPyErr, invalid};
use crate::scenario::{PyExample, PyScenario};

/// Folders read ahead per thread: enough to hide reading behind Python's work, little memory.
const AHEAD: usize = 8;

/// AV2 scenario folders read on `threads` threads, handed out in folder order: thread w reads
/// folders w, w + n, w + 2n, ... into its own bounded channel, and folder i is taken from
/// channel i mod n.
struct Av2Stream {
    receivers: Vec<Receiver<Result<scene::Scenario, av2::Av2Error>>>,
    folders: usize,
    next: usize,
    failed: bool,
}

impl Av2Stream {
    fn start(folders: Vec<PathBuf>, threads: usize) -> Self {
        let n = folders.len();
        let threads = threads.clamp(1, n.max(1));
        let receivers = (0..threads)
            .map(|w| {
                let (tx, rx) = sync_channel(AHEAD);
                let mine: Vec<PathBuf> = folders.iter().skip(w).step_by(threads).cloned().collect();
                std::thread::spawn(move || {
                    for dir in &mine {
                        if tx.send(av2::read_scenario_dir(dir)).is_err() {
                            return;
                        }
                    }
                });
                rx
            })
            .collect();
        Self {
            receivers,
            folders: n,
            next: 0,
            failed: false,
        }
    }

    /// The next scenario in folder order (blocking); nothing more after an error.
    fn next(&mut self) -> Option<Result<scene::Scenario, av2::Av2Error>> {
        if self.failed || self.next >= self.folders {
            return None;
        }
        let item = self.receivers[self.next % self.receivers.len()]
            .recv()
            .ok()?;
        self.next += 1;
        self.failed = item.is_err();
        Some(item)
    }
}

fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `paths` as given from Python: one path or a list of paths.
pub fn paths_arg(paths: &Bound<'_, PyAny>) -> PyResult<Vec<PathBuf>> {
    if let Ok(p) = paths.extract::<PathBuf>() {
        return Ok(vec![p]);
    }
    paths
        .extract::<Vec<PathBuf>>()
        .map_err(|_| invalid("paths: expected a path (str or os.PathLike) or a list of paths"))
}

/// Part `shard_index` of `num_shards` of `items`, split exactly as the CLI's `--shard I/N`
/// splits them (`scene::shard`): contiguous blocks of files, or every n-th record of every file
/// when there are fewer files than shards.
fn select(
    items: Vec<PathBuf>,
    shard_index: usize,
    num_shards: usize,
) -> PyResult<Vec<(PathBuf, RecordFilter)>> {
    let shard = Shard::new(shard_index, num_shards).map_err(|_| {
        invalid(format!(
            "shard_index {shard_index} of num_shards {num_shards}: need 0 <= shard_index < num_shards"
        ))
    })?;
    Ok(shard.select(&items))
}

/// [`select`] of AV2 folders (one scenario each: a folder is read when its record 0 is kept).
fn select_folders(
    items: Vec<PathBuf>,
    shard_index: usize,
    num_shards: usize,
) -> PyResult<Vec<PathBuf>> {
    Ok(select(items, shard_index, num_shards)?
        .into_iter()
        .filter(|(_, keep)| keep.keeps(0))
        .map(|(d, _)| d)
        .collect())
}

/// The TFRecord files of `paths` (files, directories, globs), sorted, without duplicates.
#[pyfunction]
pub fn list_shards(paths: &Bound<'_, PyAny>) -> PyResult<Vec<PathBuf>> {
    let paths = paths_arg(paths)?;
    scene::inputs::expand(&paths).map_err(ToPyErr::to_py)
}

/// The AV2 scenario folders below `paths`, sorted, without duplicates.
#[pyfunction]
pub fn list_av2_scenarios(paths: &Bound<'_, PyAny>) -> PyResult<Vec<PathBuf>> {
    let paths = paths_arg(paths)?;
    av2::find_scenario_dirs(&paths).map_err(ToPyErr::to_py)
}

/// An iterator of `Scenario`s (from `womd.read` or `av2.read`).
#[pyclass(name = "ScenarioIterator", module = "redmotion._redmotion")]
pub struct ScenarioIterator {
    source: Mutex<Source>,
    files: Vec<PathBuf>,
}

/// Where a `ScenarioIterator`'s scenes come from.
enum Source {
    Records(OrderedDecoder<scene::Scenario>),
    Av2(Av2Stream),
}

impl Source {
    fn next(&mut self) -> Option<PyResult<scene::Scenario>> {
        match self {
            Source::Records(d) => d.next().map(|r| r.py()),
            Source::Av2(s) => s.next().map(|r| r.py()),
        }
    }

    fn skipped(&self) -> usize {
        match self {
            Source::Records(d) => d.skipped(),
            Source::Av2(_) => 0,
        }
    }
}

#[pymethods]
impl ScenarioIterator {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<PyScenario>> {
        let item = py.detach(|| self.source.lock().map(|mut s| s.next()).map_err(|_| ()));
        match item.map_err(|_| invalid("reader state poisoned by an earlier panic"))? {
            Some(Ok(s)) => Ok(Some(PyScenario::new(s))),
            Some(Err(e)) => Err(e),
            None => Ok(None),
        }
    }

    /// Records skipped so far (`skip_corrupt=True`).
    #[getter]
    fn skipped(&self) -> usize {
        self.source.lock().map_or(0, |s| s.skipped())
    }

    /// The files (WOMD) or scenario folders (AV2) this iterator reads, in order.
    #[getter]
    fn files(&self) -> Vec<PathBuf> {
        self.files.clone()
    }
}

/// An iterator of `Example`s (from `womd.read_examples`).
#[pyclass(name = "ExampleIterator", module = "redmotion._redmotion")]
pub struct ExampleIterator {
    stream: Mutex<OrderedDecoder<ExampleScene>>,
    files: Vec<PathBuf>,
}

#[pymethods]
impl ExampleIterator {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<PyExample>> {
        let item = py.detach(|| self.stream.lock().map(|mut s| s.next()).map_err(|_| ()));
        match item.map_err(|_| invalid("reader state poisoned by an earlier panic"))? {
            Some(Ok(e)) => Ok(Some(PyExample {
                inner: std::sync::Arc::new(e),
            })),
            Some(Err(e)) => Err(e.to_py()),
            None => Ok(None),
        }
    }

    /// Records skipped so far (`skip_corrupt=True`).
    #[getter]
    fn skipped(&self) -> usize {
        self.stream.lock().map_or(0, |s| s.skipped())
    }

    #[getter]
    fn files(&self) -> Vec<PathBuf> {
        self.files.clone()
    }
}

/// Streams the `Scenario` records of WOMD TFRecord files.
///
/// `paths`: a file, directory or glob (`"training.tfrecord-*"`), or a list of them. Both
/// TFRecord CRCs are checked; a bad record raises `RedmotionError` naming file, record and byte
/// offset. `skip_corrupt=True` skips records that do not decode (or whose data CRC is wrong)
/// and counts them in `.skipped`; a broken frame still ends the file with an error.
/// `shard_index`/`num_shards` read one part, split as the CLI's `--shard I/N` splits (one
/// part per data-loader worker or node). `threads`: decoding threads (default: all cores).
#[pyfunction]
#[pyo3(signature = (paths, skip_corrupt = false, shard_index = 0, num_shards = 1, threads = None))]
pub fn read_womd(
    paths: &Bound<'_, PyAny>,
    skip_corrupt: bool,
    shard_index: usize,
    num_shards: usize,
    threads: Option<usize>,
) -> PyResult<ScenarioIterator> {
    let parts = select(list_shards(paths)?, shard_index, num_shards)?;
    let files = parts.iter().map(|(f, _)| f.clone()).collect();
    let decoder = OrderedDecoder::start_filtered(
        parts,
        skip_corrupt,
        threads.unwrap_or_else(self::threads),
        scene::womd::decode_scenario,
    )
    .py()?;
    Ok(ScenarioIterator {
        source: Mutex::new(Source::Records(decoder)),
        files,
    })
}

/// Streams the `tf.Example` records of WOMD v1.0 TFRecord files (arguments as `read`).
#[pyfunction]
#[pyo3(signature = (paths, skip_corrupt = false, shard_index = 0, num_shards = 1, threads = None))]
pub fn read_examples(
    paths: &Bound<'_, PyAny>,
    skip_corrupt: bool,
    shard_index: usize,
    num_shards: usize,
    threads: Option<usize>,
) -> PyResult<ExampleIterator> {
    let parts = select(list_shards(paths)?, shard_index, num_shards)?;
    let files = parts.iter().map(|(f, _)| f.clone()).collect();
    let decoder = OrderedDecoder::start_filtered(
        parts,
        skip_corrupt,
        threads.unwrap_or_else(self::threads),
        ExampleScene::decode,
    )
    .py()?;
    Ok(ExampleIterator {
        stream: Mutex::new(decoder),
        files,
    })
}

/// Streams AV2 scenarios: `paths` are scenario folders, `scenario_*.parquet` files, or folders
/// above them (a split, the dataset root). `shard_index`/`num_shards` split the folders.
#[pyfunction]
#[pyo3(signature = (paths, shard_index = 0, num_shards = 1, threads = None))]
pub fn read_av2(
    paths: &Bound<'_, PyAny>,
    shard_index: usize,
    num_shards: usize,
    threads: Option<usize>,
) -> PyResult<ScenarioIterator> {
    let dirs = select_folders(list_av2_scenarios(paths)?, shard_index, num_shards)?;
    let stream = Av2Stream::start(dirs.clone(), threads.unwrap_or_else(self::threads));
    Ok(ScenarioIterator {
        source: Mutex::new(Source::Av2(stream)),
        files: dirs,
    })
}
