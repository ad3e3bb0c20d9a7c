//! The messages below `Scenario`, one reader each: points, states, tracks, lanes and their
//! neighbours and boundaries, lines, stop signs, polygons, the `MapFeature` oneof, signal
//! states, required predictions.

use super::Findings;
use super::cursor::{WireCursor, WireResult, as_i64, le64};
use super::object_state::{object_state_layout, object_state_simple};
use crate::scenario::*;

/// `MapPoint`, merged into `p` (an optional message seen twice merges field by field).
pub(super) fn map_point_into(mut b: WireCursor, p: &mut MapPoint) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => p.x = b.double(wt)?,
            2 => p.y = b.double(wt)?,
            3 => p.z = b.double(wt)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(())
}

fn map_point(b: WireCursor) -> WireResult<MapPoint> {
    // The usual encodings: x, y, z once each as one-byte keys, in any order (27 bytes).
    if let Ok(a) = <&[u8; 27]>::try_from(b.b) {
        let mut p = MapPoint::default();
        let mut seen = 0u8;
        for i in [0, 9, 18] {
            let v = le64(a, i + 1);
            match a[i] {
                0x09 => p.x = v,
                0x11 => p.y = v,
                0x19 => p.z = v,
                _ => break,
            }
            seen += 1;
        }
        if seen == 3 {
            return Ok(p);
        }
    }
    let mut p = MapPoint::default();
    map_point_into(b, &mut p)?;
    Ok(p)
}

fn object_state(mut b: WireCursor) -> WireResult<ObjectState> {
    if let Some(s) = object_state_layout(b.b).or_else(|| object_state_simple(b.b)) {
        return Ok(s);
    }
    let mut s = ObjectState::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            2 => s.center_x = b.double(wt)?,
            3 => s.center_y = b.double(wt)?,
            4 => s.center_z = b.double(wt)?,
            5 => s.length = b.float(wt)?,
            6 => s.width = b.float(wt)?,
            7 => s.height = b.float(wt)?,
            8 => s.heading = b.float(wt)? as f64,
            9 => s.velocity_x = b.float(wt)? as f64,
            10 => s.velocity_y = b.float(wt)? as f64,
            11 => s.valid = b.boolean(wt)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(s)
}

/// `tracks[index]`, its object type checked.
pub(super) fn track(
    mut b: WireCursor,
    index: usize,
    steps_hint: usize,
    found: &mut Findings,
) -> WireResult<Track> {
    let (mut id, mut object_type) = (0i32, 0i32);
    let mut states = Vec::with_capacity(steps_hint);
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => id = b.int32(wt)?,
            2 => object_type = b.int32(wt)?,
            3 => states.push(object_state(b.message(wt)?)?),
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(Track {
        id,
        object_type: found.enum_value(object_type, ObjectType::from_i32, || {
            format!("tracks[{index}] (id {id}).object_type")
        }),
        states,
        av2: None,
    })
}

/// A lane boundary; an undefined type is noted as `.boundary_type`.
fn boundary(mut b: WireCursor, found: &mut Findings) -> WireResult<BoundarySegment> {
    let mut s = BoundarySegment::default();
    let mut t = 0i32;
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => s.lane_start_index = b.int32(wt)?,
            2 => s.lane_end_index = b.int32(wt)?,
            3 => s.boundary_feature_id = b.int64(wt)?,
            4 => t = b.int32(wt)?,
            _ => b.skip(tag, wt)?,
        }
    }
    s.boundary_type = found.enum_value(t, RoadLineType::from_i32, || ".boundary_type".into());
    Ok(s)
}

fn neighbor(mut b: WireCursor, found: &mut Findings) -> WireResult<LaneNeighbor> {
    let mut n = LaneNeighbor::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => n.feature_id = b.int64(wt)?,
            2 => n.self_start_index = b.int32(wt)?,
            3 => n.self_end_index = b.int32(wt)?,
            4 => n.neighbor_start_index = b.int32(wt)?,
            5 => n.neighbor_end_index = b.int32(wt)?,
            6 => n.boundaries.push(boundary(b.message(wt)?, found)?),
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(n)
}

/// Repeated `MapPoint` field occurrence. The first one reserves room for as many points as
/// the rest of the message could hold (29 bytes each in the usual encoding).
fn push_point(b: &mut WireCursor, wt: u8, out: &mut Vec<MapPoint>) -> WireResult<()> {
    if out.is_empty() {
        out.reserve((b.b.len() - b.pos) / 29 + 1);
    }
    out.push(map_point(b.message(wt)?)?);
    Ok(())
}

/// `LaneCenter`, merged into `l` (raw type `t`, checked by the caller once the feature ends).
/// Boundary types are checked here and noted as `.boundary_type` (the feature-level path, as
/// `scenario_from_proto` names them).
fn lane_into(
    mut b: WireCursor,
    l: &mut LaneCenter,
    t: &mut i32,
    found: &mut Findings,
) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => l.speed_limit_mph = b.double(wt)?,
            2 => *t = b.int32(wt)?,
            3 => l.interpolating = b.boolean(wt)?,
            8 => push_point(&mut b, wt, &mut l.polyline)?,
            9 => b.varints(wt, &mut l.entry_lanes, as_i64)?,
            10 => b.varints(wt, &mut l.exit_lanes, as_i64)?,
            11 => l.left_neighbors.push(neighbor(b.message(wt)?, found)?),
            12 => l.right_neighbors.push(neighbor(b.message(wt)?, found)?),
            13 => l.left_boundaries.push(boundary(b.message(wt)?, found)?),
            14 => l.right_boundaries.push(boundary(b.message(wt)?, found)?),
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(())
}

/// `RoadLine` / `RoadEdge` (type = 1, polyline = 2), merged into the raw type and the points.
fn line_into(mut b: WireCursor, t: &mut i32, pts: &mut Vec<MapPoint>) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => *t = b.int32(wt)?,
            2 => push_point(&mut b, wt, pts)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(())
}

fn stop_sign_into(mut b: WireCursor, s: &mut StopSign) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => b.varints(wt, &mut s.lanes, as_i64)?,
            2 => map_point_into(b.message(wt)?, &mut s.position)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(())
}

/// `Polygon` (polygon = 1), its points appended to `pts`.
fn polygon_into(mut b: WireCursor, pts: &mut Vec<MapPoint>) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => push_point(&mut b, wt, pts)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(())
}

/// The `MapFeature.feature_data` oneof while its feature is read: the member seen last, with
/// the raw enum values of the members that have one.
#[allow(
    clippy::large_enum_variant,
    reason = "one value per feature being read, on the stack; it moves into `MapFeatureKind`, which is as large"
)]
enum FeatureData {
    None,
    Lane(LaneCenter, i32),
    RoadLine(Vec<MapPoint>, i32),
    RoadEdge(Vec<MapPoint>, i32),
    StopSign(StopSign),
    Crosswalk(Vec<MapPoint>),
    SpeedBump(Vec<MapPoint>),
    Driveway(Vec<MapPoint>),
}

impl FeatureData {
    /// The oneof field number of the member held (0: none).
    fn field(&self) -> u32 {
        match self {
            FeatureData::None => 0,
            FeatureData::Lane(..) => 3,
            FeatureData::RoadLine(..) => 4,
            FeatureData::RoadEdge(..) => 5,
            FeatureData::StopSign(_) => 7,
            FeatureData::Crosswalk(_) => 8,
            FeatureData::SpeedBump(_) => 9,
            FeatureData::Driveway(_) => 10,
        }
    }

    /// An empty member for oneof field `field` (3..=10, not 6).
    fn empty(field: u32) -> FeatureData {
        match field {
            3 => FeatureData::Lane(LaneCenter::default(), 0),
            4 => FeatureData::RoadLine(Vec::new(), 0),
            5 => FeatureData::RoadEdge(Vec::new(), 0),
            7 => FeatureData::StopSign(StopSign::default()),
            8 => FeatureData::Crosswalk(Vec::new()),
            9 => FeatureData::SpeedBump(Vec::new()),
            10 => FeatureData::Driveway(Vec::new()),
            _ => FeatureData::None,
        }
    }
}

/// `map_features[index]`. A oneof member seen again merges into what it holds; another member
/// replaces it (prost's rule). Type checks wait for the feature's end, when its id is known.
pub(super) fn map_feature(
    mut b: WireCursor,
    index: usize,
    found: &mut Findings,
) -> WireResult<MapFeature> {
    let mut id = 0i64;
    let mut data = FeatureData::None;
    let mut inner = Findings::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        if !matches!(tag, 3..=5 | 7..=10) {
            match tag {
                1 => id = b.int64(wt)?,
                _ => b.skip(tag, wt)?,
            }
            continue;
        }
        let body = b.message(wt)?;
        if data.field() != tag {
            // A member replaced drops what it held, its findings too.
            data = FeatureData::empty(tag);
            inner = Findings::default();
        }
        match &mut data {
            FeatureData::Lane(l, t) => lane_into(body, l, t, &mut inner)?,
            FeatureData::RoadLine(p, t) | FeatureData::RoadEdge(p, t) => line_into(body, t, p)?,
            FeatureData::StopSign(s) => stop_sign_into(body, s)?,
            FeatureData::Crosswalk(p) | FeatureData::SpeedBump(p) | FeatureData::Driveway(p) => {
                polygon_into(body, p)?
            }
            FeatureData::None => {}
        }
    }
    let what = || format!("map_features[{index}] (id {id})");
    let kind = match data {
        FeatureData::None => {
            found.note(|| {
                format!(
                    "{}: no feature_data (expected one of lane, road_line, road_edge, stop_sign, crosswalk, speed_bump, driveway)",
                    what()
                )
            });
            MapFeatureKind::Crosswalk(Vec::new())
        }
        FeatureData::Lane(mut l, t) => {
            l.lane_type =
                found.enum_value(t, LaneType::from_i32, || format!("{}.lane.type", what()));
            found.nested(inner, what);
            MapFeatureKind::Lane(l)
        }
        FeatureData::RoadLine(polyline, t) => MapFeatureKind::RoadLine(RoadLine {
            line_type: found.enum_value(t, RoadLineType::from_i32, || {
                format!("{}.road_line.type", what())
            }),
            polyline,
        }),
        FeatureData::RoadEdge(polyline, t) => MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: found.enum_value(t, RoadEdgeType::from_i32, || {
                format!("{}.road_edge.type", what())
            }),
            polyline,
        }),
        FeatureData::StopSign(s) => MapFeatureKind::StopSign(s),
        FeatureData::Crosswalk(p) => MapFeatureKind::Crosswalk(p),
        FeatureData::SpeedBump(p) => MapFeatureKind::SpeedBump(p),
        FeatureData::Driveway(p) => MapFeatureKind::Driveway(p),
    };
    Ok(MapFeature { id, kind })
}

/// `dynamic_map_states[step]`, its signal states checked.
pub(super) fn dynamic_state(
    mut b: WireCursor,
    step: usize,
    found: &mut Findings,
) -> WireResult<DynamicMapState> {
    let mut d = DynamicMapState::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => {
                let mut l = b.message(wt)?;
                let mut s = TrafficSignalLaneState::default();
                let mut state = 0i32;
                while l.more() {
                    let (tag, wt) = l.key()?;
                    match tag {
                        1 => s.lane = l.int64(wt)?,
                        2 => state = l.int32(wt)?,
                        3 => map_point_into(l.message(wt)?, &mut s.stop_point)?,
                        _ => l.skip(tag, wt)?,
                    }
                }
                let li = d.lane_states.len();
                s.state = found.enum_value(state, SignalState::from_i32, || {
                    format!("dynamic_map_states[{step}].lane_states[{li}].state")
                });
                d.lane_states.push(s);
            }
            _ => b.skip(tag, wt)?,
        }
    }
    Ok(d)
}

/// (track index, difficulty) of a `RequiredPrediction`, unchecked.
pub(super) fn required(mut b: WireCursor) -> WireResult<(i32, i32)> {
    let (mut index, mut difficulty) = (0i32, 0i32);
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => index = b.int32(wt)?,
            2 => difficulty = b.int32(wt)?,
            _ => b.skip(tag, wt)?,
        }
    }
    Ok((index, difficulty))
}
