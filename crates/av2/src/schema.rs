//! The scenario parquet schema: column names, their AV2 types, and the fixed facts of the
//! motion-forecasting format.

use crate::columns::{BOOLEAN, FLOAT, INTEGER, STRING, UNSIGNED};

pub const OBSERVED: &str = "observed";
pub const TRACK_ID: &str = "track_id";
pub const OBJECT_TYPE: &str = "object_type";
pub const OBJECT_CATEGORY: &str = "object_category";
pub const TIMESTEP: &str = "timestep";
pub const POSITION_X: &str = "position_x";
pub const POSITION_Y: &str = "position_y";
pub const HEADING: &str = "heading";
pub const VELOCITY_X: &str = "velocity_x";
pub const VELOCITY_Y: &str = "velocity_y";
pub const SCENARIO_ID: &str = "scenario_id";
pub const START_TIMESTAMP: &str = "start_timestamp";
pub const END_TIMESTAMP: &str = "end_timestamp";
pub const NUM_TIMESTAMPS: &str = "num_timestamps";
pub const FOCAL_TRACK_ID: &str = "focal_track_id";
pub const CITY: &str = "city";
pub const MAP_ID: &str = "map_id";
pub const SLICE_ID: &str = "slice_id";

/// Columns the reader needs, with their AV2 type, in the order the real files have them.
pub(crate) const REQUIRED_COLUMNS: [(&str, &str); 16] = [
    (OBSERVED, BOOLEAN),
    (TRACK_ID, STRING),
    (OBJECT_TYPE, STRING),
    (OBJECT_CATEGORY, INTEGER),
    (TIMESTEP, INTEGER),
    (POSITION_X, FLOAT),
    (POSITION_Y, FLOAT),
    (HEADING, FLOAT),
    (VELOCITY_X, FLOAT),
    (VELOCITY_Y, FLOAT),
    (SCENARIO_ID, STRING),
    (START_TIMESTAMP, FLOAT),
    (END_TIMESTAMP, FLOAT),
    (NUM_TIMESTAMPS, INTEGER),
    (FOCAL_TRACK_ID, STRING),
    (CITY, STRING),
];

/// Columns the AV2 API treats as optional (`if "map_id" in tracks_df.columns`).
pub(crate) const OPTIONAL_COLUMNS: [(&str, &str); 2] = [(MAP_ID, UNSIGNED), (SLICE_ID, STRING)];

/// The ego vehicle's `track_id`.
pub const AV_TRACK_ID: &str = "AV";

/// Steps at 10 Hz in a train/val scenario (11 s).
pub const NUM_STEPS: usize = 110;
/// Observed steps (5 s of history); the current step is the last of them.
pub const NUM_OBSERVED_STEPS: usize = 50;

/// Upper bound on `num_timestamps` accepted by the reader: far above the 110 of the format,
/// low enough that a corrupt value cannot make the reader allocate gigabytes.
pub const MAX_TIMESTAMPS: usize = 100_000;

/// Upper bound on tracks × `num_timestamps` (the state slots the reader allocates, ~70 bytes
/// each): real scenarios need ~10^4, so 10^7 only stops corrupt or hostile files.
pub const MAX_STATE_SLOTS: usize = 10_000_000;
