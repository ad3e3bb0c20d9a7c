//! Decoding the scenario parquet (one row per track and time step) into per-track state arrays.
//!
//! Checks made here, each an error naming the file, column and row: the schema has every
//! required column with an AV2-compatible type; no nulls; coordinates, headings, velocities and
//! timestamps finite; enum strings and categories known; timesteps inside `0..num_timestamps`
//! and not repeated within a track; per-scenario columns (`scenario_id`, `city`, ...) identical on
//! every row; per-track columns (`object_type`, `object_category`) identical on every row of the
//! track; and `observed` true exactly for the timesteps up to the last observed one.

use std::collections::HashMap;
use std::path::Path;

use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::reader::ChunkReader;
use scene::{Av2ObjectType, Av2TrackCategory, ObjectState};

use crate::columns::{self, BoolColumn, Ctx, FloatColumn, IntColumn, StrColumn};
use crate::error::{Av2Error, Result};
use crate::schema::*;

/// One track as stored in the parquet, with a state slot per time step.
#[derive(Debug, Clone)]
pub(crate) struct RawTrack {
    pub track_id: String,
    pub object_type: Av2ObjectType,
    pub category: Av2TrackCategory,
    /// `num_timestamps` states; steps without a row are invalid (all zero).
    pub states: Vec<ObjectState>,
}

/// The decoded parquet: scenario attributes and the tracks in order of first appearance.
#[derive(Debug, Clone)]
pub(crate) struct TrackTable {
    pub scenario_id: String,
    pub start_timestamp: f64,
    pub end_timestamp: f64,
    pub num_timestamps: usize,
    pub focal_track_id: String,
    pub city: String,
    pub map_id: Option<u64>,
    pub slice_id: Option<String>,
    /// The last observed timestep (49 in AV2 train/val/test files).
    pub current_time_index: usize,
    pub tracks: Vec<RawTrack>,
}

/// Scenario-level values of the first row, against which every other row is checked.
struct ScenarioCols {
    scenario_id: String,
    start_timestamp: f64,
    end_timestamp: f64,
    num_timestamps: usize,
    focal_track_id: String,
    city: String,
    map_id: Option<u64>,
    slice_id: Option<String>,
}

/// Rows per arrow batch: the real files have ~2,500 rows, so one batch holds a whole scenario.
const BATCH_ROWS: usize = 1 << 16;

/// Decode a scenario parquet held by `reader`; `path` is used in error messages only. A panic
/// of the parquet decoder on a malformed file is an error ([`crate::parquet_guard`]).
pub(crate) fn read_track_table<R: ChunkReader + 'static>(
    reader: R,
    path: &Path,
) -> Result<TrackTable> {
    crate::parquet_guard::without_panics(|| read_track_table_unguarded(reader, path)).map_err(
        |what| Av2Error::ParquetLayout {
            path: path.to_path_buf(),
            what,
        },
    )?
}

fn read_track_table_unguarded<R: ChunkReader + 'static>(
    reader: R,
    path: &Path,
) -> Result<TrackTable> {
    let parquet_err = |source| Av2Error::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let file_len = reader.len();
    let builder = ParquetRecordBatchReaderBuilder::try_new(reader).map_err(parquet_err)?;
    crate::parquet_guard::check_column_chunks(builder.metadata(), file_len).map_err(|what| {
        Av2Error::ParquetLayout {
            path: path.to_path_buf(),
            what,
        }
    })?;
    let schema = builder.schema().clone();
    let mut wanted = Vec::new();
    for (name, expected) in REQUIRED_COLUMNS.iter().chain(OPTIONAL_COLUMNS.iter()) {
        let required = REQUIRED_COLUMNS.iter().any(|(n, _)| n == name);
        match schema.index_of(name) {
            Ok(i) => {
                let dt = schema.field(i).data_type();
                if !columns::type_accepted(expected, dt) {
                    return Err(Av2Error::ColumnType {
                        path: path.to_path_buf(),
                        column: name,
                        expected,
                        found: dt.to_string(),
                    });
                }
                wanted.push(i);
            }
            Err(_) if required => {
                return Err(Av2Error::MissingColumn {
                    path: path.to_path_buf(),
                    column: name,
                });
            }
            Err(_) => {}
        }
    }
    let mask = ProjectionMask::roots(builder.parquet_schema(), wanted);
    let batches = builder
        .with_projection(mask)
        .with_batch_size(BATCH_ROWS)
        .build()
        .map_err(parquet_err)?;

    let mut acc = Accumulator::default();
    let mut row0 = 0usize;
    for batch in batches {
        let batch = batch.map_err(|source| Av2Error::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
        acc.add_batch(&batch, path, row0)?;
        row0 += batch.num_rows();
    }
    acc.finish(path, row0)
}

#[derive(Default)]
struct Accumulator {
    scenario: Option<ScenarioCols>,
    tracks: Vec<RawTrack>,
    index: HashMap<String, usize>,
    /// Per row: (track slot, timestep, observed), for the `observed` consistency check.
    rows: Vec<(u32, u32, bool)>,
}

impl Accumulator {
    fn add_batch(
        &mut self,
        batch: &arrow_array::RecordBatch,
        path: &Path,
        row0: usize,
    ) -> Result<()> {
        let ctx = |column| Ctx { path, column, row0 };
        let observed = BoolColumn::new(batch, ctx(OBSERVED))?;
        let track_id = StrColumn::new(batch, ctx(TRACK_ID))?;
        let object_type = StrColumn::new(batch, ctx(OBJECT_TYPE))?;
        let category = IntColumn::new(batch, ctx(OBJECT_CATEGORY), columns::INTEGER)?;
        let timestep = IntColumn::new(batch, ctx(TIMESTEP), columns::INTEGER)?;
        let position_x = FloatColumn::new(batch, ctx(POSITION_X))?;
        let position_y = FloatColumn::new(batch, ctx(POSITION_Y))?;
        let heading = FloatColumn::new(batch, ctx(HEADING))?;
        let velocity_x = FloatColumn::new(batch, ctx(VELOCITY_X))?;
        let velocity_y = FloatColumn::new(batch, ctx(VELOCITY_Y))?;
        let scenario_id = StrColumn::new(batch, ctx(SCENARIO_ID))?;
        let start = FloatColumn::new(batch, ctx(START_TIMESTAMP))?;
        let end = FloatColumn::new(batch, ctx(END_TIMESTAMP))?;
        let num_ts = IntColumn::new(batch, ctx(NUM_TIMESTAMPS), columns::INTEGER)?;
        let focal = StrColumn::new(batch, ctx(FOCAL_TRACK_ID))?;
        let city = StrColumn::new(batch, ctx(CITY))?;
        let map_id = match batch.column_by_name(MAP_ID) {
            Some(_) => Some(IntColumn::new(batch, ctx(MAP_ID), columns::UNSIGNED)?),
            None => None,
        };
        let slice_id = match batch.column_by_name(SLICE_ID) {
            Some(_) => Some(StrColumn::new(batch, ctx(SLICE_ID))?),
            None => None,
        };

        let mut last: Option<usize> = None; // the previous row's track slot: rows come grouped by track
        for i in 0..batch.num_rows() {
            let row = row0 + i;
            // Scenario-level columns: taken from the first row, required equal on all others.
            let sc = match &self.scenario {
                Some(sc) => sc,
                None => {
                    let num = num_ts.get_in(i, 1, MAX_TIMESTAMPS as i128 + 1)? as usize;
                    let (s, e) = (start.get(i)?, end.get(i)?);
                    if e < s {
                        return Err(end.bad(i, format!("end {e} is before start {s}")));
                    }
                    let map_id = match &map_id {
                        Some(c) => Some(c.get_in(i, 0, u64::MAX as i128 + 1)? as u64),
                        None => None,
                    };
                    self.scenario.insert(ScenarioCols {
                        scenario_id: scenario_id.get(i)?.to_string(),
                        start_timestamp: s,
                        end_timestamp: e,
                        num_timestamps: num,
                        focal_track_id: focal.get(i)?.to_string(),
                        city: city.get(i)?.to_string(),
                        map_id,
                        slice_id: match &slice_id {
                            Some(c) => Some(c.get(i)?.to_string()),
                            None => None,
                        },
                    })
                }
            };
            let differs = |c: &'static str| Av2Error::BadValue {
                path: path.to_path_buf(),
                column: c,
                row,
                what: "differs from the first row (one scenario per file)".into(),
            };
            if scenario_id.get(i)? != sc.scenario_id {
                return Err(differs(SCENARIO_ID));
            }
            if start.get(i)?.to_bits() != sc.start_timestamp.to_bits() {
                return Err(differs(START_TIMESTAMP));
            }
            if end.get(i)?.to_bits() != sc.end_timestamp.to_bits() {
                return Err(differs(END_TIMESTAMP));
            }
            if num_ts.get(i)? != sc.num_timestamps as i128 {
                return Err(differs(NUM_TIMESTAMPS));
            }
            if focal.get(i)? != sc.focal_track_id {
                return Err(differs(FOCAL_TRACK_ID));
            }
            if city.get(i)? != sc.city {
                return Err(differs(CITY));
            }
            if let Some(c) = &map_id
                && Some(c.get(i)?) != sc.map_id.map(i128::from)
            {
                return Err(differs(MAP_ID));
            }
            if let Some(c) = &slice_id
                && Some(c.get(i)?) != sc.slice_id.as_deref()
            {
                return Err(differs(SLICE_ID));
            }
            let num = sc.num_timestamps;

            // Per-track columns.
            let id = track_id.get(i)?;
            let ty_str = object_type.get(i)?;
            let ty = Av2ObjectType::parse(ty_str)
                .ok_or_else(|| object_type.bad(i, format!("unknown AV2 object type {ty_str:?}")))?;
            let cat_v = category.get(i)?;
            let cat = i64::try_from(cat_v)
                .ok()
                .and_then(Av2TrackCategory::from_i64)
                .ok_or_else(|| {
                    category.bad(
                        i,
                        format!("unknown track category {cat_v} (expected 0..=3)"),
                    )
                })?;
            let slot = match last {
                Some(s) if self.tracks[s].track_id == id => s,
                _ => match self.index.get(id) {
                    Some(&s) => s,
                    None => {
                        let s = self.tracks.len();
                        if (s + 1).saturating_mul(num) > MAX_STATE_SLOTS {
                            return Err(track_id.bad(
                                i,
                                format!(
                                    "track {} would exceed {MAX_STATE_SLOTS} state slots ({num} timestamps per track)",
                                    s + 1
                                ),
                            ));
                        }
                        self.index.insert(id.to_string(), s);
                        self.tracks.push(RawTrack {
                            track_id: id.to_string(),
                            object_type: ty,
                            category: cat,
                            states: vec![ObjectState::default(); num],
                        });
                        s
                    }
                },
            };
            last = Some(slot);
            let track = &mut self.tracks[slot];
            if track.object_type != ty {
                return Err(object_type.bad(
                    i,
                    format!(
                        "track {id}: object type {ty_str:?} differs from {:?} on its earlier rows",
                        track.object_type.as_str()
                    ),
                ));
            }
            if track.category != cat {
                return Err(category.bad(
                    i,
                    format!("track {id}: category differs from its earlier rows"),
                ));
            }
            let t = timestep.get_in(i, 0, num as i128)? as usize;
            let state = &mut track.states[t];
            if state.valid {
                return Err(
                    timestep.bad(i, format!("track {id} has a second row for timestep {t}"))
                );
            }
            *state = ObjectState {
                center_x: position_x.get(i)?,
                center_y: position_y.get(i)?,
                heading: heading.get(i)?,
                velocity_x: velocity_x.get(i)?,
                velocity_y: velocity_y.get(i)?,
                valid: true,
                ..ObjectState::default()
            };
            self.rows.push((slot as u32, t as u32, observed.get(i)?));
        }
        Ok(())
    }

    fn finish(self, path: &Path, num_rows: usize) -> Result<TrackTable> {
        let Some(sc) = self.scenario else {
            return Err(Av2Error::NoRows {
                path: path.to_path_buf(),
            });
        };
        // The observed steps are a prefix of the time grid; its last step is "now".
        let Some(current) = self.rows.iter().filter(|r| r.2).map(|r| r.1).max() else {
            return Err(Av2Error::BadValue {
                path: path.to_path_buf(),
                column: OBSERVED,
                row: 0,
                what: format!(
                    "none of the {num_rows} rows is observed, so the current step is unknown"
                ),
            });
        };
        if let Some(row) = self.rows.iter().position(|r| r.2 != (r.1 <= current)) {
            let (_, t, obs) = self.rows[row];
            return Err(Av2Error::BadValue {
                path: path.to_path_buf(),
                column: OBSERVED,
                row,
                what: format!(
                    "observed={obs} at timestep {t}, but the observed steps must be exactly 0..={current} (the last observed timestep)"
                ),
            });
        }
        Ok(TrackTable {
            scenario_id: sc.scenario_id,
            start_timestamp: sc.start_timestamp,
            end_timestamp: sc.end_timestamp,
            num_timestamps: sc.num_timestamps,
            focal_track_id: sc.focal_track_id,
            city: sc.city,
            map_id: sc.map_id,
            slice_id: sc.slice_id,
            current_time_index: current as usize,
            tracks: self.tracks,
        })
    }
}
