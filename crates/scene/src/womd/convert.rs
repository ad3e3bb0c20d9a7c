//! Conversion between the WOMD proto messages and the scene model.
//!
//! Proto → scene checks what consumers rely on (enum ranges, one state per timestamp, indices in
//! range, finite coordinates) and fails with a message naming the track/feature and field;
//! the reader adds the file, record and byte offset. Scene → proto sets every field, so that a
//! written scenario reads back to the same scene.

use crate::scenario::*;
use crate::womd::proto;

fn point_from(p: &proto::MapPoint) -> MapPoint {
    MapPoint {
        x: p.x.unwrap_or_default(),
        y: p.y.unwrap_or_default(),
        z: p.z.unwrap_or_default(),
    }
}

fn point_to(p: &MapPoint) -> proto::MapPoint {
    proto::MapPoint {
        x: Some(p.x),
        y: Some(p.y),
        z: Some(p.z),
    }
}

fn points_from(ps: &[proto::MapPoint]) -> Vec<MapPoint> {
    ps.iter().map(point_from).collect()
}

fn points_to(ps: &[MapPoint]) -> Vec<proto::MapPoint> {
    ps.iter().map(point_to).collect()
}

fn enum_or<T>(
    v: Option<i32>,
    parse: fn(i32) -> Option<T>,
    what: impl Fn() -> String,
) -> Result<T, String> {
    let raw = v.unwrap_or(0);
    parse(raw).ok_or_else(|| format!("{}: enum value {} is not defined", what(), raw))
}

fn boundary_from(b: &proto::BoundarySegment, what: &str) -> Result<BoundarySegment, String> {
    Ok(BoundarySegment {
        lane_start_index: b.lane_start_index.unwrap_or_default(),
        lane_end_index: b.lane_end_index.unwrap_or_default(),
        boundary_feature_id: b.boundary_feature_id.unwrap_or_default(),
        boundary_type: enum_or(b.boundary_type, RoadLineType::from_i32, || {
            format!("{what}.boundary_type")
        })?,
    })
}

fn boundary_to(b: &BoundarySegment) -> proto::BoundarySegment {
    proto::BoundarySegment {
        lane_start_index: Some(b.lane_start_index),
        lane_end_index: Some(b.lane_end_index),
        boundary_feature_id: Some(b.boundary_feature_id),
        boundary_type: Some(b.boundary_type as i32),
    }
}

fn neighbor_from(n: &proto::LaneNeighbor, what: &str) -> Result<LaneNeighbor, String> {
    Ok(LaneNeighbor {
        feature_id: n.feature_id.unwrap_or_default(),
        self_start_index: n.self_start_index.unwrap_or_default(),
        self_end_index: n.self_end_index.unwrap_or_default(),
        neighbor_start_index: n.neighbor_start_index.unwrap_or_default(),
        neighbor_end_index: n.neighbor_end_index.unwrap_or_default(),
        boundaries: n
            .boundaries
            .iter()
            .map(|b| boundary_from(b, what))
            .collect::<Result<_, _>>()?,
    })
}

fn neighbor_to(n: &LaneNeighbor) -> proto::LaneNeighbor {
    proto::LaneNeighbor {
        feature_id: Some(n.feature_id),
        self_start_index: Some(n.self_start_index),
        self_end_index: Some(n.self_end_index),
        neighbor_start_index: Some(n.neighbor_start_index),
        neighbor_end_index: Some(n.neighbor_end_index),
        boundaries: n.boundaries.iter().map(boundary_to).collect(),
    }
}

fn map_feature_from(f: &proto::MapFeature, index: usize) -> Result<MapFeature, String> {
    use proto::FeatureData as F;
    let id = f.id.unwrap_or_default();
    let what = format!("map_features[{index}] (id {id})");
    let kind = match &f.feature_data {
        None => {
            return Err(format!(
                "{what}: no feature_data (expected one of lane, road_line, road_edge, stop_sign, crosswalk, speed_bump, driveway)"
            ));
        }
        Some(F::Lane(l)) => MapFeatureKind::Lane(LaneCenter {
            speed_limit_mph: l.speed_limit_mph.unwrap_or_default(),
            lane_type: enum_or(l.r#type, LaneType::from_i32, || format!("{what}.lane.type"))?,
            interpolating: l.interpolating.unwrap_or_default(),
            polyline: points_from(&l.polyline),
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_boundaries: l
                .left_boundaries
                .iter()
                .map(|b| boundary_from(b, &what))
                .collect::<Result<_, _>>()?,
            right_boundaries: l
                .right_boundaries
                .iter()
                .map(|b| boundary_from(b, &what))
                .collect::<Result<_, _>>()?,
            left_neighbors: l
                .left_neighbors
                .iter()
                .map(|n| neighbor_from(n, &what))
                .collect::<Result<_, _>>()?,
            right_neighbors: l
                .right_neighbors
                .iter()
                .map(|n| neighbor_from(n, &what))
                .collect::<Result<_, _>>()?,
            av2: None,
        }),
        Some(F::RoadLine(l)) => MapFeatureKind::RoadLine(RoadLine {
            line_type: enum_or(l.r#type, RoadLineType::from_i32, || {
                format!("{what}.road_line.type")
            })?,
            polyline: points_from(&l.polyline),
        }),
        Some(F::RoadEdge(e)) => MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: enum_or(e.r#type, RoadEdgeType::from_i32, || {
                format!("{what}.road_edge.type")
            })?,
            polyline: points_from(&e.polyline),
        }),
        Some(F::StopSign(s)) => MapFeatureKind::StopSign(StopSign {
            lanes: s.lane.clone(),
            position: s.position.as_ref().map(point_from).unwrap_or_default(),
        }),
        Some(F::Crosswalk(p)) => MapFeatureKind::Crosswalk(points_from(&p.polygon)),
        Some(F::SpeedBump(p)) => MapFeatureKind::SpeedBump(points_from(&p.polygon)),
        Some(F::Driveway(p)) => MapFeatureKind::Driveway(points_from(&p.polygon)),
    };
    Ok(MapFeature { id, kind })
}

fn map_feature_to(f: &MapFeature) -> proto::MapFeature {
    use proto::FeatureData as F;
    let polygon = |p: &[MapPoint]| proto::Polygon {
        polygon: points_to(p),
    };
    let data = match &f.kind {
        MapFeatureKind::Lane(l) => F::Lane(proto::LaneCenter {
            speed_limit_mph: Some(l.speed_limit_mph),
            r#type: Some(l.lane_type as i32),
            interpolating: Some(l.interpolating),
            polyline: points_to(&l.polyline),
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_neighbors: l.left_neighbors.iter().map(neighbor_to).collect(),
            right_neighbors: l.right_neighbors.iter().map(neighbor_to).collect(),
            left_boundaries: l.left_boundaries.iter().map(boundary_to).collect(),
            right_boundaries: l.right_boundaries.iter().map(boundary_to).collect(),
        }),
        MapFeatureKind::RoadLine(l) => F::RoadLine(proto::RoadLine {
            r#type: Some(l.line_type as i32),
            polyline: points_to(&l.polyline),
        }),
        MapFeatureKind::RoadEdge(e) => F::RoadEdge(proto::RoadEdge {
            r#type: Some(e.edge_type as i32),
            polyline: points_to(&e.polyline),
        }),
        // WOMD has no drivable-area feature: its boundary is the road edge (closed ring).
        MapFeatureKind::DrivableArea(p) => {
            let mut ring = points_to(p);
            if let (Some(first), Some(last)) = (p.first(), p.last())
                && first != last
            {
                ring.push(point_to(first));
            }
            F::RoadEdge(proto::RoadEdge {
                r#type: Some(RoadEdgeType::Boundary as i32),
                polyline: ring,
            })
        }
        MapFeatureKind::StopSign(s) => F::StopSign(proto::StopSign {
            lane: s.lanes.clone(),
            position: Some(point_to(&s.position)),
        }),
        MapFeatureKind::Crosswalk(p) => F::Crosswalk(polygon(p)),
        MapFeatureKind::SpeedBump(p) => F::SpeedBump(polygon(p)),
        MapFeatureKind::Driveway(p) => F::Driveway(polygon(p)),
    };
    proto::MapFeature {
        id: Some(f.id),
        feature_data: Some(data),
    }
}

/// Converts a decoded proto into the scene model, checking enum ranges, indices and array sizes.
/// The error message names the offending element and field.
pub fn scenario_from_proto(p: &proto::Scenario) -> Result<Scenario, String> {
    let id = p.scenario_id.clone().unwrap_or_default();
    let n = p.timestamps_seconds.len();
    let mut tracks = Vec::with_capacity(p.tracks.len());
    for (ti, t) in p.tracks.iter().enumerate() {
        let tid = t.id.unwrap_or_default();
        let object_type = enum_or(t.object_type, ObjectType::from_i32, || {
            format!("tracks[{ti}] (id {tid}).object_type")
        })?;
        if t.states.len() != n {
            return Err(format!(
                "tracks[{ti}] (id {tid}): {} states but {} timestamps",
                t.states.len(),
                n
            ));
        }
        let states = t
            .states
            .iter()
            .map(|s| ObjectState {
                center_x: s.center_x.unwrap_or_default(),
                center_y: s.center_y.unwrap_or_default(),
                center_z: s.center_z.unwrap_or_default(),
                length: s.length.unwrap_or_default(),
                width: s.width.unwrap_or_default(),
                height: s.height.unwrap_or_default(),
                heading: s.heading.unwrap_or_default() as f64,
                velocity_x: s.velocity_x.unwrap_or_default() as f64,
                velocity_y: s.velocity_y.unwrap_or_default() as f64,
                valid: s.valid.unwrap_or_default(),
            })
            .collect();
        tracks.push(Track {
            id: tid,
            object_type,
            states,
            av2: None,
        });
    }
    let map_features = p
        .map_features
        .iter()
        .enumerate()
        .map(|(i, f)| map_feature_from(f, i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut dynamic_map_states = Vec::with_capacity(p.dynamic_map_states.len());
    for (si, d) in p.dynamic_map_states.iter().enumerate() {
        let mut lane_states = Vec::with_capacity(d.lane_states.len());
        for (li, l) in d.lane_states.iter().enumerate() {
            lane_states.push(TrafficSignalLaneState {
                lane: l.lane.unwrap_or_default(),
                state: enum_or(l.state, SignalState::from_i32, || {
                    format!("dynamic_map_states[{si}].lane_states[{li}].state")
                })?,
                stop_point: l.stop_point.as_ref().map(point_from).unwrap_or_default(),
            });
        }
        dynamic_map_states.push(DynamicMapState { lane_states });
    }
    let index = |v: i32, what: &str| -> Result<usize, String> {
        usize::try_from(v)
            .ok()
            .filter(|&i| i < tracks.len())
            .ok_or_else(|| format!("{what} {v} is not a track index (0..{})", tracks.len()))
    };
    let sdc_track_index = match p.sdc_track_index {
        Some(v) => Some(index(v, "sdc_track_index")?),
        None => None,
    };
    let mut tracks_to_predict = Vec::with_capacity(p.tracks_to_predict.len());
    for (i, r) in p.tracks_to_predict.iter().enumerate() {
        tracks_to_predict.push(RequiredPrediction {
            track_index: index(
                r.track_index.unwrap_or_default(),
                &format!("tracks_to_predict[{i}].track_index"),
            )?,
            difficulty: enum_or(r.difficulty, Difficulty::from_i32, || {
                format!("tracks_to_predict[{i}].difficulty")
            })?,
        });
    }
    let current = p.current_time_index.unwrap_or_default();
    let current_time_index = usize::try_from(current)
        .ok()
        .filter(|&c| c < n)
        .ok_or_else(|| format!("current_time_index {current} outside 0..{n}"))?;
    let scenario = Scenario {
        id,
        source: SourceFormat::WomdScenario,
        timestamps_seconds: p.timestamps_seconds.clone(),
        current_time_index,
        tracks,
        map_features,
        dynamic_map_states,
        sdc_track_index,
        objects_of_interest: p.objects_of_interest.clone(),
        tracks_to_predict,
        av2: None,
    };
    scenario.validate().map_err(|e| match e {
        crate::SceneError::Invalid { what, .. } => what,
        other => other.to_string(),
    })?;
    Ok(scenario)
}

/// Converts a scene into the proto, setting every field. Headings and velocities are stored as
/// float32 by the format (exact for scenes read from WOMD).
pub fn scenario_to_proto(s: &Scenario) -> proto::Scenario {
    proto::Scenario {
        timestamps_seconds: s.timestamps_seconds.clone(),
        tracks: s
            .tracks
            .iter()
            .map(|t| proto::Track {
                id: Some(t.id),
                object_type: Some(t.object_type as i32),
                states: t
                    .states
                    .iter()
                    .map(|st| proto::ObjectState {
                        center_x: Some(st.center_x),
                        center_y: Some(st.center_y),
                        center_z: Some(st.center_z),
                        length: Some(st.length),
                        width: Some(st.width),
                        height: Some(st.height),
                        heading: Some(st.heading as f32),
                        velocity_x: Some(st.velocity_x as f32),
                        velocity_y: Some(st.velocity_y as f32),
                        valid: Some(st.valid),
                    })
                    .collect(),
            })
            .collect(),
        objects_of_interest: s.objects_of_interest.clone(),
        scenario_id: Some(s.id.clone()),
        sdc_track_index: s.sdc_track_index.map(|i| i as i32),
        dynamic_map_states: s
            .dynamic_map_states
            .iter()
            .map(|d| proto::DynamicMapState {
                lane_states: d
                    .lane_states
                    .iter()
                    .map(|l| proto::TrafficSignalLaneState {
                        lane: Some(l.lane),
                        state: Some(l.state as i32),
                        stop_point: Some(point_to(&l.stop_point)),
                    })
                    .collect(),
            })
            .collect(),
        map_features: s.map_features.iter().map(map_feature_to).collect(),
        current_time_index: Some(s.current_time_index as i32),
        tracks_to_predict: s
            .tracks_to_predict
            .iter()
            .map(|r| proto::RequiredPrediction {
                track_index: Some(r.track_index as i32),
                difficulty: Some(r.difficulty as i32),
            })
            .collect(),
    }
}
