//! Properties of generated scenarios: determinism, physical plausibility, map completeness and
//! consistency of the lane graph.

mod common;

use scene::{
    LaneType, MapFeatureKind, MapFeatureType, ObjectType, RoadEdgeType, Scenario, SignalState,
};
use std::collections::{BTreeSet, HashSet};
use synth::{SynthConfig, generate_scenario};

fn scene(seed: u64, index: u64) -> Scenario {
    generate_scenario(&SynthConfig::default(), seed, index).expect("default config generates")
}

fn scenes(n: u64) -> Vec<Scenario> {
    (0..n).map(|i| scene(7, i)).collect()
}

#[test]
fn same_seed_and_index_give_the_same_scenario() {
    let a = scene(42, 3);
    let b = scene(42, 3);
    assert_eq!(a, b);
    let c = scene(42, 4);
    let d = scene(43, 3);
    assert_ne!(a.id, c.id);
    assert_ne!(a.id, d.id);
    assert_ne!(a.tracks, c.tracks);
}

#[test]
fn scenarios_have_the_womd_layout() {
    for s in scenes(6) {
        s.validate().unwrap();
        assert_eq!(s.num_steps(), 91);
        assert_eq!(s.current_time_index, 10);
        assert_eq!(s.timestamps_seconds[0], 0.0);
        assert!((s.timestamps_seconds[90] - 9.0).abs() < 1e-12);
        assert_eq!(s.dynamic_map_states.len(), 91);
        let sdc = s.sdc_track_index.expect("every scene has an SDC");
        assert!(
            s.tracks[sdc].states.iter().all(|st| st.valid),
            "SDC always valid"
        );
        assert_eq!(s.tracks[sdc].object_type, ObjectType::Vehicle);
        assert!(!s.tracks_to_predict.is_empty() && s.tracks_to_predict.len() <= 8);
        let mut seen = HashSet::new();
        for r in &s.tracks_to_predict {
            assert!(seen.insert(r.track_index), "duplicate target");
            assert_ne!(Some(r.track_index), s.sdc_track_index);
            let t = &s.tracks[r.track_index];
            assert!(t.states[10].valid && t.states[90].valid);
        }
        let ids: HashSet<i32> = s.tracks.iter().map(|t| t.id).collect();
        assert_eq!(ids.len(), s.tracks.len(), "track ids unique");
        for id in &s.objects_of_interest {
            assert!(ids.contains(id));
        }
        // Coordinates are city-scale, like WOMD's.
        let st = s.tracks[sdc].states[10];
        assert!(st.center_x.abs() < 10_000.0 && st.center_y.abs() < 10_000.0);
        // Stored floats survive the proto's f32 fields unchanged.
        for t in &s.tracks {
            for st in &t.states {
                assert_eq!(st.heading, f64::from(st.heading as f32));
                assert_eq!(st.velocity_x, f64::from(st.velocity_x as f32));
                assert!(
                    st.heading >= -std::f64::consts::PI - 1e-6
                        && st.heading <= std::f64::consts::PI + 1e-6
                );
            }
        }
    }
}

#[test]
fn motion_is_physically_plausible() {
    for s in scenes(8) {
        for t in &s.tracks {
            let (vmax, amax, yaw_max) = match t.object_type {
                ObjectType::Vehicle => (25.0, 8.0, 1.5),
                ObjectType::Cyclist => (10.0, 5.0, 2.0),
                ObjectType::Pedestrian => (3.0, 4.0, f64::INFINITY),
                _ => (25.0, 8.0, f64::INFINITY),
            };
            for (step, w) in t.states.windows(2).enumerate() {
                let (a, b) = (w[0], w[1]);
                if !(a.valid && b.valid) {
                    continue;
                }
                let (va, vb) = (
                    a.velocity_x.hypot(a.velocity_y),
                    b.velocity_x.hypot(b.velocity_y),
                );
                assert!(va <= vmax, "{} {:?} speed {va}", s.id, t.object_type);
                let acc = (vb - va).abs() / 0.1;
                assert!(
                    acc <= amax,
                    "{} track {} {:?} accel {acc}",
                    s.id,
                    t.id,
                    t.object_type
                );
                // Displacement agrees with the stored velocity.
                let moved = (b.center_x - a.center_x).hypot(b.center_y - a.center_y);
                // Allowing for 7 sigma of the sensor's position noise on both states.
                let sigma = SynthConfig::default().position_noise_m
                    * if t.object_type == ObjectType::Pedestrian {
                        2.0
                    } else {
                        1.5
                    };
                let tolerance = 1.0 + 7.0 * sigma * std::f64::consts::SQRT_2 / 0.1;
                assert!(
                    (moved / 0.1 - (va + vb) / 2.0).abs() < tolerance,
                    "{} track {} {:?} jumps at step {step}: moved {moved} m, speeds {va} {vb}",
                    s.id,
                    t.id,
                    t.object_type
                );
                if va.min(vb) > 2.0 {
                    let dh = common_wrap(b.heading - a.heading).abs() / 0.1;
                    assert!(
                        dh <= yaw_max,
                        "{} track {} {:?} yaw rate {dh}",
                        s.id,
                        t.id,
                        t.object_type
                    );
                }
            }
        }
    }
}

fn common_wrap(a: f64) -> f64 {
    let pi = std::f64::consts::PI;
    (a + pi).rem_euclid(2.0 * pi) - pi
}

fn corners(st: &scene::ObjectState, shrink: f64) -> [(f64, f64); 4] {
    let (c, s) = (st.heading.cos(), st.heading.sin());
    let (l, w) = (
        st.length as f64 * shrink / 2.0,
        st.width as f64 * shrink / 2.0,
    );
    [(l, w), (l, -w), (-l, -w), (-l, w)]
        .map(|(x, y)| (st.center_x + c * x - s * y, st.center_y + s * x + c * y))
}

fn separated(a: &[(f64, f64); 4], b: &[(f64, f64); 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let (p, q) = (poly[i], poly[(i + 1) % 4]);
            let axis = (-(q.1 - p.1), q.0 - p.0);
            let proj = |pts: &[(f64, f64); 4]| {
                pts.iter()
                    .map(|v| v.0 * axis.0 + v.1 * axis.1)
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 <= b0 || b1 <= a0 {
                return true;
            }
        }
    }
    false
}

#[test]
fn vehicles_never_overlap() {
    for s in scenes(8) {
        let vehicles: Vec<_> = s
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Vehicle)
            .collect();
        for step in 0..s.num_steps() {
            // Boxes shrunk by 3 % so that centimetre sensor noise on touching queues does not count.
            let boxes: Vec<_> = vehicles
                .iter()
                .filter(|t| t.states[step].valid)
                .map(|t| (t.id, corners(&t.states[step], 0.97)))
                .collect();
            for i in 0..boxes.len() {
                for j in i + 1..boxes.len() {
                    assert!(
                        separated(&boxes[i].1, &boxes[j].1),
                        "{}: vehicles {} and {} overlap at step {step}",
                        s.id,
                        boxes[i].0,
                        boxes[j].0
                    );
                }
            }
        }
    }
}

#[test]
fn moving_vehicles_are_on_lanes() {
    for s in scenes(5) {
        let lanes: Vec<Vec<(f64, f64)>> = s
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                MapFeatureKind::Lane(l) if l.lane_type != LaneType::BikeLane => {
                    Some(l.polyline.iter().map(|p| (p.x, p.y)).collect())
                }
                _ => None,
            })
            .collect();
        let dist = |x: f64, y: f64| {
            lanes
                .iter()
                .flat_map(|l| l.windows(2))
                .map(|w| seg_dist((x, y), w[0], w[1]))
                .fold(f64::INFINITY, f64::min)
        };
        let mut checked = 0;
        for t in s
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Vehicle)
        {
            for st in t.states.iter().step_by(5).filter(|st| st.valid) {
                if st.velocity_x.hypot(st.velocity_y) < 1.0 {
                    continue;
                }
                // Half a lane plus room for pulling over into a parking strip.
                let d = dist(st.center_x, st.center_y);
                assert!(
                    d < 3.3,
                    "{}: vehicle {} is {d:.2} m from any lane",
                    s.id,
                    t.id
                );
                checked += 1;
            }
        }
        assert!(
            checked > 10,
            "{}: too few moving vehicles ({checked})",
            s.id
        );
    }
}

fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a.0 + t * dx - p.0).hypot(a.1 + t * dy - p.1)
}

#[test]
fn every_map_feature_type_appears_across_a_few_seeds() {
    let mut types = BTreeSet::new();
    let mut lane_types = HashSet::new();
    let mut line_types = HashSet::new();
    let mut edge_types = HashSet::new();
    let mut signal_states = HashSet::new();
    let mut agent_types = HashSet::new();
    for s in scenes(12) {
        for f in &s.map_features {
            types.insert(f.kind.feature_type());
            match &f.kind {
                MapFeatureKind::Lane(l) => {
                    lane_types.insert(l.lane_type);
                }
                MapFeatureKind::RoadLine(l) => {
                    line_types.insert(l.line_type);
                }
                MapFeatureKind::RoadEdge(e) => {
                    edge_types.insert(e.edge_type);
                }
                _ => {}
            }
        }
        for d in &s.dynamic_map_states {
            signal_states.extend(d.lane_states.iter().map(|l| l.state));
        }
        agent_types.extend(s.tracks.iter().map(|t| t.object_type));
    }
    for t in [
        MapFeatureType::Lane,
        MapFeatureType::RoadLine,
        MapFeatureType::RoadEdge,
        MapFeatureType::StopSign,
        MapFeatureType::Crosswalk,
        MapFeatureType::SpeedBump,
        MapFeatureType::Driveway,
    ] {
        assert!(types.contains(&t), "no {} in 12 scenes", t.name());
    }
    assert!(
        lane_types.contains(&LaneType::SurfaceStreet) && lane_types.contains(&LaneType::BikeLane)
    );
    assert!(
        edge_types.contains(&RoadEdgeType::Boundary) && edge_types.contains(&RoadEdgeType::Median)
    );
    assert!(line_types.len() >= 4, "road line types: {line_types:?}");
    for st in [SignalState::Go, SignalState::Caution, SignalState::Stop] {
        assert!(signal_states.contains(&st), "no {st:?} signal state");
    }
    for t in [
        ObjectType::Vehicle,
        ObjectType::Pedestrian,
        ObjectType::Cyclist,
    ] {
        assert!(agent_types.contains(&t), "no {t:?}");
    }
}

#[test]
fn map_references_are_consistent() {
    for s in scenes(6) {
        let ids: Vec<i64> = s.map_features.iter().map(|f| f.id).collect();
        let unique: HashSet<i64> = ids.iter().copied().collect();
        assert_eq!(unique.len(), ids.len(), "{}: map feature ids unique", s.id);
        let lanes: HashSet<i64> = s
            .map_features
            .iter()
            .filter(|f| matches!(f.kind, MapFeatureKind::Lane(_)))
            .map(|f| f.id)
            .collect();
        let mut with_entries = 0;
        for f in &s.map_features {
            match &f.kind {
                MapFeatureKind::Lane(l) => {
                    assert!(l.polyline.len() >= 2);
                    for e in l.entry_lanes.iter().chain(&l.exit_lanes) {
                        assert!(
                            lanes.contains(e),
                            "{}: lane {} links to missing {e}",
                            s.id,
                            f.id
                        );
                    }
                    with_entries +=
                        usize::from(!l.entry_lanes.is_empty() && !l.exit_lanes.is_empty());
                    for n in l.left_neighbors.iter().chain(&l.right_neighbors) {
                        assert!(lanes.contains(&n.feature_id));
                        assert!((n.self_end_index as usize) < l.polyline.len());
                    }
                    for b in l.left_boundaries.iter().chain(&l.right_boundaries) {
                        assert!(unique.contains(&b.boundary_feature_id));
                        assert!((b.lane_end_index as usize) < l.polyline.len());
                    }
                    // Lanes are sampled like WOMD's, about every half metre.
                    for w in l.polyline.windows(2) {
                        let d = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
                        assert!(d > 0.05 && d < 1.0, "{}: lane {} spacing {d}", s.id, f.id);
                    }
                }
                MapFeatureKind::StopSign(st) => {
                    assert!(!st.lanes.is_empty());
                    assert!(st.lanes.iter().all(|l| lanes.contains(l)));
                }
                MapFeatureKind::Crosswalk(p)
                | MapFeatureKind::SpeedBump(p)
                | MapFeatureKind::Driveway(p) => {
                    assert!(p.len() >= 3)
                }
                _ => {}
            }
        }
        assert!(
            with_entries > 0,
            "{}: intersection lanes have entries and exits",
            s.id
        );
        for d in &s.dynamic_map_states {
            assert!(d.lane_states.iter().all(|l| lanes.contains(&l.lane)));
        }
    }
}

#[test]
fn bad_config_is_an_error_not_a_panic() {
    let cfg = SynthConfig {
        lane_width_m: -1.0,
        ..SynthConfig::default()
    };
    let err = generate_scenario(&cfg, 1, 0).unwrap_err();
    assert!(err.to_string().contains("lane_width_m"), "{err}");
    let cfg = SynthConfig {
        pedestrians: (5, 2),
        ..SynthConfig::default()
    };
    assert!(generate_scenario(&cfg, 1, 0).is_err());
    // A config file may name only some fields; unknown fields are refused.
    let partial: SynthConfig = serde_json::from_str(r#"{"arm_length_m": 120.0}"#).unwrap();
    assert_eq!(partial.arm_length_m, 120.0);
    assert_eq!(partial.lane_width_m, SynthConfig::default().lane_width_m);
    assert!(serde_json::from_str::<SynthConfig>(r#"{"arm_lenght_m": 1}"#).is_err());
    let _ = common::TrajectoryType::ALL;
}

#[test]
fn nobody_enters_on_red() {
    let mut checked_signals = 0;
    let mut crossings = 0;
    for s in scenes(12) {
        let lanes: std::collections::HashMap<i64, &scene::LaneCenter> = s
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                MapFeatureKind::Lane(l) => Some((f.id, l)),
                _ => None,
            })
            .collect();
        let Some(first) = s.dynamic_map_states.first() else {
            continue;
        };
        for (li, ls) in first.lane_states.iter().enumerate() {
            checked_signals += 1;
            let lane = lanes[&ls.lane];
            let n = lane.polyline.len();
            let (a, b) = (lane.polyline[n - 2], lane.polyline[n - 1]);
            let len = (b.x - a.x).hypot(b.y - a.y);
            let dir = ((b.x - a.x) / len, (b.y - a.y) / len);
            let p = ls.stop_point;
            for t in s
                .tracks
                .iter()
                .filter(|t| t.object_type == ObjectType::Vehicle)
            {
                for step in 1..s.num_steps() {
                    let (u, v) = (t.states[step - 1], t.states[step]);
                    if !(u.valid && v.valid) {
                        continue;
                    }
                    let along = |x: f64, y: f64| (x - p.x) * dir.0 + (y - p.y) * dir.1;
                    let across = |x: f64, y: f64| ((x - p.x) * -dir.1 + (y - p.y) * dir.0).abs();
                    let crosses = along(u.center_x, u.center_y) < 0.0
                        && along(v.center_x, v.center_y) >= 0.0
                        && across(v.center_x, v.center_y) < 1.5;
                    // Red for more than a second (a car that entered on yellow may still be
                    // crossing with its centre just after the change).
                    let red_for = (0..=step.min(10))
                        .take_while(|k| {
                            s.dynamic_map_states[step - k].lane_states[li].state
                                == SignalState::Stop
                        })
                        .count();
                    crossings += usize::from(crosses);
                    assert!(
                        !(crosses && red_for > 10),
                        "{}: vehicle {} crosses the stop line of lane {} at step {step} on red",
                        s.id,
                        t.id,
                        ls.lane
                    );
                }
            }
        }
    }
    assert!(checked_signals > 0, "no signalised scene among the 12");
    // The check does see cars entering (on green and yellow).
    assert!(crossings > 5, "only {crossings} stop-line crossings seen");
}
