//! Recognising what a user passed: WOMD Scenario shards, WOMD tf.Example shards, or AV2
//! scenario folders, and reading them into scenes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use scene::Scenario;
use scene::shard::{RecordFilter, Shard};
use scene::tfrecord::RecordReader;

/// The format of one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    WomdScenario,
    WomdTfExample,
    Av2,
}

impl InputKind {
    pub fn name(self) -> &'static str {
        match self {
            InputKind::WomdScenario => "womd-scenario",
            InputKind::WomdTfExample => "womd-tf-example",
            InputKind::Av2 => "av2",
        }
    }
}

/// One resolved input: a TFRecord shard or an AV2 scenario folder.
#[derive(Debug, Clone)]
pub struct Input {
    pub path: PathBuf,
    pub kind: InputKind,
    /// The records of this input that the command's job shard reads (all without `--shard`).
    pub records: RecordFilter,
}

fn is_av2_scenario_dir(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries.filter_map(|e| e.ok()).any(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.starts_with("scenario_") && name.ends_with(".parquet")
            })
        })
        .unwrap_or(false)
}

/// Detects the record type of a TFRecord shard from its first record.
fn tfrecord_kind(path: &Path) -> Result<InputKind> {
    let first = RecordReader::open(path)?
        .next()
        .with_context(|| format!("{}: no record", path.display()))??;
    if scene::womd::decode_scenario(path, &first).is_ok() {
        return Ok(InputKind::WomdScenario);
    }
    if scene::womd::tf_example::ExampleScene::decode(path, &first).is_ok() {
        return Ok(InputKind::WomdTfExample);
    }
    // Neither: report the Scenario decoder's error, which names record and offset.
    scene::womd::decode_scenario(path, &first)?;
    unreachable!("decode_scenario failed above")
}

/// Resolves user inputs (files, directories, globs; AV2 scenario or split folders).
pub fn resolve(inputs: &[PathBuf]) -> Result<Vec<Input>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() && (is_av2_scenario_dir(input) || has_av2_subdirs(input)) {
            for dir in av2::find_scenario_dirs(std::slice::from_ref(input))? {
                out.push(Input {
                    path: dir,
                    kind: InputKind::Av2,
                    records: RecordFilter::ALL,
                });
            }
            continue;
        }
        for path in scene::inputs::expand(std::slice::from_ref(input))? {
            let kind = tfrecord_kind(&path)?;
            out.push(Input {
                path,
                kind,
                records: RecordFilter::ALL,
            });
        }
    }
    if out.is_empty() {
        bail!("no inputs");
    }
    Ok(out)
}

/// The inputs of one job shard (see [`scene::shard`]): what [`resolve`] finds, split by
/// `shard`. Says on stderr how much of the input the shard took.
pub fn resolve_shard(inputs: &[PathBuf], shard: Shard) -> Result<Vec<Input>> {
    let all = resolve(inputs)?;
    if shard.is_whole() {
        return Ok(all);
    }
    let mine: Vec<Input> = shard
        .select(&all)
        .into_iter()
        // An AV2 folder is one record: a shard that does not keep record 0 skips the folder.
        .filter(|(i, keep)| i.kind != InputKind::Av2 || keep.keeps(0))
        .map(|(i, keep)| Input { records: keep, ..i })
        .collect();
    let by_records = mine.iter().any(|i| !i.records.is_all());
    say_shard_inputs(shard, mine.len(), all.len(), by_records);
    Ok(mine)
}

/// Says on stderr which part of the inputs a shard reads.
pub fn say_shard_inputs(shard: Shard, taken: usize, total: usize, by_records: bool) {
    eprintln!(
        "shard {shard}: {taken} of {total} inputs{}",
        if by_records {
            format!(
                " (every {}th record: fewer inputs than shards)",
                shard.count
            )
        } else {
            String::new()
        }
    );
}

/// [`say_shard_inputs`] for ground-truth paths that a library function splits itself
/// (`metrics::evaluate_womd_shard` and friends split exactly so).
pub fn say_ground_truth_shard(shard: Shard, paths: &[PathBuf], av2: bool) -> Result<()> {
    if shard.is_whole() {
        return Ok(());
    }
    let items = if av2 {
        av2::find_scenario_dirs(paths)?
    } else {
        scene::inputs::expand(paths)?
    };
    let picked = shard.select(&items);
    let by_records = !av2 && picked.iter().any(|(_, f)| !f.is_all());
    let taken = if av2 {
        picked.iter().filter(|(_, f)| f.keeps(0)).count()
    } else {
        picked.len()
    };
    say_shard_inputs(shard, taken, items.len(), by_records);
    Ok(())
}

fn has_av2_subdirs(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .any(|e| e.path().is_dir() && is_av2_scenario_dir(&e.path()))
        })
        .unwrap_or(false)
}

/// Calls `f` for every scenario of `input`, streaming (one record at a time for TFRecords).
/// Returns the number of corrupt records skipped (only with `skip_corrupt`).
pub fn for_each_scenario(
    input: &Input,
    skip_corrupt: bool,
    mut f: impl FnMut(Scenario) -> Result<()>,
) -> Result<usize> {
    match input.kind {
        InputKind::WomdScenario => {
            let mut reader = scene::womd::ScenarioReader::open(&input.path)?
                .only(input.records)
                .skip_corrupt(skip_corrupt);
            for s in reader.by_ref() {
                f(s?)?;
            }
            Ok(reader.skipped())
        }
        InputKind::WomdTfExample => {
            let mut skipped = 0;
            for ex in scene::womd::tf_example::ExampleReader::open(&input.path)?.only(input.records)
            {
                match ex.and_then(|e| e.to_scenario()) {
                    Ok(s) => f(s)?,
                    // One bad record (framing intact) is skipped; broken framing ends the file.
                    Err(e) if skip_corrupt && e.is_skippable_record() => {
                        tracing::warn!("skipping corrupt record: {e}");
                        skipped += 1;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            Ok(skipped)
        }
        InputKind::Av2 => {
            f(av2::read_scenario_dir(&input.path)?)?;
            Ok(0)
        }
    }
}
