//! Helpers shared by the integration tests: a private copy of the WOMD trajectory-type
//! classifier (metrics.md, `ClassifyTrack`), so that these tests do not depend on the
//! `metrics` crate, and the constant-velocity baseline.

#![allow(dead_code)]

use scene::{ObjectState, Scenario, Track};
use std::f64::consts::PI;

/// WOMD trajectory types; RIGHT_U_TURN is merged into RIGHT_TURN as in the metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TrajectoryType {
    Stationary,
    Straight,
    StraightRight,
    StraightLeft,
    RightTurn,
    LeftTurn,
    LeftUTurn,
}

impl TrajectoryType {
    pub const ALL: [TrajectoryType; 7] = [
        TrajectoryType::Stationary,
        TrajectoryType::Straight,
        TrajectoryType::StraightRight,
        TrajectoryType::StraightLeft,
        TrajectoryType::RightTurn,
        TrajectoryType::LeftTurn,
        TrajectoryType::LeftUTurn,
    ];
}

fn speed(s: &ObjectState) -> f64 {
    s.velocity_x.hypot(s.velocity_y)
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Classifies a track from the current step to its last valid step after it.
pub fn classify(track: &Track, current: usize) -> Option<TrajectoryType> {
    let start = track.states.get(current).filter(|s| s.valid)?;
    let end_index = (current + 1..track.states.len())
        .rev()
        .find(|&i| track.states[i].valid)?;
    let end = &track.states[end_index];
    let (dx0, dy0) = (end.center_x - start.center_x, end.center_y - start.center_y);
    let (c, s) = (start.heading.cos(), start.heading.sin());
    let dx = c * dx0 + s * dy0;
    let dy = -s * dx0 + c * dy0;
    let dh = wrap(end.heading - start.heading);
    let max_speed = speed(start).max(speed(end));
    use TrajectoryType::*;
    Some(if max_speed < 2.0 && dx.hypot(dy) < 3.0 {
        Stationary
    } else if dh.abs() < PI / 6.0 {
        if dy.abs() < 2.5 {
            Straight
        } else if dy < 0.0 {
            StraightRight
        } else {
            StraightLeft
        }
    } else if dy < 0.0 {
        // Right U-turns are merged into right turns.
        RightTurn
    } else if dx < 0.0 {
        LeftUTurn
    } else {
        LeftTurn
    })
}

/// Constant-velocity displacement errors of one track from the current step: (ADE over the
/// valid future steps up to `horizon_steps`, FDE at that step if valid).
pub fn constant_velocity_errors(
    track: &Track,
    current: usize,
    horizon_steps: usize,
) -> Option<(f64, Option<f64>)> {
    let c = track.states.get(current).filter(|s| s.valid)?;
    let mut sum = 0.0;
    let mut n = 0;
    let mut fde = None;
    for k in 1..=horizon_steps {
        let Some(s) = track.states.get(current + k).filter(|s| s.valid) else {
            continue;
        };
        let t = k as f64 * 0.1;
        let e = (c.center_x + c.velocity_x * t - s.center_x)
            .hypot(c.center_y + c.velocity_y * t - s.center_y);
        sum += e;
        n += 1;
        if k == horizon_steps {
            fde = Some(e);
        }
    }
    (n > 0).then(|| (sum / n as f64, fde))
}

/// The targets of a scenario.
pub fn targets(s: &Scenario) -> impl Iterator<Item = &Track> {
    s.tracks_to_predict.iter().map(|r| &s.tracks[r.track_index])
}
