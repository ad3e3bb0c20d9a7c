//! Reading one AV2 scenario (parquet + map JSON) into a [`scene::Scenario`], and finding
//! scenario folders.
//!
//! Mapping choices (each a documented convention, not something the files say):
//! - **Time grid**: `num_timestamps` steps, `t_i = i · (end − start) / (num − 1)` seconds after
//!   `start_timestamp`. This is the AV2 API's `linspace(start, end, num)` taken relative to the
//!   start, computed on the difference so that the ~64 ns quantisation of the absolute
//!   nanosecond floats (≈3.2e17) does not leak into the steps; it differs from
//!   `(linspace − start) / 1e9` by less than 1e-7 s.
//! - **Current step**: the last observed timestep (49 in AV2); the reader checks that
//!   `observed` is true exactly up to it.
//! - **Tracks**: in order of first appearance in the parquet; states at every step, steps
//!   without a row invalid and all zero. Positions have z = 0 (AV2 tracks are 2-D). AV2 has no
//!   box sizes: length, width and height are 0 ("unknown"), not invented per-type sizes, so that
//!   nothing downstream mistakes a guess for a measurement.
//! - **Track ids**: see [`crate::ids`]; the string id, AV2 type and category are kept in
//!   `Track::av2`. Object types via `Av2ObjectType::to_womd`.
//! - **SDC**: the track `AV` (none if absent). **Tracks to predict**: the focal track first,
//!   then the other focal/scored tracks in track order, difficulty `None`.
//!   **Objects of interest**: empty (AV2 has no such notion; WOMD uses it for interacting pairs).
//! - **Map**: see [`crate::map`]. No dynamic map states (AV2 has no signal states).

use std::path::{Path, PathBuf};

use scene::{
    Av2ScenarioInfo, Av2TrackInfo, Difficulty, RequiredPrediction, Scenario, SourceFormat, Track,
};

use crate::error::{Av2Error, Result};
use crate::ids::womd_track_ids;
use crate::map::{map_features, parse_map_json};
use crate::schema::{AV_TRACK_ID, FOCAL_TRACK_ID};
use crate::tracks::{TrackTable, read_track_table};

/// Read the scenario stored in `parquet` with its map `map_json`.
pub fn read_scenario(parquet: &Path, map_json: &Path) -> Result<Scenario> {
    let file = std::fs::File::open(parquet).map_err(|e| Av2Error::io(parquet, e))?;
    let table = read_track_table(file, parquet)?;
    let map_bytes = std::fs::read(map_json).map_err(|e| Av2Error::io(map_json, e))?;
    assemble(table, &map_bytes, parquet, map_json)
}

/// Read a scenario from in-memory file contents (the parquet bytes and the map JSON bytes);
/// the paths only name the sources in error messages. Used for benchmarks and for data that
/// does not come from files.
pub fn read_scenario_bytes(
    parquet: bytes::Bytes,
    map_json: &[u8],
    parquet_name: &Path,
    map_name: &Path,
) -> Result<Scenario> {
    let table = read_track_table(parquet, parquet_name)?;
    assemble(table, map_json, parquet_name, map_name)
}

/// The parquet and map JSON of a scenario folder: `scenario_<id>.parquet` and
/// `log_map_archive_<id>.json`, preferring `<id>` = the folder name, else the only file of each
/// kind (two candidates are an error, not a guess).
pub fn scenario_files(dir: &Path) -> Result<(PathBuf, PathBuf)> {
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let exact_parquet = dir.join(format!("scenario_{name}.parquet"));
    let exact_map = dir.join(format!("log_map_archive_{name}.json"));
    if exact_parquet.is_file() && exact_map.is_file() {
        return Ok((exact_parquet, exact_map));
    }
    let mut parquets = Vec::new();
    let mut maps = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Av2Error::io(dir, e))? {
        let entry = entry.map_err(|e| Av2Error::io(dir, e))?;
        let file_name = entry.file_name();
        let Some(f) = file_name.to_str() else {
            continue;
        };
        if f.starts_with("scenario_") && f.ends_with(".parquet") {
            parquets.push(entry.path());
        } else if f.starts_with("log_map_archive_") && f.ends_with(".json") {
            maps.push(entry.path());
        }
    }
    parquets.sort();
    maps.sort();
    let one = |mut v: Vec<PathBuf>, what: &str| match v.len() {
        1 => Ok(v.remove(0)),
        0 => Err(Av2Error::ScenarioDir {
            path: dir.to_path_buf(),
            what: format!("no {what} file in this scenario folder"),
        }),
        n => Err(Av2Error::ScenarioDir {
            path: dir.to_path_buf(),
            what: format!("{n} {what} files; expected exactly one per scenario folder"),
        }),
    };
    Ok((
        one(parquets, "scenario_<id>.parquet")?,
        one(maps, "log_map_archive_<id>.json")?,
    ))
}

/// Read the scenario folder `dir` (holding `scenario_<id>.parquet` and
/// `log_map_archive_<id>.json`).
pub fn read_scenario_dir(dir: &Path) -> Result<Scenario> {
    let (parquet, map) = scenario_files(dir)?;
    read_scenario(&parquet, &map)
}

/// Read many scenario folders in parallel (rayon, all cores); one result per folder, in the
/// order given, so that a caller can report or skip each bad folder by name.
pub fn read_scenario_dirs(dirs: &[PathBuf]) -> Vec<Result<Scenario>> {
    use rayon::prelude::*;
    dirs.par_iter().map(|d| read_scenario_dir(d)).collect()
}

/// Is `dir` a scenario folder (does it hold a `scenario_*.parquet`)?
fn is_scenario_dir(dir: &Path) -> Result<bool> {
    for entry in std::fs::read_dir(dir).map_err(|e| Av2Error::io(dir, e))? {
        let entry = entry.map_err(|e| Av2Error::io(dir, e))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("scenario_") && name.ends_with(".parquet") {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The scenario folders among `paths`, sorted within each path and without duplicates: a
/// scenario folder stands for itself, a `scenario_*.parquet` file for its folder, and any other
/// folder (a split like `train/`, or a dataset root) for the scenario folders below it, at any
/// depth. A path that holds no scenario folder is an error, so that a typo is not an empty run.
pub fn find_scenario_dirs(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = Vec::new();
    for path in paths {
        let meta = std::fs::metadata(path).map_err(|e| Av2Error::io(path, e))?;
        let mut found = Vec::new();
        if meta.is_file() {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            match (name, path.parent()) {
                (Some(n), Some(parent))
                    if n.starts_with("scenario_") && n.ends_with(".parquet") =>
                {
                    let parent = if parent.as_os_str().is_empty() {
                        Path::new(".")
                    } else {
                        parent
                    };
                    found.push(parent.to_path_buf());
                }
                _ => {
                    return Err(Av2Error::ScenarioDir {
                        path: path.clone(),
                        what:
                            "not a scenario folder, a split folder or a scenario_<id>.parquet file"
                                .into(),
                    });
                }
            }
        } else {
            collect_scenario_dirs(path, &mut found)?;
            if found.is_empty() {
                return Err(Av2Error::ScenarioDir {
                    path: path.clone(),
                    what: "no scenario folder (with a scenario_<id>.parquet) in or below it".into(),
                });
            }
            found.sort();
        }
        for d in found {
            if !out.contains(&d) {
                out.push(d);
            }
        }
    }
    Ok(out)
}

fn collect_scenario_dirs(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if is_scenario_dir(dir)? {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    for entry in std::fs::read_dir(dir).map_err(|e| Av2Error::io(dir, e))? {
        let entry = entry.map_err(|e| Av2Error::io(dir, e))?;
        let ft = entry
            .file_type()
            .map_err(|e| Av2Error::io(entry.path(), e))?;
        if ft.is_dir() {
            collect_scenario_dirs(&entry.path(), out)?;
        }
    }
    Ok(())
}

/// The relative time grid in seconds (see the module docs).
pub fn timestamps_seconds(start_ns: f64, end_ns: f64, num: usize) -> Vec<f64> {
    let span = end_ns - start_ns;
    if num == 1 {
        return vec![0.0];
    }
    let step = span / (num - 1) as f64;
    let mut t: Vec<f64> = (0..num).map(|i| i as f64 * step / 1e9).collect();
    t[num - 1] = span / 1e9;
    t
}

fn assemble(
    table: TrackTable,
    map_bytes: &[u8],
    parquet: &Path,
    map_path: &Path,
) -> Result<Scenario> {
    let json = parse_map_json(map_bytes, map_path)?;
    let map_features = map_features(&json, map_path)?;

    let ids = womd_track_ids(
        &table
            .tracks
            .iter()
            .map(|t| t.track_id.as_str())
            .collect::<Vec<_>>(),
    );
    let focal_index = table
        .tracks
        .iter()
        .position(|t| t.track_id == table.focal_track_id)
        .ok_or_else(|| Av2Error::BadValue {
            path: parquet.to_path_buf(),
            column: FOCAL_TRACK_ID,
            row: 0,
            what: format!(
                "focal track {:?} has no rows in this file",
                table.focal_track_id
            ),
        })?;
    let sdc_track_index = table.tracks.iter().position(|t| t.track_id == AV_TRACK_ID);
    let mut tracks_to_predict = vec![RequiredPrediction {
        track_index: focal_index,
        difficulty: Difficulty::None,
    }];
    tracks_to_predict.extend(
        table
            .tracks
            .iter()
            .enumerate()
            .filter(|(i, t)| {
                *i != focal_index
                    && matches!(
                        t.category,
                        scene::Av2TrackCategory::ScoredTrack | scene::Av2TrackCategory::FocalTrack
                    )
            })
            .map(|(i, _)| RequiredPrediction {
                track_index: i,
                difficulty: Difficulty::None,
            }),
    );

    let tracks = table
        .tracks
        .into_iter()
        .zip(ids)
        .map(|(t, id)| Track {
            id,
            object_type: t.object_type.to_womd(),
            states: t.states,
            av2: Some(Av2TrackInfo {
                track_id: t.track_id,
                object_type: t.object_type,
                category: t.category,
            }),
        })
        .collect();

    let scenario = Scenario {
        id: table.scenario_id,
        source: SourceFormat::Av2,
        timestamps_seconds: timestamps_seconds(
            table.start_timestamp,
            table.end_timestamp,
            table.num_timestamps,
        ),
        current_time_index: table.current_time_index,
        tracks,
        map_features,
        dynamic_map_states: Vec::new(),
        sdc_track_index,
        objects_of_interest: Vec::new(),
        tracks_to_predict,
        av2: Some(Av2ScenarioInfo {
            city: table.city,
            map_id: table.map_id.unwrap_or(0),
            slice_id: table.slice_id.unwrap_or_default(),
            start_timestamp: table.start_timestamp,
            end_timestamp: table.end_timestamp,
            focal_track_id: table.focal_track_id,
        }),
    };
    scenario.validate().map_err(|source| Av2Error::Invalid {
        path: parquet.to_path_buf(),
        source,
    })?;
    Ok(scenario)
}
