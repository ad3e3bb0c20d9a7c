//! Fixed-time two-phase signal plan of a signalised intersection and the WOMD dynamic map
//! states it produces.

use crate::map::{Control, RoadNetwork};
use rand::Rng;
use scene::{DynamicMapState, SignalState, TrafficSignalLaneState};

const YELLOW_S: f64 = 3.0;
const ALL_RED_S: f64 = 1.5;

/// What a signal head shows an approach.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Light {
    Green,
    Yellow,
    Red,
}

/// Green times per axis and where in the cycle the scene starts.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SignalPlan {
    green: [f64; 2],
    offset: f64,
}

impl SignalPlan {
    pub fn random(rng: &mut impl Rng) -> Self {
        let green = [rng.random_range(8.0..22.0), rng.random_range(8.0..22.0)];
        let cycle = green[0] + green[1] + 2.0 * (YELLOW_S + ALL_RED_S);
        Self {
            green,
            offset: rng.random_range(0.0..cycle),
        }
    }

    fn cycle(&self) -> f64 {
        self.green[0] + self.green[1] + 2.0 * (YELLOW_S + ALL_RED_S)
    }

    /// Phase start times within the cycle: axis 0 green, then axis 1 green.
    fn axis_start(&self, axis: usize) -> f64 {
        if axis == 0 {
            0.0
        } else {
            self.green[0] + YELLOW_S + ALL_RED_S
        }
    }

    /// The light shown to the arms of `axis` at scene time `t` (seconds, may be negative during
    /// the warm-up).
    pub fn light(&self, axis: usize, t: f64) -> Light {
        let u = (t + self.offset - self.axis_start(axis)).rem_euclid(self.cycle());
        if u < self.green[axis] {
            Light::Green
        } else if u < self.green[axis] + YELLOW_S {
            Light::Yellow
        } else {
            Light::Red
        }
    }

    /// Seconds from `t` until `axis` next turns green (0 while green).
    pub fn time_to_green(&self, axis: usize, t: f64) -> f64 {
        let u = (t + self.offset - self.axis_start(axis)).rem_euclid(self.cycle());
        if u < self.green[axis] {
            0.0
        } else {
            self.cycle() - u
        }
    }
}

impl Light {
    fn womd(self) -> SignalState {
        match self {
            Light::Green => SignalState::Go,
            Light::Yellow => SignalState::Caution,
            Light::Red => SignalState::Stop,
        }
    }
}

/// One `DynamicMapState` per step: every general approach lane with its state and its stop point
/// (the end of the lane, at the stop line). Empty for all-way-stop intersections, as WOMD has
/// no signal entries where there are no signals.
pub(crate) fn dynamic_map_states(
    net: &RoadNetwork,
    plan: Option<&SignalPlan>,
    times: &[f64],
) -> Vec<DynamicMapState> {
    let Some(plan) = plan.filter(|_| net.control == Control::Signalised) else {
        return times.iter().map(|_| DynamicMapState::default()).collect();
    };
    times
        .iter()
        .map(|&t| DynamicMapState {
            lane_states: net
                .arms
                .iter()
                .flat_map(|arm| {
                    let light = plan.light(arm.axis, t);
                    arm.approach.iter().map(move |&l| (l, light))
                })
                .map(|(l, light)| {
                    let lane = &net.lanes[l];
                    let end = *lane.polyline.points.last().expect("lane has points");
                    TrafficSignalLaneState {
                        lane: lane.id,
                        state: light.womd(),
                        stop_point: net.frame.map_point(end),
                    }
                })
                .collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_never_green_together_and_all_red_separates_them() {
        let plan = SignalPlan {
            green: [10.0, 15.0],
            offset: 3.0,
        };
        let mut t = -40.0;
        while t < 60.0 {
            let a = plan.light(0, t);
            let b = plan.light(1, t);
            assert!(
                !(a != Light::Red && b != Light::Red),
                "both axes open at t={t}: {a:?} {b:?}"
            );
            if a == Light::Green {
                assert_eq!(plan.time_to_green(0, t), 0.0);
            } else {
                assert!(plan.time_to_green(0, t) > 0.0);
            }
            t += 0.1;
        }
    }
}
