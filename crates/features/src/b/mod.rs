//! Variant B (tra-dec, HPTR pipeline): WOMD `Scenario` -> packed scene (stage 1, [`pack`]) ->
//! agent-centric inputs of 8 targets (stage 2, [`preprocess`]), equal to the reference's
//! validation packing and eval-mode pre-processing (fixture README section 3).
//!
//! - [`packed`]: the packed arrays and their `*.packed.safetensors` file.
//! - [`pack_map`]: map polylines, type mapping, polygons, stop signs, chunking.
//! - [`pack`]: scene frame, map / agent filters, interpolation, traffic lights.
//! - [`select`] / [`topk`]: the stage-2 selections with torch's CPU tie order.
//! - [`preprocess`]: feature vectors (26 / 38 / 23), `ref/*`, `gt/*`, `meta/*`.
//! - [`batch`]: [`batch::BBatch`], the one host layout of preprocessed scenes (one scene or S),
//!   and [`batch::BNetworkInputs`], the part the network reads.
//!
//! Where the reference crashes we do not (each case is recorded in [`packed::PackedScene::notes`]
//! and tested in `tests/degenerate_b.rs`):
//! - TYPE_OTHER track: packed with an all-false type one-hot (UNSET becomes cyclist, as in the
//!   reference).
//! - stop sign before its lane: all stop signs are applied after the map is collected, so the
//!   lane is re-typed as if the sign came later; a sign naming an unknown lane is ignored.
//! - road line / road edge of type 0: line -> DOUBLE (the bucket the reference's `else` gives),
//!   edge -> ROAD_EDGE_BOUNDARY.
//! - no road edge while pedestrians are simulated: only `agent/dest` needs one, and we do not
//!   compute `agent/dest` (random and unused by RedMotion; written as -1).
//! - no SDC: no swap, slot 0 (track 0) defines the frame; no relevant agent: the map box filter
//!   is skipped and distances count as infinite; more than 64 relevant agents: the first 64.
//! - empty polygon: skipped; zero-length polygon edge: its two end points (reference: NaN).
//!
//! Deliberate input restrictions (typed errors): no tracks, fewer than 10 steps before the
//! current one, non-finite coordinates of valid states or map points. Scenes with fewer than
//! 80 future steps (AV2: 60) get invalid future steps.

pub mod batch;
pub mod pack;
pub mod pack_map;
pub mod packed;
pub mod preprocess;
pub mod select;
pub mod topk;
