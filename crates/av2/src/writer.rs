//! Writing a [`scene::Scenario`] as an AV2 scenario folder: `scenario_<id>.parquet` in the real
//! schema (the 18 columns of the format table, in its order and with its types — booleans,
//! utf8 strings, int64, float64 and `map_id` as uint64; all nullable as in the real files;
//! SNAPPY, one row group; no pandas metadata) and `log_map_archive_<id>.json`.
//!
//! Scenes read from AV2 are written back from their `av2` fields. For other scenes the AV2 facts
//! are derived:
//! - track ids: the SDC is `AV`, every other track its WOMD id in decimal;
//! - object types: `Av2ObjectType::from_womd`;
//! - categories: `tracks_to_predict[0]` is the focal track, the other tracks to predict are
//!   scored; the rest are unscored when valid at every observed step, else fragments;
//! - scenario attributes: city `""`, map id 0, slice id `""`, start/end timestamps
//!   `timestamps_seconds[0]`/`[last]` in nanoseconds (synthetic scenes get real-looking ones
//!   from `synth::av2_facts` before they are written);
//! - map: see [`crate::map`].
//!
//! Rows are written for valid states only (AV2 has no invalid rows), track by track in scene
//! order, steps ascending; `observed` is `timestep <= current_time_index`. A track without any
//! valid state cannot exist in AV2 and is left out (counted in [`WriteSummary`]) unless it is the
//! SDC or a track to predict, which is an error.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use scene::{Av2ObjectType, Av2TrackCategory, Scenario};

use crate::error::{Av2Error, Result};
use crate::map::{MapOmissions, json_map};
use crate::schema::*;

/// What a write produced and what it had to leave out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteSummary {
    /// The scenario folder (`<out_dir>/<scenario id>`).
    pub dir: PathBuf,
    pub parquet: PathBuf,
    pub map_json: PathBuf,
    /// Parquet rows written (valid states).
    pub rows: usize,
    /// Tracks with no valid state, not representable in AV2.
    pub dropped_tracks: usize,
    /// Map features of kinds AV2 has no slot for.
    pub dropped_map_features: usize,
}

/// Write `scenario` into the folder `<out_dir>/<scenario id>/` (created if needed) and return
/// that folder. See [`write_scenario_dir_summary`] for what was left out.
pub fn write_scenario_dir(out_dir: &Path, scenario: &Scenario) -> Result<PathBuf> {
    write_scenario_dir_summary(out_dir, scenario).map(|s| s.dir)
}

/// [`write_scenario_dir`], reporting the files written and what AV2 could not hold.
pub fn write_scenario_dir_summary(out_dir: &Path, scenario: &Scenario) -> Result<WriteSummary> {
    let id = &scenario.id;
    let unwritable = |what: String| Av2Error::Unwritable {
        scenario: id.clone(),
        what,
    };
    if id.is_empty() || id.contains(['/', '\\']) || id == "." || id == ".." {
        return Err(unwritable(format!(
            "the scenario id {id:?} cannot name a folder (it becomes scenario_<id>.parquet)"
        )));
    }
    scenario.validate().map_err(|source| Av2Error::Invalid {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let (batch, rows, dropped_tracks) = tracks_batch(scenario)?;
    let (
        map,
        MapOmissions {
            unrepresentable_features,
        },
    ) = json_map(&scenario.map_features, id)?;

    let dir = out_dir.join(id);
    std::fs::create_dir_all(&dir).map_err(|e| Av2Error::io(&dir, e))?;
    let parquet = dir.join(format!("scenario_{id}.parquet"));
    let map_json = dir.join(format!("log_map_archive_{id}.json"));
    write_parquet(&parquet, &batch)?;
    let text = serde_json::to_vec(&map).map_err(|e| Av2Error::Json {
        path: map_json.clone(),
        json_path: String::new(),
        source: e,
    })?;
    std::fs::write(&map_json, text).map_err(|e| Av2Error::io(&map_json, e))?;
    Ok(WriteSummary {
        dir,
        parquet,
        map_json,
        rows,
        dropped_tracks,
        dropped_map_features: unrepresentable_features,
    })
}

/// The arrow schema of the AV2 scenario parquet.
pub fn scenario_schema() -> Schema {
    let f = |name: &str, dt: DataType| Field::new(name, dt, true);
    Schema::new(vec![
        f(OBSERVED, DataType::Boolean),
        f(TRACK_ID, DataType::Utf8),
        f(OBJECT_TYPE, DataType::Utf8),
        f(OBJECT_CATEGORY, DataType::Int64),
        f(TIMESTEP, DataType::Int64),
        f(POSITION_X, DataType::Float64),
        f(POSITION_Y, DataType::Float64),
        f(HEADING, DataType::Float64),
        f(VELOCITY_X, DataType::Float64),
        f(VELOCITY_Y, DataType::Float64),
        f(SCENARIO_ID, DataType::Utf8),
        f(START_TIMESTAMP, DataType::Float64),
        f(END_TIMESTAMP, DataType::Float64),
        f(NUM_TIMESTAMPS, DataType::Int64),
        f(FOCAL_TRACK_ID, DataType::Utf8),
        f(CITY, DataType::Utf8),
        f(MAP_ID, DataType::UInt64),
        f(SLICE_ID, DataType::Utf8),
    ])
}

/// The AV2 string id, type and category of every track (derived where the scene has none).
fn track_facts(scenario: &Scenario) -> Result<Vec<(String, Av2ObjectType, Av2TrackCategory)>> {
    let unwritable = |what: String| Av2Error::Unwritable {
        scenario: scenario.id.clone(),
        what,
    };
    let predicted: Vec<usize> = scenario
        .tracks_to_predict
        .iter()
        .map(|r| r.track_index)
        .collect();
    let observed_through = scenario.current_time_index;
    let mut seen = HashSet::new();
    let mut out = Vec::with_capacity(scenario.tracks.len());
    for (i, t) in scenario.tracks.iter().enumerate() {
        let facts = match &t.av2 {
            Some(a) => (a.track_id.clone(), a.object_type, a.category),
            None => {
                let id = if scenario.sdc_track_index == Some(i) {
                    AV_TRACK_ID.to_string()
                } else {
                    t.id.to_string()
                };
                let category = match predicted.iter().position(|&p| p == i) {
                    Some(0) => Av2TrackCategory::FocalTrack,
                    Some(_) => Av2TrackCategory::ScoredTrack,
                    None if t.states.iter().take(observed_through + 1).all(|s| s.valid) => {
                        Av2TrackCategory::UnscoredTrack
                    }
                    None => Av2TrackCategory::TrackFragment,
                };
                (id, Av2ObjectType::from_womd(t.object_type), category)
            }
        };
        if !seen.insert(facts.0.clone()) {
            return Err(unwritable(format!(
                "two tracks would have the AV2 track id {:?} (track {i}, WOMD id {})",
                facts.0, t.id
            )));
        }
        out.push(facts);
    }
    Ok(out)
}

/// The parquet rows of a scene: (batch, number of rows, tracks left out).
fn tracks_batch(scenario: &Scenario) -> Result<(RecordBatch, usize, usize)> {
    let unwritable = |what: String| Av2Error::Unwritable {
        scenario: scenario.id.clone(),
        what,
    };
    let facts = track_facts(scenario)?;
    let focal_track_id = match scenario.tracks_to_predict.first() {
        Some(r) => facts[r.track_index].0.clone(),
        None => match &scenario.av2 {
            Some(info) if facts.iter().any(|f| f.0 == info.focal_track_id) => {
                info.focal_track_id.clone()
            }
            _ => {
                return Err(unwritable(
                    "no focal track: tracks_to_predict is empty and no AV2 focal track id names a track"
                        .into(),
                ));
            }
        },
    };
    let n = scenario.num_steps();
    let (start_ns, end_ns) = match &scenario.av2 {
        Some(info) => (info.start_timestamp, info.end_timestamp),
        None => (
            scenario.timestamps_seconds[0] * 1e9,
            scenario.timestamps_seconds[n - 1] * 1e9,
        ),
    };
    let (city, map_id, slice_id) = match &scenario.av2 {
        Some(info) => (info.city.as_str(), info.map_id, info.slice_id.as_str()),
        None => ("", 0, ""),
    };

    let needed: HashSet<usize> = scenario
        .tracks_to_predict
        .iter()
        .map(|r| r.track_index)
        .chain(scenario.sdc_track_index)
        .collect();
    let mut observed = Vec::new();
    let mut track_id = Vec::new();
    let mut object_type = Vec::new();
    let mut category = Vec::new();
    let mut timestep = Vec::new();
    let (mut px, mut py, mut hd, mut vx, mut vy) = (vec![], vec![], vec![], vec![], vec![]);
    let mut dropped = 0;
    for (i, (t, (id, ty, cat))) in scenario.tracks.iter().zip(&facts).enumerate() {
        if t.valid_count() == 0 {
            if needed.contains(&i) {
                return Err(unwritable(format!(
                    "track {i} (id {}) is the SDC or a track to predict but has no valid state",
                    t.id
                )));
            }
            dropped += 1;
            continue;
        }
        for (step, s) in t.states.iter().enumerate().filter(|(_, s)| s.valid) {
            observed.push(step <= scenario.current_time_index);
            track_id.push(id.as_str());
            object_type.push(ty.as_str());
            category.push(*cat as i64);
            timestep.push(step as i64);
            px.push(s.center_x);
            py.push(s.center_y);
            hd.push(s.heading);
            vx.push(s.velocity_x);
            vy.push(s.velocity_y);
        }
    }
    let rows = observed.len();
    if rows == 0 {
        return Err(unwritable("no track has a valid state".into()));
    }
    let columns: Vec<ArrayRef> = vec![
        Arc::new(BooleanArray::from(observed)),
        Arc::new(StringArray::from(track_id)),
        Arc::new(StringArray::from(object_type)),
        Arc::new(Int64Array::from(category)),
        Arc::new(Int64Array::from(timestep)),
        Arc::new(Float64Array::from(px)),
        Arc::new(Float64Array::from(py)),
        Arc::new(Float64Array::from(hd)),
        Arc::new(Float64Array::from(vx)),
        Arc::new(Float64Array::from(vy)),
        Arc::new(StringArray::from(vec![scenario.id.as_str(); rows])),
        Arc::new(Float64Array::from(vec![start_ns; rows])),
        Arc::new(Float64Array::from(vec![end_ns; rows])),
        Arc::new(Int64Array::from(vec![n as i64; rows])),
        Arc::new(StringArray::from(vec![focal_track_id.as_str(); rows])),
        Arc::new(StringArray::from(vec![city; rows])),
        Arc::new(UInt64Array::from(vec![map_id; rows])),
        Arc::new(StringArray::from(vec![slice_id; rows])),
    ];
    let batch = RecordBatch::try_new(Arc::new(scenario_schema()), columns)
        .map_err(|e| unwritable(format!("building the parquet columns failed: {e}")))?;
    Ok((batch, rows, dropped))
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    let err = |source| Av2Error::ParquetWrite {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(|e| Av2Error::io(path, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(Some(usize::MAX))
        .build();
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(err)?;
    writer.write(batch).map_err(err)?;
    writer.close().map_err(err)?;
    Ok(())
}
