//! Writing a synthetic dataset: real WOMD `Scenario` TFRecord shards, or the Argoverse 2
//! folder layout. Scenarios are generated in parallel (rayon) and written in index order, so
//! the files depend only on the seed, never on the number of threads.

use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::world::{Timeline, generate_scenario_on};
use rayon::prelude::*;
use scene::shard::Shard;
use scene::{ObjectType, Scenario};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Name stem of the WOMD shards (`synthetic.tfrecord-00000-of-00004`).
pub const SHARD_STEM: &str = "synthetic.tfrecord";
/// Hidden manifest written next to the data (hidden, so shard discovery skips it).
pub const MANIFEST: &str = ".synth-manifest.json";

/// The file layout of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OutputFormat {
    /// WOMD `Scenario` protos in TFRecord shards, 91 steps at 10 Hz (current step 10).
    Womd,
    /// Argoverse 2 scenario folders (`<id>/scenario_<id>.parquet` + map JSON), 110 steps at
    /// 10 Hz (current step 49).
    Av2,
}

impl OutputFormat {
    /// The time grid scenes of this format are generated on.
    pub fn timeline(self) -> Timeline {
        match self {
            OutputFormat::Womd => Timeline::WOMD,
            OutputFormat::Av2 => Timeline::AV2,
        }
    }
}

/// What [`write_dataset`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// The folder written into.
    pub out_dir: PathBuf,
    pub format: OutputFormat,
    pub seed: u64,
    /// Scenarios written (indices `0..scenarios`).
    pub scenarios: usize,
    /// WOMD shards, or AV2 scenario folders, in order.
    pub files: Vec<PathBuf>,
    /// Tracks over all scenarios, and how many of them are vehicles, pedestrians and cyclists.
    pub tracks: usize,
    pub vehicles: usize,
    pub pedestrians: usize,
    pub cyclists: usize,
    /// Tracks to predict over all scenarios.
    pub tracks_to_predict: usize,
    /// Map features over all scenarios.
    pub map_features: usize,
    /// Scenes with traffic signals (the others are all-way stops).
    pub signalised: usize,
}

/// The manifest stored as [`MANIFEST`]: enough to regenerate the dataset.
#[derive(Debug, Clone, Serialize)]
struct Manifest<'a> {
    generator: &'static str,
    seed: u64,
    scenarios: usize,
    format: OutputFormat,
    shard_size: usize,
    config: &'a SynthConfig,
}

/// Name of shard `k` of `total`.
pub fn shard_name(k: usize, total: usize) -> String {
    format!("{SHARD_STEM}-{k:05}-of-{total:05}")
}

/// Generates `n_scenarios` scenarios (indices `0..n`) with `seed` and writes them under
/// `out_dir` (created if needed): WOMD shards of `shard_size` scenarios each, or one AV2
/// folder per scenario (`shard_size` then only sets how many are generated at once).
/// `progress` is called with the number of scenarios written so far, in increasing order.
pub fn write_dataset(
    config: &SynthConfig,
    out_dir: &Path,
    n_scenarios: usize,
    seed: u64,
    format: OutputFormat,
    shard_size: usize,
    progress: impl Fn(usize),
) -> Result<DatasetSummary, SynthError> {
    write_dataset_shard(
        config,
        out_dir,
        n_scenarios,
        seed,
        format,
        shard_size,
        Shard::WHOLE,
        progress,
    )
}

/// The scenario indices (in order) that `job_shard` writes: whole WOMD files (of `shard_size` scenarios;
/// with fewer files than job shards, file `j` goes to job shard `j`, and the others write
/// nothing), or AV2 scenarios.
pub fn shard_scenarios(
    n_scenarios: usize,
    format: OutputFormat,
    shard_size: usize,
    job_shard: Shard,
) -> Vec<usize> {
    // (A zero shard size is refused by `write_dataset_shard`; here it only must not divide by 0.)
    let unit = match format {
        OutputFormat::Womd => shard_size.max(1),
        OutputFormat::Av2 => 1,
    };
    let units: Vec<usize> = (0..n_scenarios.div_ceil(unit)).collect();
    job_shard
        .select(&units)
        .into_iter()
        .filter(|(_, keep)| keep.keeps(0))
        .flat_map(|(u, _)| u * unit..((u + 1) * unit).min(n_scenarios))
        .collect()
}

/// [`write_dataset`] of one job shard (see [`scene::shard`]): the job's shards, run anywhere
/// in any order, write exactly the files of one unsharded run (each file whole, through a
/// temporary name, so that a killed shard leaves no half file).
#[allow(clippy::too_many_arguments)]
pub fn write_dataset_shard(
    config: &SynthConfig,
    out_dir: &Path,
    n_scenarios: usize,
    seed: u64,
    format: OutputFormat,
    shard_size: usize,
    job_shard: Shard,
    progress: impl Fn(usize),
) -> Result<DatasetSummary, SynthError> {
    config.validate().map_err(SynthError::Config)?;
    if shard_size == 0 {
        return Err(SynthError::Request("shard size must be at least 1".into()));
    }
    std::fs::create_dir_all(out_dir).map_err(|source| SynthError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut summary = DatasetSummary {
        out_dir: out_dir.to_path_buf(),
        format,
        seed,
        scenarios: 0,
        files: Vec::new(),
        tracks: 0,
        vehicles: 0,
        pedestrians: 0,
        cyclists: 0,
        tracks_to_predict: 0,
        map_features: 0,
        signalised: 0,
    };
    let n_shards = n_scenarios.div_ceil(shard_size);
    // Generate a batch at a time so memory stays bounded while all cores are busy.
    let batch = shard_size.max(rayon::current_num_threads() * 4);
    let mut writer: Option<(usize, PathBuf, scene::womd::ScenarioWriter)> = None;
    let indices = shard_scenarios(n_scenarios, format, shard_size, job_shard);
    for part in indices.chunks(batch) {
        let scenes: Vec<Scenario> = part
            .par_iter()
            .map(|&i| dataset_scenario(config, seed, i as u64, format))
            .collect::<Result<_, _>>()?;
        for (&index, scenario) in part.iter().zip(&scenes) {
            match format {
                OutputFormat::Womd => {
                    let shard = index / shard_size;
                    if writer.as_ref().is_none_or(|(k, _, _)| *k != shard) {
                        if let Some((_, path, w)) = writer.take() {
                            finish_file(w, &path)?;
                        }
                        let path = out_dir.join(shard_name(shard, n_shards));
                        let w = scene::womd::ScenarioWriter::create(temporary(&path)).map_err(
                            |source| SynthError::WriteWomd {
                                path: path.clone(),
                                source,
                            },
                        )?;
                        summary.files.push(path.clone());
                        writer = Some((shard, path, w));
                    }
                    let (_, path, w) = writer.as_mut().expect("writer opened above");
                    w.write(scenario).map_err(|source| SynthError::WriteWomd {
                        path: path.clone(),
                        source,
                    })?;
                }
                // Not reached: `dataset_scenario` refuses AV2 without the feature.
                #[cfg(not(feature = "av2"))]
                OutputFormat::Av2 => {
                    return Err(SynthError::Request(
                        "AV2 output needs the synth crate's `av2` feature".into(),
                    ));
                }
                #[cfg(feature = "av2")]
                OutputFormat::Av2 => {
                    let dir = av2::write_scenario_dir(out_dir, scenario).map_err(|source| {
                        SynthError::WriteAv2 {
                            dir: out_dir.to_path_buf(),
                            scenario: scenario.id.clone(),
                            source: Box::new(source),
                        }
                    })?;
                    summary.files.push(dir);
                }
            }
            summary.scenarios += 1;
            summary.tracks += scenario.tracks.len();
            for t in &scenario.tracks {
                match t.object_type {
                    ObjectType::Vehicle => summary.vehicles += 1,
                    ObjectType::Pedestrian => summary.pedestrians += 1,
                    ObjectType::Cyclist => summary.cyclists += 1,
                    _ => {}
                }
            }
            summary.tracks_to_predict += scenario.tracks_to_predict.len();
            summary.map_features += scenario.map_features.len();
            summary.signalised += usize::from(
                scenario
                    .dynamic_map_states
                    .iter()
                    .any(|d| !d.lane_states.is_empty()),
            );
            progress(summary.scenarios);
        }
    }
    if let Some((_, path, w)) = writer.take() {
        finish_file(w, &path)?;
    }
    let manifest = Manifest {
        generator: concat!("redmotion synth ", env!("CARGO_PKG_VERSION")),
        seed,
        scenarios: n_scenarios,
        format,
        shard_size,
        config,
    };
    let path = out_dir.join(MANIFEST);
    let json = serde_json::to_vec_pretty(&manifest).expect("manifest serialises");
    // Every job shard writes the same manifest: through its own temporary name.
    let tmp = temporary(&path);
    std::fs::write(&tmp, json)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|source| SynthError::Io { path, source })?;
    Ok(summary)
}

/// The name a file has while it is written: hidden, in the same folder, per process.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Closes a WOMD file written under its [`temporary`] name and gives it its name.
fn finish_file(w: scene::womd::ScenarioWriter, path: &Path) -> Result<(), SynthError> {
    let err = |source| SynthError::WriteWomd {
        path: path.to_path_buf(),
        source,
    };
    w.finish().map_err(err)?;
    std::fs::rename(temporary(path), path).map_err(|source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Scenario `index` of the dataset with `seed` exactly as [`write_dataset`] writes it in
/// `format` (AV2: with the focal track, city, map id and UUID of [`crate::av2_facts`]), in
/// memory.
pub fn dataset_scenario(
    config: &SynthConfig,
    seed: u64,
    index: u64,
    format: OutputFormat,
) -> Result<Scenario, SynthError> {
    let scenario = generate_scenario_on(config, seed, index, format.timeline())?;
    match format {
        OutputFormat::Womd => Ok(scenario),
        #[cfg(feature = "av2")]
        OutputFormat::Av2 => {
            crate::av2_facts::as_av2_scenario(scenario, seed, index, config.max_tracks_to_predict)
        }
        #[cfg(not(feature = "av2"))]
        OutputFormat::Av2 => Err(SynthError::Request(
            "AV2 output needs the synth crate's `av2` feature".into(),
        )),
    }
}
