//! The synthetic world: procedural road networks and plausible traffic in the scene model,
//! written as real WOMD TFRecord shards or the Argoverse 2 layout, so that every command can
//! run without downloading data.
//!
//! - [`config`]: [`SynthConfig`], the knobs (serde, with defaults).
//! - `map`: one signalised or all-way-stop intersection with 3–4 multi-lane two-way arms
//!   (some curved), crosswalks, bike lanes, parking strips, driveways, speed bumps, road lines
//!   and edges, and the lane graph with entry/exit lanes, neighbours and boundaries.
//! - `signals`: a fixed-time two-phase signal plan and the per-step lane states.
//! - `traffic`: IDM car following on the lane graph, turn choices, signals, stop signs,
//!   yielding, lane changes, pulling over; cyclists on bike lanes.
//! - `pedestrians`: sidewalk walkers and crosswalk users who wait for their phase.
//! - `sensor`: perception range, validity gaps, noise; proto-exact values.
//! - `select`: tracks to predict (favouring non-trivial motion), difficulty, objects of interest.
//! - [`world`]: [`generate_scenario`], deterministic per `(config, seed, index)`.
//! - [`av2_facts`]: what an AV2 scenario adds (fully observed focal track, city, map id, UUID).
//! - [`dataset`]: [`write_dataset`] for the `redmotion synth` command.

pub mod av2_facts;
pub mod config;
pub mod dataset;
pub mod error;
mod geometry;
mod map;
mod pedestrians;
mod select;
mod sensor;
mod signals;
mod traffic;
mod truth;
pub mod world;

pub use config::SynthConfig;
pub use dataset::{
    DatasetSummary, OutputFormat, dataset_scenario, shard_name, shard_scenarios, write_dataset,
    write_dataset_shard,
};
pub use error::SynthError;
pub use world::{Timeline, generate_scenario, generate_scenario_on};
