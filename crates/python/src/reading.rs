//! Streaming readers: WOMD `Scenario` shards, WOMD v1.0 `tf.Example` shards and AV2 scenario
//! folders, decoded on our own threads while Python works on what has arrived; items come in
//! file and record order whatever the threads' timing. The GIL is released while waiting.
//! TFRecord shards go through `scene::parallel::OrderedDecoder` (records of one file decoded in
//! parallel); AV2 folders are spread over threads here, one folder per item.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use pyo3::prelude::*;
use scene::parallel::OrderedDecoder;
use scene::womd::tf_example::ExampleScene;

use crate::errors::{PyResultExt, ToPyErr, invalid};
use crate::scenario::{PyExample, PyScenario};

/// Items decoded ahead per thread: enough to hide decoding behind Python's work, little memory.
const AHEAD: usize = 8;

/// What a reader thread sends.
enum Msg<T> {
    Item(Result<T, PyErrText>),
    /// The end of one shard, with the records it skipped.
    EndOfShard {
        skipped: usize,
    },
}

/// An error crossing threads: the exception kind and its message.
struct PyErrText {
    os: bool,
    text: String,
}

impl PyErrText {
    fn of_scene(e: scene::SceneError) -> Self {
        Self {
            os: matches!(e, scene::SceneError::Io { .. }),
            text: e.to_string(),
        }
    }

    fn into_py(self) -> PyErr {
        if self.os {
            pyo3::exceptions::PyOSError::new_err(self.text)
        } else {
            invalid(self.text)
        }
    }
}

/// Reads one shard, sending each item; returns the number of skipped records, or `None` when
/// the receiver is gone.
type ShardFn<T> = fn(&Path, bool, &SyncSender<Msg<T>>) -> Option<usize>;

fn av2_dir(path: &Path, _skip: bool, tx: &SyncSender<Msg<scene::Scenario>>) -> Option<usize> {
    let item = av2::read_scenario_dir(path).map_err(|e| PyErrText {
        os: false,
        text: e.to_string(),
    });
    tx.send(Msg::Item(item)).ok()?;
    Some(0)
}

/// The ordered, threaded stream over shards.
struct Stream<T> {
    receivers: Vec<Receiver<Msg<T>>>,
    shards: usize,
    next_shard: usize,
    skipped: usize,
    failed: bool,
}

impl<T: Send + 'static> Stream<T> {
    fn start(shards: Vec<PathBuf>, skip: bool, read: ShardFn<T>, threads: usize) -> Self {
        let n = shards.len();
        let threads = threads.clamp(1, n.max(1));
        let mut receivers = Vec::with_capacity(threads);
        for w in 0..threads {
            let (tx, rx) = sync_channel(AHEAD);
            let mine: Vec<PathBuf> = shards.iter().skip(w).step_by(threads).cloned().collect();
            std::thread::spawn(move || {
                for shard in &mine {
                    let Some(skipped) = read(shard, skip, &tx) else {
                        return;
                    };
                    if tx.send(Msg::EndOfShard { skipped }).is_err() {
                        return;
                    }
                }
            });
            receivers.push(rx);
        }
        Self {
            receivers,
            shards: n,
            next_shard: 0,
            skipped: 0,
            failed: false,
        }
    }

    /// The next item in shard order (blocking).
    fn next(&mut self) -> Option<Result<T, PyErrText>> {
        if self.failed {
            return None;
        }
        while self.next_shard < self.shards {
            let rx = &self.receivers[self.next_shard % self.receivers.len()];
            match rx.recv() {
                Ok(Msg::Item(Ok(x))) => return Some(Ok(x)),
                Ok(Msg::Item(Err(e))) => {
                    self.failed = true;
                    return Some(Err(e));
                }
                Ok(Msg::EndOfShard { skipped }) => {
                    self.skipped += skipped;
                    self.next_shard += 1;
                }
                Err(_) => return None,
            }
        }
        None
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

/// Shard `shard_index` of `num_shards` (every n-th file), for workers of a data loader.
fn select(shards: Vec<PathBuf>, shard_index: usize, num_shards: usize) -> PyResult<Vec<PathBuf>> {
    if num_shards == 0 || shard_index >= num_shards {
        return Err(invalid(format!(
            "shard_index {shard_index} of num_shards {num_shards}: need 0 <= shard_index < num_shards"
        )));
    }
    Ok(shards
        .into_iter()
        .skip(shard_index)
        .step_by(num_shards)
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
    Av2(Stream<scene::Scenario>),
}

impl Source {
    fn next(&mut self) -> Option<Result<scene::Scenario, PyErrText>> {
        match self {
            Source::Records(d) => d.next().map(|r| r.map_err(PyErrText::of_scene)),
            Source::Av2(s) => s.next(),
        }
    }

    fn skipped(&self) -> usize {
        match self {
            Source::Records(d) => d.skipped(),
            Source::Av2(s) => s.skipped,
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
            Some(Err(e)) => Err(e.into_py()),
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
/// `shard_index`/`num_shards` keep every `num_shards`-th file starting at `shard_index` (one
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
    let files = select(list_shards(paths)?, shard_index, num_shards)?;
    let decoder = OrderedDecoder::start(
        files.clone(),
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
    let files = select(list_shards(paths)?, shard_index, num_shards)?;
    let decoder = OrderedDecoder::start(
        files.clone(),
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
    let dirs = select(list_av2_scenarios(paths)?, shard_index, num_shards)?;
    let stream = Stream::start(
        dirs.clone(),
        false,
        av2_dir,
        threads.unwrap_or_else(self::threads),
    );
    Ok(ScenarioIterator {
        source: Mutex::new(Source::Av2(stream)),
        files: dirs,
    })
}
