//! Argoverse 2 motion-forecasting scenarios: reader and writer for the scene model.
//!
//! An AV2 scenario is a folder holding `scenario_<id>.parquet` (one row per track and time step)
//! and `log_map_archive_<id>.json` (lane segments, pedestrian crossings, drivable areas). This
//! crate reads such folders into [`scene::Scenario`] without Python and writes any scenario
//! back in the real schema, so that tests can make AV2 scenarios of their own.
//!
//! - [`reader`]: [`read_scenario`], [`read_scenario_dir`], [`find_scenario_dirs`] and the
//!   mapping conventions (time grid, track ids, tracks to predict, box sizes).
//! - [`writer`]: [`write_scenario_dir`] and what it derives for scenes not read from AV2.
//! - `tracks` / `columns` (internal): decoding and checking the parquet columns.
//! - [`map`] / [`map_json`]: the map JSON schema and its mapping to map features.
//! - [`centerline`]: lane centrelines exactly as the AV2 API computes them.
//! - [`ids`]: the rule giving AV2 string track ids WOMD integer ids.
//!
//! Every error is an [`Av2Error`] naming the file and the column/row or JSON path.

pub mod centerline;
mod columns;
pub mod error;
pub mod ids;
pub mod map;
pub mod map_json;
pub mod parquet_guard;
pub mod reader;
pub mod schema;
mod tracks;
pub mod writer;

pub use error::{Av2Error, Result};
pub use reader::{
    find_scenario_dirs, read_scenario, read_scenario_bytes, read_scenario_dir, read_scenario_dirs,
    scenario_files,
};
pub use writer::{WriteSummary, write_scenario_dir, write_scenario_dir_summary};
