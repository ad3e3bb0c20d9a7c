//! The AV2 static map (`log_map_archive_<id>.json`) to and from scene map features.
//!
//! Reading, in file order: every lane segment becomes a [`MapFeatureKind::Lane`] whose polyline
//! is the AV2 API's centreline (see [`crate::centerline`]), `VEHICLE`/`BUS` lanes are
//! `SurfaceStreet` and `BIKE` lanes `BikeLane`, predecessors are the entry lanes and successors
//! the exit lanes, the single left/right neighbour becomes a [`LaneNeighbor`] spanning both whole
//! centrelines, and all JSON facts are kept in [`Av2LaneInfo`]. Each pedestrian crossing becomes
//! a [`MapFeatureKind::Crosswalk`] polygon `edge1` followed by `edge2` reversed (the two edges run
//! the same way across the road, so this walks round the crossing; the polygon is left open).
//! Each drivable area becomes a [`MapFeatureKind::DrivableArea`] with its boundary. Features come
//! in the order lanes, crossings, drivable areas.
//!
//! Writing a scene that did not come from AV2 (no [`Av2LaneInfo`]): lane boundaries are the
//! polyline offset 1.75 m to each side (a 3.5 m lane), mark types come from the first WOMD
//! boundary segment of that side (`NONE` when there is none), `is_intersection` is false, the
//! stored centreline is the polyline itself; a crosswalk polygon of n points is split into
//! `edge1` = its first ⌈n/2⌉ points and `edge2` = the rest reversed, which the reader turns back
//! into the same polygon. Road lines, road edges, stop signs, speed bumps and driveways have no
//! AV2 counterpart and are left out (counted in [`crate::WriteSummary`]).

use std::collections::HashMap;
use std::path::Path;

use scene::{
    Av2LaneInfo, LaneCenter, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, MapPoint,
    RoadLineType,
};

use crate::centerline::{self, NUM_CENTERLINE_INTERP_PTS};
use crate::error::{Av2Error, Result};
use crate::map_json::*;

/// Half the width of a synthesized lane (m): AV2 urban lanes are about 3.5 m wide.
pub const SYNTHETIC_HALF_LANE_WIDTH_M: f64 = 1.75;

/// Parse a map archive from its bytes; `path` names the file in errors.
pub fn parse_map_json(bytes: &[u8], path: &Path) -> Result<JsonMap> {
    // Path tracking allocates for every key, so parse untracked first and only re-parse a
    // file that failed, to say where.
    let first_error = match serde_json::from_slice::<JsonMap>(bytes) {
        Ok(map) => return Ok(map),
        Err(e) => e,
    };
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    Err(match serde_path_to_error::deserialize::<_, JsonMap>(de) {
        Err(e) => Av2Error::Json {
            path: path.to_path_buf(),
            json_path: e.path().to_string(),
            source: e.into_inner(),
        },
        // Parsing is deterministic, so this does not happen; keep the first error regardless.
        Ok(_) => Av2Error::Json {
            path: path.to_path_buf(),
            json_path: ".".into(),
            source: first_error,
        },
    })
}

fn to_point(p: &JsonPoint) -> MapPoint {
    MapPoint::new(p.x, p.y, p.z)
}

fn to_points(ps: &[JsonPoint]) -> Vec<MapPoint> {
    ps.iter().map(to_point).collect()
}

fn from_points(ps: &[MapPoint]) -> Vec<JsonPoint> {
    ps.iter()
        .map(|p| JsonPoint {
            x: p.x,
            y: p.y,
            z: p.z,
        })
        .collect()
}

/// The scene map features of a parsed archive (checked: keys match ids, enum strings known,
/// no empty geometry).
pub fn map_features(map: &JsonMap, path: &Path) -> Result<Vec<MapFeature>> {
    let bad = |json_path: String, what: String| Av2Error::BadMap {
        path: path.to_path_buf(),
        json_path,
        what,
    };
    let check_key = |dict: &str, key: &str, id: i64| {
        if key != id.to_string() {
            return Err(bad(
                format!("{dict}.{key}.id"),
                format!("id {id} does not match its key {key:?}"),
            ));
        }
        Ok(())
    };
    let nonempty = |json_path: String, pts: &[JsonPoint]| {
        if pts.is_empty() {
            return Err(bad(json_path, "expected at least one point".into()));
        }
        Ok(())
    };

    let mut out = Vec::with_capacity(
        map.lane_segments.0.len() + map.pedestrian_crossings.0.len() + map.drivable_areas.0.len(),
    );
    for (key, ls) in &map.lane_segments.0 {
        let at = |field: &str| format!("lane_segments.{key}.{field}");
        check_key("lane_segments", key, ls.id)?;
        let lane_type = match ls.lane_type.as_str() {
            "VEHICLE" | "BUS" => LaneType::SurfaceStreet,
            "BIKE" => LaneType::BikeLane,
            other => {
                return Err(bad(
                    at("lane_type"),
                    format!("unknown lane type {other:?} (expected one of {LANE_TYPES:?})"),
                ));
            }
        };
        for (field, mark) in [
            ("left_lane_mark_type", &ls.left_lane_mark_type),
            ("right_lane_mark_type", &ls.right_lane_mark_type),
        ] {
            if !LANE_MARK_TYPES.contains(&mark.as_str()) {
                return Err(bad(at(field), format!("unknown lane mark type {mark:?}")));
            }
        }
        nonempty(at("left_lane_boundary"), &ls.left_lane_boundary)?;
        nonempty(at("right_lane_boundary"), &ls.right_lane_boundary)?;
        let left = to_points(&ls.left_lane_boundary);
        let right = to_points(&ls.right_lane_boundary);
        let polyline = centerline::lane_centerline(&left, &right)
            .ok_or_else(|| bad(at("left_lane_boundary"), "empty lane boundary".into()))?;
        out.push(MapFeature {
            id: ls.id,
            kind: MapFeatureKind::Lane(LaneCenter {
                lane_type,
                polyline,
                entry_lanes: ls.predecessors.clone(),
                exit_lanes: ls.successors.clone(),
                av2: Some(Av2LaneInfo {
                    is_intersection: ls.is_intersection,
                    lane_type: ls.lane_type.clone(),
                    left_lane_boundary: left,
                    right_lane_boundary: right,
                    left_lane_mark_type: ls.left_lane_mark_type.clone(),
                    right_lane_mark_type: ls.right_lane_mark_type.clone(),
                    left_neighbor_id: ls.left_neighbor_id,
                    right_neighbor_id: ls.right_neighbor_id,
                    stored_centerline: to_points(&ls.centerline),
                }),
                ..LaneCenter::default()
            }),
        });
    }
    link_neighbors(&mut out);

    for (key, pc) in &map.pedestrian_crossings.0 {
        check_key("pedestrian_crossings", key, pc.id)?;
        nonempty(format!("pedestrian_crossings.{key}.edge1"), &pc.edge1)?;
        nonempty(format!("pedestrian_crossings.{key}.edge2"), &pc.edge2)?;
        let mut polygon = to_points(&pc.edge1);
        polygon.extend(pc.edge2.iter().rev().map(to_point));
        out.push(MapFeature {
            id: pc.id,
            kind: MapFeatureKind::Crosswalk(polygon),
        });
    }
    for (key, da) in &map.drivable_areas.0 {
        check_key("drivable_areas", key, da.id)?;
        nonempty(
            format!("drivable_areas.{key}.area_boundary"),
            &da.area_boundary,
        )?;
        out.push(MapFeature {
            id: da.id,
            kind: MapFeatureKind::DrivableArea(to_points(&da.area_boundary)),
        });
    }
    Ok(out)
}

/// Fill `left_neighbors`/`right_neighbors` from the AV2 neighbour ids. AV2 neighbours run
/// alongside the whole segment, so both index ranges cover the full centrelines; a neighbour
/// outside this (cropped) map is still listed, with the standard 10-point range.
fn link_neighbors(features: &mut [MapFeature]) {
    let lens: HashMap<i64, usize> = features
        .iter()
        .filter_map(|f| match &f.kind {
            MapFeatureKind::Lane(l) => Some((f.id, l.polyline.len())),
            _ => None,
        })
        .collect();
    let neighbor = |own_len: usize, id: i64| LaneNeighbor {
        feature_id: id,
        self_start_index: 0,
        self_end_index: own_len.saturating_sub(1) as i32,
        neighbor_start_index: 0,
        neighbor_end_index: lens
            .get(&id)
            .copied()
            .unwrap_or(NUM_CENTERLINE_INTERP_PTS)
            .saturating_sub(1) as i32,
        boundaries: Vec::new(),
    };
    for f in features.iter_mut() {
        if let MapFeatureKind::Lane(l) = &mut f.kind {
            let own = l.polyline.len();
            let (left, right) = match &l.av2 {
                Some(info) => (info.left_neighbor_id, info.right_neighbor_id),
                None => (None, None),
            };
            l.left_neighbors = left.map(|id| neighbor(own, id)).into_iter().collect();
            l.right_neighbors = right.map(|id| neighbor(own, id)).into_iter().collect();
        }
    }
}

/// What [`json_map`] had to leave out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MapOmissions {
    /// Road lines, road edges, stop signs, speed bumps and driveways (no AV2 counterpart).
    pub unrepresentable_features: usize,
}

/// The map archive for a scene's map features (see the module docs for scenes not read from
/// AV2). `scenario` names the scene in errors.
pub fn json_map(features: &[MapFeature], scenario: &str) -> Result<(JsonMap, MapOmissions)> {
    let unwritable = |what: String| Av2Error::Unwritable {
        scenario: scenario.to_string(),
        what,
    };
    let mut map = JsonMap {
        drivable_areas: Entries::default(),
        lane_segments: Entries::default(),
        pedestrian_crossings: Entries::default(),
    };
    let mut omitted = MapOmissions::default();
    for f in features {
        let key = f.id.to_string();
        match &f.kind {
            MapFeatureKind::Lane(l) => map
                .lane_segments
                .0
                .push((key, json_lane(f.id, l, &unwritable)?)),
            MapFeatureKind::Crosswalk(p) => {
                if p.len() < 2 {
                    return Err(unwritable(format!(
                        "crosswalk {} has {} points; AV2 crossings need two edges",
                        f.id,
                        p.len()
                    )));
                }
                let k = p.len().div_ceil(2);
                let mut edge2 = from_points(&p[k..]);
                edge2.reverse();
                map.pedestrian_crossings.0.push((
                    key,
                    JsonCrossing {
                        id: f.id,
                        edge1: from_points(&p[..k]),
                        edge2,
                    },
                ));
            }
            MapFeatureKind::DrivableArea(p) => {
                if p.is_empty() {
                    return Err(unwritable(format!("drivable area {} has no points", f.id)));
                }
                map.drivable_areas.0.push((
                    key,
                    JsonDrivableArea {
                        id: f.id,
                        area_boundary: from_points(p),
                    },
                ));
            }
            MapFeatureKind::RoadLine(_)
            | MapFeatureKind::RoadEdge(_)
            | MapFeatureKind::StopSign(_)
            | MapFeatureKind::SpeedBump(_)
            | MapFeatureKind::Driveway(_) => omitted.unrepresentable_features += 1,
        }
    }
    for (dict, keys) in [
        (
            "lane_segments",
            map.lane_segments.0.iter().map(|e| &e.0).collect::<Vec<_>>(),
        ),
        (
            "pedestrian_crossings",
            map.pedestrian_crossings.0.iter().map(|e| &e.0).collect(),
        ),
        (
            "drivable_areas",
            map.drivable_areas.0.iter().map(|e| &e.0).collect(),
        ),
    ] {
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = keys.into_iter().find(|k| !seen.insert(*k)) {
            return Err(unwritable(format!("two {dict} entries share the id {dup}")));
        }
    }
    Ok((map, omitted))
}

fn json_lane(
    id: i64,
    l: &LaneCenter,
    unwritable: &impl Fn(String) -> Av2Error,
) -> Result<JsonLaneSegment> {
    if let Some(info) = &l.av2 {
        return Ok(JsonLaneSegment {
            id,
            is_intersection: info.is_intersection,
            lane_type: info.lane_type.clone(),
            left_lane_boundary: from_points(&info.left_lane_boundary),
            right_lane_boundary: from_points(&info.right_lane_boundary),
            left_lane_mark_type: info.left_lane_mark_type.clone(),
            right_lane_mark_type: info.right_lane_mark_type.clone(),
            left_neighbor_id: info.left_neighbor_id,
            right_neighbor_id: info.right_neighbor_id,
            predecessors: l.entry_lanes.clone(),
            successors: l.exit_lanes.clone(),
            centerline: from_points(&info.stored_centerline),
        });
    }
    if l.polyline.len() < 2 {
        return Err(unwritable(format!(
            "lane {id} has {} polyline points; boundaries need at least 2",
            l.polyline.len()
        )));
    }
    let mark = |segs: &[scene::BoundarySegment]| {
        segs.first()
            .map_or("NONE", |s| mark_type(s.boundary_type))
            .to_string()
    };
    Ok(JsonLaneSegment {
        id,
        is_intersection: false,
        lane_type: match l.lane_type {
            LaneType::BikeLane => "BIKE",
            _ => "VEHICLE",
        }
        .to_string(),
        left_lane_boundary: from_points(&offset_polyline(&l.polyline, SYNTHETIC_HALF_LANE_WIDTH_M)),
        right_lane_boundary: from_points(&offset_polyline(
            &l.polyline,
            -SYNTHETIC_HALF_LANE_WIDTH_M,
        )),
        left_lane_mark_type: mark(&l.left_boundaries),
        right_lane_mark_type: mark(&l.right_boundaries),
        left_neighbor_id: l.left_neighbors.first().map(|n| n.feature_id),
        right_neighbor_id: l.right_neighbors.first().map(|n| n.feature_id),
        predecessors: l.entry_lanes.clone(),
        successors: l.exit_lanes.clone(),
        centerline: from_points(&l.polyline),
    })
}

/// The AV2 mark type closest to a WOMD road-line type.
fn mark_type(t: RoadLineType) -> &'static str {
    match t {
        RoadLineType::Unknown => "UNKNOWN",
        RoadLineType::BrokenSingleWhite => "DASHED_WHITE",
        RoadLineType::SolidSingleWhite => "SOLID_WHITE",
        RoadLineType::SolidDoubleWhite => "DOUBLE_SOLID_WHITE",
        RoadLineType::BrokenSingleYellow => "DASHED_YELLOW",
        RoadLineType::BrokenDoubleYellow => "DOUBLE_DASH_YELLOW",
        RoadLineType::SolidSingleYellow => "SOLID_YELLOW",
        RoadLineType::SolidDoubleYellow => "DOUBLE_SOLID_YELLOW",
        RoadLineType::PassingDoubleYellow => "DASH_SOLID_YELLOW",
    }
}

/// `polyline` shifted sideways by `offset` metres (positive = left of the direction of travel),
/// in the x/y plane, each vertex along the normal of the mean direction of its adjacent segments.
pub fn offset_polyline(polyline: &[MapPoint], offset: f64) -> Vec<MapPoint> {
    let n = polyline.len();
    let dir = |a: &MapPoint, b: &MapPoint| {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len = (dx * dx + dy * dy).sqrt();
        (len > 0.0).then(|| (dx / len, dy / len))
    };
    // Zero-length segments have no direction: use the nearest segment that has one.
    let seg_dirs: Vec<Option<(f64, f64)>> =
        polyline.windows(2).map(|w| dir(&w[0], &w[1])).collect();
    let nearest = |i: usize| -> (f64, f64) {
        (0..seg_dirs.len())
            .flat_map(|d| [i.checked_sub(d), Some(i + d)])
            .flatten()
            .filter_map(|j| seg_dirs.get(j).copied().flatten())
            .next()
            .unwrap_or((1.0, 0.0))
    };
    (0..n)
        .map(|i| {
            let before = if i > 0 { nearest(i - 1) } else { nearest(0) };
            let after = if i + 1 < n { nearest(i) } else { before };
            let (mut tx, mut ty) = (before.0 + after.0, before.1 + after.1);
            let len = (tx * tx + ty * ty).sqrt();
            if len > 1e-12 {
                tx /= len;
                ty /= len;
            } else {
                (tx, ty) = after;
            }
            let p = polyline[i];
            MapPoint::new(p.x - ty * offset, p.y + tx * offset, p.z)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_of_a_straight_line_is_parallel() {
        let line = [
            MapPoint::new(0.0, 0.0, 1.0),
            MapPoint::new(5.0, 0.0, 1.0),
            MapPoint::new(10.0, 0.0, 1.0),
        ];
        let left = offset_polyline(&line, 1.75);
        let right = offset_polyline(&line, -1.75);
        for (l, r) in left.iter().zip(&right) {
            assert!((l.y - 1.75).abs() < 1e-12 && (r.y + 1.75).abs() < 1e-12);
            assert_eq!(l.z, 1.0);
        }
    }

    #[test]
    fn offset_survives_duplicate_points() {
        let line = [
            MapPoint::new(0.0, 0.0, 0.0),
            MapPoint::new(0.0, 0.0, 0.0),
            MapPoint::new(0.0, 4.0, 0.0),
        ];
        let left = offset_polyline(&line, 1.0);
        assert!(left.iter().all(|p| (p.x + 1.0).abs() < 1e-12), "{left:?}");
    }
}
