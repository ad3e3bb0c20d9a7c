//! Small generated scenarios and predictions shared by the integration tests.

#![allow(dead_code)]

use metrics::prediction::{PredictionGroup, ScenarioPrediction};
use scene::{Difficulty, ObjectState, ObjectType, RequiredPrediction, Scenario, Track};

/// A straight-line track at `speed` m/s along x starting at `y0`, valid everywhere.
pub fn straight_track(id: i32, object_type: ObjectType, y0: f64, speed: f64) -> Track {
    Track {
        id,
        object_type,
        states: (0..91)
            .map(|t| ObjectState {
                center_x: speed * (t as f64 - 10.0) * 0.1,
                center_y: y0,
                length: 4.0,
                width: 2.0,
                height: 1.5,
                velocity_x: speed,
                valid: true,
                ..Default::default()
            })
            .collect(),
        av2: None,
    }
}

/// A scenario with two objects to predict (ids 10 and 11) and one other car (id 12) far away.
pub fn scenario(id: &str) -> Scenario {
    Scenario {
        id: id.to_string(),
        timestamps_seconds: (0..91).map(|t| t as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks: vec![
            straight_track(10, ObjectType::Vehicle, 0.0, 10.0),
            straight_track(11, ObjectType::Pedestrian, 20.0, 1.0),
            straight_track(12, ObjectType::Vehicle, -30.0, 5.0),
        ],
        tracks_to_predict: vec![
            RequiredPrediction {
                track_index: 0,
                difficulty: Difficulty::Level1,
            },
            RequiredPrediction {
                track_index: 1,
                difficulty: Difficulty::Level1,
            },
        ],
        ..Default::default()
    }
}

/// The ground-truth future of a track at 2 Hz, offset laterally by `dy` metres.
pub fn future(track: &Track, dy: f32) -> (Vec<f32>, Vec<f32>) {
    (0..16)
        .map(|i| {
            let s = &track.states[(i + 1) * 5 + 10];
            (s.center_x as f32, s.center_y as f32 + dy)
        })
        .unzip()
}

/// Six modes per predicted object: the truth and five laterally offset copies.
pub fn predictions(s: &Scenario) -> ScenarioPrediction {
    ScenarioPrediction {
        scenario_id: s.id.clone(),
        groups: s
            .tracks_to_predict
            .iter()
            .map(|r| {
                let t = &s.tracks[r.track_index];
                PredictionGroup::single(
                    t.id,
                    (0..6).map(|k| {
                        let (x, y) = future(t, 4.0 * k as f32);
                        (0.5 - 0.05 * k as f32, x, y)
                    }),
                )
            })
            .collect(),
    }
}
