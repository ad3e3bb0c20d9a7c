//! The trajectory-type classification of the official `ClassifyTrack` (the mAP buckets), public
//! so that data generators and demos can report the mix of their scenarios.

use crate::geometry::normalize_angle;
use crate::ground_truth::GtState;
use serde::{Deserialize, Serialize};

/// Trajectory classes of the mAP metric, in the enum order of the official code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TrajectoryType {
    Stationary = 0,
    Straight = 1,
    StraightLeft = 2,
    StraightRight = 3,
    LeftUTurn = 4,
    LeftTurn = 5,
    RightUTurn = 6,
    RightTurn = 7,
}

impl TrajectoryType {
    /// All eight classes in enum order.
    pub const ALL: [TrajectoryType; 8] = [
        TrajectoryType::Stationary,
        TrajectoryType::Straight,
        TrajectoryType::StraightLeft,
        TrajectoryType::StraightRight,
        TrajectoryType::LeftUTurn,
        TrajectoryType::LeftTurn,
        TrajectoryType::RightUTurn,
        TrajectoryType::RightTurn,
    ];

    /// The official upper-case name (`STRAIGHT_LEFT`, ...).
    pub fn name(self) -> &'static str {
        match self {
            TrajectoryType::Stationary => "STATIONARY",
            TrajectoryType::Straight => "STRAIGHT",
            TrajectoryType::StraightLeft => "STRAIGHT_LEFT",
            TrajectoryType::StraightRight => "STRAIGHT_RIGHT",
            TrajectoryType::LeftUTurn => "LEFT_U_TURN",
            TrajectoryType::LeftTurn => "LEFT_TURN",
            TrajectoryType::RightUTurn => "RIGHT_U_TURN",
            TrajectoryType::RightTurn => "RIGHT_TURN",
        }
    }

    /// Priority when a joint prediction's agents have different classes (highest wins).
    pub fn joint_priority(self) -> u8 {
        match self {
            TrajectoryType::Stationary => 0,
            TrajectoryType::Straight => 1,
            TrajectoryType::StraightRight => 2,
            TrajectoryType::StraightLeft => 3,
            TrajectoryType::RightTurn => 4,
            TrajectoryType::LeftTurn => 5,
            TrajectoryType::LeftUTurn => 6,
            TrajectoryType::RightUTurn => 7,
        }
    }

    /// The mAP bucket: right U-turns are counted with right turns (7 buckets).
    pub fn map_bucket(self) -> TrajectoryType {
        match self {
            TrajectoryType::RightUTurn => TrajectoryType::RightTurn,
            t => t,
        }
    }
}

const MAX_SPEED_FOR_STATIONARY: f32 = 2.0;
const MAX_DISPLACEMENT_FOR_STATIONARY: f64 = 3.0;
const MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT: f32 = 2.5;
const MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN: f32 = 0.0;
const MAX_ABS_HEADING_DIFF_FOR_STRAIGHT: f32 = (std::f64::consts::PI / 6.0) as f32;

/// Classifies a track (in the op's float32 precision) from its state at `start` to its last
/// valid state after `start`. `None` when `start` is invalid or no later state is valid.
pub fn classify_states(states: &[GtState], start: usize) -> Option<TrajectoryType> {
    let end_index = (start + 1..states.len()).rev().find(|&i| states[i].valid)?;
    let s = states.get(start).filter(|s| s.valid)?;
    let e = &states[end_index];
    let x_delta = e.x as f64 - s.x as f64;
    let y_delta = e.y as f64 - s.y as f64;
    let final_displacement = x_delta.hypot(y_delta);
    // The official code takes the heading difference and the speeds in float precision.
    let heading_diff = normalize_angle((e.heading - s.heading) as f64) as f32;
    let (sin, cos) = (-(s.heading as f64)).sin_cos();
    let dx = (x_delta * cos - y_delta * sin) as f32;
    let dy = (x_delta * sin + y_delta * cos) as f32;
    let start_speed = s.velocity_x.hypot(s.velocity_y);
    let end_speed = e.velocity_x.hypot(e.velocity_y);
    let max_speed = start_speed.max(end_speed);

    if max_speed < MAX_SPEED_FOR_STATIONARY && final_displacement < MAX_DISPLACEMENT_FOR_STATIONARY
    {
        return Some(TrajectoryType::Stationary);
    }
    if heading_diff.abs() < MAX_ABS_HEADING_DIFF_FOR_STRAIGHT {
        if dy.abs() < MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT {
            return Some(TrajectoryType::Straight);
        }
        return Some(if dy < 0.0 {
            TrajectoryType::StraightRight
        } else {
            TrajectoryType::StraightLeft
        });
    }
    if dy < 0.0 {
        return Some(if dx < MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN {
            TrajectoryType::RightUTurn
        } else {
            TrajectoryType::RightTurn
        });
    }
    Some(if dx < MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN {
        TrajectoryType::LeftUTurn
    } else {
        TrajectoryType::LeftTurn
    })
}

/// Classifies a scene track from its state at `current_step` (WOMD: 10, AV2: 49) to its last
/// valid state, with the official thresholds (positions cast to float32 like the official op).
pub fn classify_track(track: &scene::Track, current_step: usize) -> Option<TrajectoryType> {
    let states: Vec<GtState> = track.states.iter().map(GtState::from_scene).collect();
    classify_states(&states, current_step)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A track moving at `speed` along heading 0, then ending at `(ex, ey)` with heading `eh`.
    fn track(speed: f32, ex: f32, ey: f32, eh: f32) -> Vec<GtState> {
        let mut states = vec![GtState::default(); 91];
        states[10] = GtState {
            velocity_x: speed,
            valid: true,
            length: 4.0,
            width: 2.0,
            ..Default::default()
        };
        states[90] = GtState {
            x: ex,
            y: ey,
            heading: eh,
            velocity_x: speed,
            valid: true,
            ..Default::default()
        };
        states
    }

    #[test]
    fn every_class_from_its_defining_geometry() {
        use TrajectoryType::*;
        let pi = std::f32::consts::PI;
        assert_eq!(
            classify_states(&track(1.0, 1.0, 0.5, 0.0), 10),
            Some(Stationary)
        );
        assert_eq!(
            classify_states(&track(10.0, 80.0, 1.0, 0.1), 10),
            Some(Straight)
        );
        assert_eq!(
            classify_states(&track(10.0, 80.0, 3.5, 0.1), 10),
            Some(StraightLeft)
        );
        assert_eq!(
            classify_states(&track(10.0, 80.0, -3.5, -0.1), 10),
            Some(StraightRight)
        );
        assert_eq!(
            classify_states(&track(8.0, 20.0, 20.0, pi / 2.0), 10),
            Some(LeftTurn)
        );
        assert_eq!(
            classify_states(&track(8.0, 20.0, -20.0, -pi / 2.0), 10),
            Some(RightTurn)
        );
        assert_eq!(
            classify_states(&track(8.0, -2.0, 10.0, pi), 10),
            Some(LeftUTurn)
        );
        assert_eq!(
            classify_states(&track(8.0, -2.0, -10.0, -pi), 10),
            Some(RightUTurn)
        );
        assert_eq!(RightUTurn.map_bucket(), RightTurn);
    }

    #[test]
    fn no_class_without_valid_start_or_future() {
        let mut s = track(5.0, 10.0, 0.0, 0.0);
        s[10].valid = false;
        assert_eq!(classify_states(&s, 10), None);
        let mut s = track(5.0, 10.0, 0.0, 0.0);
        s[90].valid = false;
        assert_eq!(classify_states(&s, 10), None);
    }

    #[test]
    fn end_is_the_last_valid_state() {
        // Straight at step 50, but the last valid state (step 90) has turned left.
        let mut s = track(8.0, 20.0, 20.0, std::f32::consts::FRAC_PI_2);
        s[50] = GtState {
            x: 40.0,
            valid: true,
            ..Default::default()
        };
        assert_eq!(classify_states(&s, 10), Some(TrajectoryType::LeftTurn));
    }
}
