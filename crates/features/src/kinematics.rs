//! Kinematic extrapolation of a target's current motion: the constant-velocity baseline and the
//! six manoeuvres of the multimodal kinematic baseline. One definition, used by training-time
//! validation (in the target frame) and by the predictors (in the world frame), so that the
//! training curve and the evaluation report compare against the same baseline.

use scene::Track;

use crate::frame::Frame;

/// Below this speed (m/s) the direction of travel is the box heading, not the velocity's.
const HEADING_FROM_VELOCITY_MIN_SPEED: f64 = 0.5;

/// A target's motion at its last valid state at or before the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentMotion {
    /// Position of that state (m).
    pub position: [f64; 2],
    /// Velocity (m/s): the recorded one when finite, else the finite difference of the last
    /// two valid positions, else zero.
    pub velocity: [f64; 2],
    /// Box heading (rad), the direction of travel of a (nearly) stationary target.
    pub heading: f64,
    /// Track steps from that state to the current step (0 when the target is valid now).
    pub lead_steps: usize,
}

/// One manoeuvre of the kinematic baseline: a constant turn rate (up to a total heading
/// change) and a constant acceleration (speed kept in `[0, start + max_speed_gain]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Manoeuvre {
    pub name: &'static str,
    /// The fixed prior probability (the mode's confidence).
    pub prior: f32,
    /// rad/s, positive to the left.
    pub yaw_rate: f64,
    /// Largest total heading change (rad) after which the turn stops.
    pub max_turn: f64,
    /// m/s².
    pub acceleration: f64,
    /// Largest speed gain (m/s) of an accelerating manoeuvre.
    pub max_speed_gain: f64,
}

const QUARTER_TURN: f64 = std::f64::consts::FRAC_PI_2;

/// The multimodal kinematic baseline's manoeuvres (priors sum to 1): keep going, turn left or
/// right (a quarter turn at 0.3 rad/s), brake (2 m/s² to a stop), accelerate (1 m/s², at most
/// 5 m/s faster) and stand still. Fixed physical values, not fitted to any data set.
pub const KINEMATIC_MANOEUVRES: [Manoeuvre; 6] = [
    Manoeuvre {
        name: "constant velocity",
        prior: 0.30,
        yaw_rate: 0.0,
        max_turn: 0.0,
        acceleration: 0.0,
        max_speed_gain: 0.0,
    },
    Manoeuvre {
        name: "turn left",
        prior: 0.12,
        yaw_rate: 0.3,
        max_turn: QUARTER_TURN,
        acceleration: 0.0,
        max_speed_gain: 0.0,
    },
    Manoeuvre {
        name: "turn right",
        prior: 0.12,
        yaw_rate: -0.3,
        max_turn: QUARTER_TURN,
        acceleration: 0.0,
        max_speed_gain: 0.0,
    },
    Manoeuvre {
        name: "brake",
        prior: 0.16,
        yaw_rate: 0.0,
        max_turn: 0.0,
        acceleration: -2.0,
        max_speed_gain: 0.0,
    },
    Manoeuvre {
        name: "accelerate",
        prior: 0.14,
        yaw_rate: 0.0,
        max_turn: 0.0,
        acceleration: 1.0,
        max_speed_gain: 5.0,
    },
    Manoeuvre {
        name: "stand still",
        prior: 0.16,
        yaw_rate: 0.0,
        max_turn: 0.0,
        acceleration: f64::NEG_INFINITY,
        max_speed_gain: 0.0,
    },
];

impl CurrentMotion {
    /// The motion of `track` at step `now` (clamped to the track), from its last valid state
    /// at or before it; `None` when it has none. `dt`: seconds per track step.
    pub fn of_track(track: &Track, now: usize, dt: f64) -> Option<Self> {
        let now = now.min(track.states.len().checked_sub(1)?);
        let mut valid = (0..=now).rev().filter(|&i| track.states[i].valid);
        let last = valid.next()?;
        let st = &track.states[last];
        let velocity = if st.velocity_x.is_finite() && st.velocity_y.is_finite() {
            [st.velocity_x, st.velocity_y]
        } else if let Some(prev) = valid.next() {
            let p = &track.states[prev];
            let span = (last - prev) as f64 * dt;
            [
                (st.center_x - p.center_x) / span,
                (st.center_y - p.center_y) / span,
            ]
        } else {
            [0.0, 0.0]
        };
        Some(Self {
            position: [st.center_x, st.center_y],
            velocity,
            heading: if st.heading.is_finite() {
                st.heading
            } else {
                0.0
            },
            lead_steps: now - last,
        })
    }

    /// The same motion expressed in `frame` (positions to target-frame coordinates,
    /// velocity and heading rotated).
    pub fn in_frame(&self, frame: &Frame) -> Self {
        let yaw = frame.yaw as f64;
        let (c, s) = (yaw.cos(), yaw.sin());
        let rotate = |v: [f64; 2]| [c * v[0] + s * v[1], -s * v[0] + c * v[1]];
        let d = [
            self.position[0] - frame.shift[0] as f64,
            self.position[1] - frame.shift[1] as f64,
        ];
        Self {
            position: rotate(d),
            velocity: rotate(self.velocity),
            heading: self.heading - yaw,
            lead_steps: self.lead_steps,
        }
    }

    /// The constant-velocity path: `horizon` positions, the first one step after the current
    /// step. -> [horizon, 2]
    pub fn constant_velocity(&self, horizon: usize, dt: f64) -> Vec<[f64; 2]> {
        let [x, y] = self.position;
        let [vx, vy] = self.velocity;
        let lead = self.lead_steps as f64;
        (0..horizon)
            .map(|i| {
                let t = (lead + i as f64 + 1.0) * dt;
                [x + vx * t, y + vy * t]
            })
            .collect()
    }

    /// The path of manoeuvre `m` from this motion. Straight constant-velocity manoeuvres are
    /// the closed form ([`Self::constant_velocity`]); the others integrate speed and heading
    /// step by step (midpoint rule). -> [horizon, 2]
    pub fn follow(&self, m: &Manoeuvre, horizon: usize, dt: f64) -> Vec<[f64; 2]> {
        if m.yaw_rate == 0.0 && m.acceleration == 0.0 {
            return self.constant_velocity(horizon, dt);
        }
        let v0 = self.velocity[0].hypot(self.velocity[1]);
        let mut heading = if v0 >= HEADING_FROM_VELOCITY_MIN_SPEED {
            self.velocity[1].atan2(self.velocity[0])
        } else {
            self.heading
        };
        let max_speed = v0 + m.max_speed_gain;
        // An infinite deceleration stops at once (standing still), not within the first step.
        let start = if m.acceleration == f64::NEG_INFINITY {
            0.0
        } else {
            v0
        };
        let (mut p, mut v, mut turned) = (self.position, start, 0.0f64);
        let mut out = Vec::with_capacity(horizon);
        for step in 0..self.lead_steps + horizon {
            let v1 = (v + m.acceleration * dt).clamp(0.0, max_speed.max(v));
            let turn = (m.yaw_rate * dt).clamp(-(m.max_turn - turned), m.max_turn - turned);
            let mid = heading + turn / 2.0;
            let ds = (v + v1) / 2.0 * dt;
            p = [p[0] + ds * mid.cos(), p[1] + ds * mid.sin()];
            (v, heading, turned) = (v1, heading + turn, turned + turn.abs());
            if step >= self.lead_steps {
                out.push(p);
            }
        }
        out
    }

    /// The six modes of the kinematic baseline: (prior, path) in [`KINEMATIC_MANOEUVRES`] order.
    pub fn kinematic_modes(&self, horizon: usize, dt: f64) -> Vec<(f32, Vec<[f64; 2]>)> {
        KINEMATIC_MANOEUVRES
            .iter()
            .map(|m| (m.prior, self.follow(m, horizon, dt)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving(vx: f64, vy: f64) -> CurrentMotion {
        CurrentMotion {
            position: [1.0, 2.0],
            velocity: [vx, vy],
            heading: 0.0,
            lead_steps: 0,
        }
    }

    #[test]
    fn constant_velocity_extends_the_current_velocity() {
        let p = moving(10.0, 5.0).constant_velocity(3, 0.1);
        assert_eq!(p, vec![[2.0, 2.5], [3.0, 3.0], [4.0, 3.5]]);
        // A state two steps old extrapolates over the gap too.
        let old = CurrentMotion {
            lead_steps: 2,
            ..moving(10.0, 0.0)
        };
        assert_eq!(old.constant_velocity(1, 0.1), vec![[4.0, 2.0]]);
    }

    #[test]
    fn priors_sum_to_one() {
        let s: f32 = KINEMATIC_MANOEUVRES.iter().map(|m| m.prior).sum();
        assert!((s - 1.0).abs() < 1e-6);
    }

    #[test]
    fn manoeuvres_do_what_their_names_say() {
        let m = moving(10.0, 0.0);
        let modes = m.kinematic_modes(80, 0.1);
        let end = |i: usize| modes[i].1[79];
        // Constant velocity: 80 m ahead.
        assert!((end(0)[0] - 81.0).abs() < 1e-9 && (end(0)[1] - 2.0).abs() < 1e-9);
        // Left ends left of the line, right ends right of it, both after a quarter turn.
        assert!(
            end(1)[1] > 20.0 && end(2)[1] < -16.0,
            "{:?} {:?}",
            end(1),
            end(2)
        );
        let last_dir = |i: usize| {
            let (a, b) = (modes[i].1[78], modes[i].1[79]);
            (b[1] - a[1]).atan2(b[0] - a[0])
        };
        assert!((last_dir(1) - QUARTER_TURN).abs() < 1e-9);
        assert!((last_dir(2) + QUARTER_TURN).abs() < 1e-9);
        // Braking at 2 m/s² from 10 m/s stops after 25 m.
        assert!((end(3)[0] - 26.0).abs() < 1e-9, "{:?}", end(3));
        // Accelerating: faster than constant velocity, at most 5 m/s more.
        assert!(end(4)[0] > end(0)[0] && end(4)[0] <= 1.0 + 8.0 * 15.0);
        // Standing still stays put.
        assert_eq!(end(5), [1.0, 2.0]);
    }

    #[test]
    fn a_stationary_target_turns_along_its_box_heading() {
        let m = CurrentMotion {
            heading: QUARTER_TURN,
            ..moving(0.0, 0.0)
        };
        // No speed, no motion, whatever the manoeuvre but accelerating.
        for (i, (_, path)) in m.kinematic_modes(10, 0.1).iter().enumerate() {
            if i != 4 {
                assert!(path.iter().all(|p| *p == [1.0, 2.0]), "mode {i}");
            }
        }
        // Accelerating from rest moves along the heading (+y).
        let acc = &m.kinematic_modes(10, 0.1)[4].1;
        assert!((acc[9][0] - 1.0).abs() < 1e-9 && acc[9][1] > 2.0);
    }

    #[test]
    fn the_target_frame_rotates_position_velocity_and_heading() {
        let frame = Frame::new([1.0, 2.0], QUARTER_TURN as f32);
        let m = moving(0.0, 3.0).in_frame(&frame);
        assert!(m.position[0].abs() < 1e-6 && m.position[1].abs() < 1e-6);
        assert!((m.velocity[0] - 3.0).abs() < 1e-6 && m.velocity[1].abs() < 1e-6);
        assert!((m.heading + QUARTER_TURN).abs() < 1e-6);
    }
}
