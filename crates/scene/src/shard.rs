//! Splitting a batch job into shards that a cluster scheduler runs as independent tasks.
//!
//! A [`Shard`] is "part `index` of `count`". Inputs are split deterministically, from the input
//! list alone (no file is opened to decide): with at least as many input files as shards, each
//! shard takes a contiguous block of files (so shard outputs concatenated in shard order keep the
//! single-process order); with fewer files than shards, every shard reads every file and keeps
//! the records whose `(file position + record index) % count` is its index ([`RecordFilter`]).
//! Every record therefore belongs to exactly one shard, whatever `count` is. Record-level parts
//! are balanced to within one record per file when every file holds at least `count` records
//! (few large files, the case this is for); they are not counted first, so that no file is read
//! to plan the split.
//!
//! [`Shard::resolve`] picks the shard of a command: an explicit `--shard I/N`, else a SLURM job
//! array (`SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_COUNT`, `SLURM_ARRAY_TASK_MIN`,
//! `SLURM_ARRAY_TASK_STEP`), else a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, with the
//! count in [`SHARD_COUNT_ENV`]), else the whole input.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use crate::error::{Result, SceneError};

/// The environment variable that gives the shard count next to Kubernetes'
/// `JOB_COMPLETION_INDEX` (an Indexed Job's manifest sets it to its `completions`).
pub const SHARD_COUNT_ENV: &str = "REDMOTION_SHARD_COUNT";

/// Part `index` (0-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// Where a command's shard came from, for its log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardSource {
    /// `--shard I/N` (or the Python API's `shard=`).
    Flag,
    /// A SLURM job array task.
    Slurm,
    /// A Kubernetes Indexed Job pod.
    Kubernetes,
    /// No flag and no scheduler: the whole input.
    Whole,
}

impl fmt::Display for ShardSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ShardSource::Flag => "--shard",
            ShardSource::Slurm => "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT",
            ShardSource::Kubernetes => "JOB_COMPLETION_INDEX/REDMOTION_SHARD_COUNT",
            ShardSource::Whole => "no --shard and no scheduler array",
        })
    }
}

impl Shard {
    /// The whole input as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Part `index` of `count`; `index < count` and `count > 0`.
    pub fn new(index: usize, count: usize) -> Result<Self> {
        if count == 0 || index >= count {
            return Err(SceneError::Shard {
                what: format!("shard {index} of {count}: needs 0 <= index < count"),
            });
        }
        Ok(Self { index, count })
    }

    pub fn is_whole(&self) -> bool {
        self.count == 1
    }

    /// The shard of a command: `flag` when given, else the scheduler's environment, else the
    /// whole input. A scheduler variable that is set but malformed is an error (a task must not
    /// silently process everything, or nothing).
    pub fn resolve(flag: Option<Shard>) -> Result<(Shard, ShardSource)> {
        Self::resolve_with(flag, &|name| std::env::var(name).ok())
    }

    /// [`Shard::resolve`] with the environment given as a lookup (for tests).
    pub fn resolve_with(
        flag: Option<Shard>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<(Shard, ShardSource)> {
        if let Some(s) = flag {
            return Ok((s, ShardSource::Flag));
        }
        let number = |name: &str| -> Result<Option<usize>> {
            match env(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<usize>()
                    .map(Some)
                    .map_err(|_| SceneError::Shard {
                        what: format!("{name}={v:?} is not a non-negative integer"),
                    }),
            }
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| SceneError::Shard {
                what: "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not".into(),
            })?;
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            // `--array=1-8` or `--array=0-14:2` number tasks from MIN in steps of STEP.
            let offset = id.checked_sub(min).ok_or_else(|| SceneError::Shard {
                what: format!("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"),
            })?;
            if offset % step != 0 {
                return Err(SceneError::Shard {
                    what: format!(
                        "SLURM_ARRAY_TASK_ID {id} is not MIN {min} plus a multiple of STEP {step}"
                    ),
                });
            }
            let shard = Shard::new(offset / step, count).map_err(|_| SceneError::Shard {
                what: format!(
                    "SLURM array task {id} (MIN {min}, STEP {step}) is task {} of {count}: a \
                     job array with gaps (--array=0,3,7) cannot be a shard list; use --shard I/N",
                    offset / step
                ),
            })?;
            return Ok((shard, ShardSource::Slurm));
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number(SHARD_COUNT_ENV)?.ok_or_else(|| SceneError::Shard {
                what: format!(
                    "JOB_COMPLETION_INDEX is set but {SHARD_COUNT_ENV} is not: set it to the \
                     Job's completions, or pass --shard I/N"
                ),
            })?;
            let shard = Shard::new(index, count).map_err(|_| SceneError::Shard {
                what: format!(
                    "JOB_COMPLETION_INDEX {index} is not below {SHARD_COUNT_ENV} {count}"
                ),
            })?;
            return Ok((shard, ShardSource::Kubernetes));
        }
        Ok((Shard::WHOLE, ShardSource::Whole))
    }

    /// The items of this shard and, for each, which of its records to keep (see the module
    /// docs). `items` must be in a fixed order (sorted file lists, as [`crate::inputs::expand`]
    /// gives).
    pub fn select<T: Clone>(&self, items: &[T]) -> Vec<(T, RecordFilter)> {
        let n = items.len();
        if self.count == 1 {
            return items
                .iter()
                .map(|t| (t.clone(), RecordFilter::ALL))
                .collect();
        }
        if n >= self.count {
            let (lo, hi) = (
                self.index * n / self.count,
                (self.index + 1) * n / self.count,
            );
            return items[lo..hi]
                .iter()
                .map(|t| (t.clone(), RecordFilter::ALL))
                .collect();
        }
        items
            .iter()
            .enumerate()
            .map(|(j, t)| {
                let filter = RecordFilter {
                    stride: self.count,
                    // Record r of item j is kept when (j + r) % count == index.
                    offset: (self.index + self.count - j % self.count) % self.count,
                };
                (t.clone(), filter)
            })
            .collect()
    }

    /// `00001-of-00003`: the suffix of per-shard file names (zero-padded like WOMD's shards, so
    /// that names sort in shard order).
    pub fn suffix(&self) -> String {
        format!("{:05}-of-{:05}", self.index, self.count)
    }

    /// The per-shard variant of an output path: `preds.binproto` -> `preds-00001-of-00003.binproto`
    /// (unchanged for the whole input).
    pub fn output_path(&self, path: &Path) -> std::path::PathBuf {
        if self.is_whole() {
            return path.to_path_buf();
        }
        rename_keeping_extensions(path, |stem, ext| format!("{stem}-{}{ext}", self.suffix()))
    }
}

/// `path` with its file name made by `name(stem, extensions)`, where the extensions are
/// everything from the first dot (`preds.tar.gz` -> `preds`, `.tar.gz`), so that multi-part
/// extensions, which writers go by, stay at the end.
pub fn rename_keeping_extensions(
    path: &Path,
    name: impl FnOnce(&str, &str) -> String,
) -> std::path::PathBuf {
    let file = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (stem, ext) = match file.find('.') {
        Some(0) | None => (file.as_str(), ""),
        Some(i) => (&file[..i], &file[i..]),
    };
    path.with_file_name(name(stem, ext))
}

impl fmt::Display for Shard {
    /// `1/3` (0-based index over count, the `--shard` syntax).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = SceneError;

    /// `I/N` with 0 <= I < N.
    fn from_str(s: &str) -> Result<Self> {
        let bad = || SceneError::Shard {
            what: format!("{s:?} is not I/N (0-based shard index over shard count, e.g. 0/4)"),
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }
}

/// Which records of one file a shard keeps: record `r` when `r % stride == offset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RecordFilter {
    pub stride: usize,
    pub offset: usize,
}

impl RecordFilter {
    /// Every record.
    pub const ALL: RecordFilter = RecordFilter {
        stride: 1,
        offset: 0,
    };

    pub fn keeps(&self, record: usize) -> bool {
        record % self.stride == self.offset
    }

    pub fn is_all(&self) -> bool {
        self.stride == 1
    }
}

impl Default for RecordFilter {
    fn default() -> Self {
        Self::ALL
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let vars: Vec<(String, String)> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| vars.iter().find(|(k, _)| k == name).map(|(_, v)| v.clone())
    }

    #[test]
    fn parses_and_rejects() {
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
        for bad in ["3/3", "0/0", "1", "a/2", "-1/2", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        assert_eq!(Shard { index: 1, count: 3 }.to_string(), "1/3");
    }

    /// Every record of every file lands in exactly one shard, for file counts below, at and
    /// above the shard count.
    #[test]
    fn every_record_in_exactly_one_shard() {
        for files in 1..9usize {
            for count in 1..7usize {
                let items: Vec<usize> = (0..files).collect();
                let records = 5;
                let mut owner = vec![vec![None; records]; files];
                for index in 0..count {
                    let shard = Shard::new(index, count).unwrap();
                    for (j, filter) in shard.select(&items) {
                        for (r, slot) in owner[j].iter_mut().enumerate() {
                            if filter.keeps(r) {
                                assert_eq!(*slot, None, "record {r} of file {j} taken twice");
                                *slot = Some(index);
                            }
                        }
                    }
                }
                assert!(
                    owner.iter().flatten().all(Option::is_some),
                    "{files} files, {count} shards"
                );
            }
        }
        // Contiguous blocks when there are enough files.
        let items: Vec<usize> = (0..7).collect();
        let blocks: Vec<Vec<usize>> = (0..3)
            .map(|i| {
                Shard::new(i, 3)
                    .unwrap()
                    .select(&items)
                    .into_iter()
                    .map(|(j, _)| j)
                    .collect()
            })
            .collect();
        assert_eq!(blocks, vec![vec![0, 1], vec![2, 3], vec![4, 5, 6]]);
    }

    #[test]
    fn scheduler_environments() {
        let (s, src) = Shard::resolve_with(None, &env(&[])).unwrap();
        assert_eq!((s, src), (Shard::WHOLE, ShardSource::Whole));
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::resolve_with(None, &slurm).unwrap().0,
            Shard::new(2, 4).unwrap()
        );
        // --array=1-4: tasks 1..=4 are shards 0..=3.
        let one_based = env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]);
        assert_eq!(
            Shard::resolve_with(None, &one_based).unwrap().0,
            Shard::new(3, 4).unwrap()
        );
        // --array=0-6:2
        let stepped = env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]);
        assert_eq!(
            Shard::resolve_with(None, &stepped).unwrap().0,
            Shard::new(2, 4).unwrap()
        );
        let gaps = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert!(Shard::resolve_with(None, &gaps).is_err());
        assert!(Shard::resolve_with(None, &env(&[("SLURM_ARRAY_TASK_ID", "1")])).is_err());
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1"), (SHARD_COUNT_ENV, "2")]);
        let (s, src) = Shard::resolve_with(None, &k8s).unwrap();
        assert_eq!(
            (s, src),
            (Shard::new(1, 2).unwrap(), ShardSource::Kubernetes)
        );
        assert!(Shard::resolve_with(None, &env(&[("JOB_COMPLETION_INDEX", "1")])).is_err());
        assert!(Shard::resolve_with(None, &env(&[("JOB_COMPLETION_INDEX", "x")])).is_err());
        // The flag wins over the scheduler.
        let (s, src) = Shard::resolve_with(Some(Shard::WHOLE), &slurm).unwrap();
        assert_eq!((s, src), (Shard::WHOLE, ShardSource::Flag));
    }

    #[test]
    fn output_paths() {
        let s = Shard::new(1, 3).unwrap();
        assert_eq!(
            s.output_path(Path::new("out/preds.tar.gz")),
            Path::new("out/preds-00001-of-00003.tar.gz")
        );
        assert_eq!(
            s.output_path(Path::new("m.state")),
            Path::new("m-00001-of-00003.state")
        );
        assert_eq!(
            Shard::WHOLE.output_path(Path::new("m.state")),
            Path::new("m.state")
        );
    }
}
