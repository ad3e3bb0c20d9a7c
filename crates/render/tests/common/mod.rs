//! Helpers shared by the render tests and the sample example: FAKE predictions made by bending
//! the ground-truth future (they are not the output of any model), and a small hand-made scene
//! with one map feature of every kind and one agent of every type.

#![allow(dead_code)]

use metrics::prediction::{PredictionGroup, ScenarioPrediction};
use scene::{
    Difficulty, LaneCenter, LaneType, MapFeature, MapFeatureKind, MapPoint, ObjectState,
    ObjectType, RequiredPrediction, RoadEdge, RoadEdgeType, RoadLine, RoadLineType, Scenario,
    SourceFormat, StopSign, Track,
};

/// FAKE predictions: for every track to predict with a ground-truth future, `modes` paths that
/// follow the future bent sideways by growing lateral offsets (-4.5 … +4.5 m at the horizon)
/// and stretched by ±15 %, sampled every `stride` steps after the current one; confidences
/// fall off from the unbent mode and sum to one.
pub fn fake_predictions(s: &Scenario, modes: usize, stride: usize) -> ScenarioPrediction {
    let now = s.current_time_index;
    let mut groups = Vec::new();
    for r in &s.tracks_to_predict {
        let t = &s.tracks[r.track_index];
        let Some(c) = t.states.get(now).filter(|st| st.valid) else {
            continue;
        };
        let future: Vec<&ObjectState> = t.states[now + 1..].iter().collect();
        let steps: Vec<usize> = (stride..=future.len()).step_by(stride).collect();
        if steps.is_empty() {
            continue;
        }
        let mut weights: Vec<f64> = (0..modes)
            .map(|m| {
                let off = m as f64 - (modes as f64 - 1.0) / 2.0;
                (-0.35 * off * off).exp()
            })
            .collect();
        let total: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= total);
        let mut out = Vec::new();
        for (m, w) in weights.iter().enumerate() {
            let off = if modes > 1 {
                -4.5 + 9.0 * m as f64 / (modes as f64 - 1.0)
            } else {
                0.0
            };
            let stretch = 1.0 + 0.15 * (off / 4.5);
            let (sin, cos) = c.heading.sin_cos();
            let mut xs = Vec::new();
            let mut ys = Vec::new();
            let mut last = (c.center_x, c.center_y);
            for (k, &step) in steps.iter().enumerate() {
                // Extrapolate with the last valid future state where the truth has gaps.
                let st = future[step - 1];
                if st.valid {
                    last = (st.center_x, st.center_y);
                }
                let frac = (k + 1) as f64 / steps.len() as f64;
                let dx = (last.0 - c.center_x) * stretch;
                let dy = (last.1 - c.center_y) * stretch;
                let lat = off * frac * frac;
                xs.push((c.center_x + dx - sin * lat) as f32);
                ys.push((c.center_y + dy + cos * lat) as f32);
            }
            out.push((*w as f32, xs, ys));
        }
        groups.push(PredictionGroup::single(t.id, out));
    }
    ScenarioPrediction {
        scenario_id: s.id.clone(),
        groups,
    }
}

fn pts(v: &[(f64, f64)]) -> Vec<MapPoint> {
    v.iter().map(|&(x, y)| MapPoint::new(x, y, 0.0)).collect()
}

fn state(x: f64, y: f64, heading: f64, v: f64, l: f32, w: f32) -> ObjectState {
    ObjectState {
        center_x: x,
        center_y: y,
        center_z: 0.0,
        length: l,
        width: w,
        height: 1.5,
        heading,
        velocity_x: v * heading.cos(),
        velocity_y: v * heading.sin(),
        valid: true,
    }
}

/// A track moving from `(x, y)` along `heading` at `v` m/s over `n` steps of 0.1 s.
#[allow(clippy::too_many_arguments)]
fn moving(
    id: i32,
    t: ObjectType,
    x: f64,
    y: f64,
    heading: f64,
    v: f64,
    n: usize,
    size: (f32, f32),
) -> Track {
    Track {
        id,
        object_type: t,
        states: (0..n)
            .map(|i| {
                let d = v * 0.1 * i as f64;
                state(
                    x + d * heading.cos(),
                    y + d * heading.sin(),
                    heading,
                    v,
                    size.0,
                    size.1,
                )
            })
            .collect(),
        av2: None,
    }
}

/// A hand-made scene of 91 steps (current 10): one feature of every map kind (two lanes), one
/// agent of every type that moves plus one parked car, target = the first vehicle.
pub fn tiny_scene() -> Scenario {
    let n = 91;
    let f = |id: i64, kind: MapFeatureKind| MapFeature { id, kind };
    let map_features = vec![
        f(
            1,
            MapFeatureKind::Lane(LaneCenter {
                lane_type: LaneType::SurfaceStreet,
                polyline: pts(&[(-60.0, -2.0), (0.0, -2.0), (60.0, -2.0)]),
                ..Default::default()
            }),
        ),
        f(
            2,
            MapFeatureKind::Lane(LaneCenter {
                lane_type: LaneType::SurfaceStreet,
                polyline: pts(&[(60.0, 2.0), (0.0, 2.0), (-60.0, 2.0)]),
                ..Default::default()
            }),
        ),
        f(
            3,
            MapFeatureKind::RoadLine(RoadLine {
                line_type: RoadLineType::SolidDoubleYellow,
                polyline: pts(&[(-60.0, 0.0), (60.0, 0.0)]),
            }),
        ),
        f(
            4,
            MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: RoadEdgeType::Boundary,
                polyline: pts(&[(-60.0, -4.5), (60.0, -4.5)]),
            }),
        ),
        f(
            5,
            MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: RoadEdgeType::Boundary,
                polyline: pts(&[(-60.0, 4.5), (60.0, 4.5)]),
            }),
        ),
        f(
            6,
            MapFeatureKind::Crosswalk(pts(&[(20.0, -4.5), (24.0, -4.5), (24.0, 4.5), (20.0, 4.5)])),
        ),
        f(
            7,
            MapFeatureKind::SpeedBump(pts(&[
                (-20.0, -4.5),
                (-19.0, -4.5),
                (-19.0, 4.5),
                (-20.0, 4.5),
            ])),
        ),
        f(
            8,
            MapFeatureKind::Driveway(pts(&[(5.0, 4.5), (10.0, 4.5), (10.0, 12.0), (5.0, 12.0)])),
        ),
        f(
            9,
            MapFeatureKind::StopSign(StopSign {
                lanes: vec![1],
                position: MapPoint::new(18.0, -5.5, 0.0),
            }),
        ),
        f(
            10,
            MapFeatureKind::DrivableArea(pts(&[
                (-60.0, -4.5),
                (60.0, -4.5),
                (60.0, 4.5),
                (-60.0, 4.5),
            ])),
        ),
    ];
    let tracks = vec![
        moving(
            100,
            ObjectType::Vehicle,
            -25.0,
            -2.0,
            0.0,
            8.0,
            n,
            (4.6, 1.9),
        ),
        moving(
            101,
            ObjectType::Pedestrian,
            22.0,
            -7.0,
            std::f64::consts::FRAC_PI_2,
            1.3,
            n,
            (0.6, 0.6),
        ),
        moving(
            102,
            ObjectType::Cyclist,
            30.0,
            2.0,
            std::f64::consts::PI,
            4.0,
            n,
            (1.8, 0.7),
        ),
        moving(103, ObjectType::Other, -40.0, 6.0, 0.3, 0.8, n, (1.0, 1.0)),
        moving(
            104,
            ObjectType::Vehicle,
            8.0,
            7.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
            n,
            (4.4, 1.8),
        ),
    ];
    Scenario {
        id: "tiny-0001".into(),
        source: SourceFormat::Synthetic,
        timestamps_seconds: (0..n).map(|i| i as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks,
        map_features,
        dynamic_map_states: Vec::new(),
        sdc_track_index: Some(0),
        objects_of_interest: Vec::new(),
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 0,
            difficulty: Difficulty::Level1,
        }],
        av2: None,
    }
}
