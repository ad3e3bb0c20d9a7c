//! Vehicles and cyclists on the lane graph: IDM car following, turn choices, signals, all-way
//! stops with first-come-first-served priority, yielding (left turns to oncoming traffic,
//! everyone to pedestrians on crosswalks), lane changes with gap acceptance, pulling over to
//! park, inflow at the far ends of the arms.

mod decisions;
mod perception;
mod spawn;

use spawn::curve_speed_profile;

use crate::config::SynthConfig;
use crate::geometry::{Vec2, wrap_angle};
use crate::map::{Control, LaneKind, Movement, RoadNetwork};
use crate::signals::{Light, SignalPlan};
use crate::truth::{AgentTruth, Pose};
use rand::Rng;
use rand::seq::SliceRandom;
use scene::ObjectType;

/// Simulation step (the WOMD track rate).
pub(crate) const DT: f64 = 0.1;
const LOOKAHEAD_M: f64 = 80.0;
const HARD_BRAKE: f64 = 6.0;
const LATERAL_ACCEL: f64 = 2.2;
const BUMP_SPEED: f64 = 3.5;

#[derive(Debug, Clone, Copy, PartialEq)]
enum StopSignState {
    Approaching,
    Stopped { since: f64 },
}

#[derive(Debug, Clone, Copy)]
struct LaneChange {
    from: usize,
    start: f64,
    duration: f64,
}

#[derive(Debug, Clone, Copy)]
struct PullOver {
    stop_s: f64,
    offset: f64,
}

/// One vehicle or cyclist.
#[derive(Debug, Clone)]
struct Driver {
    /// Spawn serial number, stable across re-runs of the same scene.
    uid: usize,
    object_type: ObjectType,
    length: f64,
    width: f64,
    height: f64,
    idm: Idm,
    route: Vec<usize>,
    k: usize,
    s: f64,
    v: f64,
    gone: bool,
    change: Option<LaneChange>,
    planned_change: Option<(f64, usize)>,
    pull_over: Option<PullOver>,
    lateral: f64,
    stop_sign: StopSignState,
    committed: bool,
    poses: Vec<Option<Pose>>,
}

impl Driver {
    fn lane(&self) -> usize {
        self.route[self.k]
    }

    fn next_lane(&self) -> Option<usize> {
        self.route.get(self.k + 1).copied()
    }
}

/// Intelligent Driver Model parameters of one driver.
#[derive(Debug, Clone, Copy)]
struct Idm {
    desired_speed: f64,
    max_accel: f64,
    comfort_decel: f64,
    headway_s: f64,
    min_gap: f64,
}

impl Idm {
    /// IDM acceleration towards the free speed, behind an obstacle `gap` metres ahead (bumper to
    /// bumper) moving at `lead_speed`.
    fn accel(&self, v: f64, v0: f64, obstacle: Option<(f64, f64)>) -> f64 {
        let free = 1.0 - (v / v0.max(0.1)).powi(4);
        let interaction = match obstacle {
            Some((gap, lead)) => {
                let dv = v - lead;
                let s_star = self.min_gap
                    + (v * self.headway_s
                        + v * dv / (2.0 * (self.max_accel * self.comfort_decel).sqrt()))
                    .max(0.0);
                (s_star / gap.max(0.1)).powi(2)
            }
            None => 0.0,
        };
        self.max_accel * (free - interaction)
    }
}

/// Everything on the lanes.
pub(crate) struct Traffic {
    drivers: Vec<Driver>,
    /// Per lane: speed limits from curvature sampled every 2 m.
    curve_speed: Vec<Vec<f64>>,
    /// Per lane: the agents on it (index, arc length), rebuilt each step.
    occupancy: Vec<Vec<(usize, f64)>>,
    lane_change_probability: f64,
    inflow_per_step: f64,
    next_uid: usize,
    /// The driver who is the self-driving car, once chosen.
    sdc: Option<usize>,
    /// Spawn serials that are never created (they collided in an earlier run).
    banned: Vec<usize>,
}

impl Traffic {
    pub fn new(net: &RoadNetwork, cfg: &SynthConfig, banned: &[usize]) -> Self {
        Self {
            next_uid: 0,
            sdc: None,
            banned: banned.to_vec(),
            drivers: Vec::new(),
            curve_speed: (0..net.lanes.len())
                .map(|l| curve_speed_profile(net, l))
                .collect(),
            occupancy: vec![Vec::new(); net.lanes.len()],
            lane_change_probability: cfg.lane_change_probability,
            inflow_per_step: cfg.vehicle_inflow_per_lane_per_min / 60.0 * DT,
        }
    }

    /// Adds a driver under the next spawn serial, unless that serial is banned.
    fn add(&mut self, mut d: Driver) {
        d.uid = self.next_uid;
        self.next_uid += 1;
        if !self.banned.contains(&d.uid) {
            self.drivers.push(d);
        }
    }

    /// Where driver `i` is now.
    fn pose(&self, net: &RoadNetwork, i: usize, t: f64) -> Pose {
        let d = &self.drivers[i];
        let lane = &net.lanes[d.lane()];
        let mut p = lane.polyline.point_at(d.s);
        let mut h = lane.polyline.heading_at(d.s);
        if let Some(c) = d.change {
            let from = &net.lanes[c.from].polyline;
            let (idx, f) = lane.polyline.locate(d.s);
            let q = if idx + 1 < from.points.len() {
                from.at_index(idx, f)
            } else {
                from.point_at(d.s)
            };
            let w = smoothstep((t - c.start) / c.duration);
            p = q.lerp(p, w);
        }
        if d.lateral != 0.0 {
            p = p.sub(Vec2::from_angle(h).left().scale(d.lateral));
            h = lane.polyline.heading_at(d.s);
        }
        Pose {
            pos: p,
            heading_hint: h,
        }
    }

    /// Advances all drivers by one step. `peds_on_crosswalk[c]` says that a pedestrian is
    /// crossing crosswalk `c`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        net: &RoadNetwork,
        cfg: &SynthConfig,
        plan: Option<&SignalPlan>,
        peds_on_crosswalk: &[bool],
        t: f64,
        rng: &mut impl Rng,
    ) {
        self.rebuild_occupancy(net);
        let n = self.drivers.len();
        let accel: Vec<f64> = (0..n)
            .map(|i| {
                if self.drivers[i].gone {
                    0.0
                } else {
                    self.decide(net, plan, peds_on_crosswalk, i, t, rng)
                }
            })
            .collect();
        for (d, &a) in self.drivers.iter_mut().zip(&accel) {
            if d.gone {
                continue;
            }
            let v_new = (d.v + a * DT).max(0.0);
            d.s += (d.v + v_new) / 2.0 * DT;
            d.v = v_new;
            if let Some(p) = d.pull_over {
                let start = p.stop_s - 22.0;
                d.lateral = p.offset * smoothstep((d.s - start) / 20.0);
            }
            if let Some(c) = d.change
                && t - c.start >= c.duration
            {
                d.change = None;
            }
            while d.s > net.lanes[d.lane()].polyline.length() {
                if d.k + 1 >= d.route.len() {
                    d.gone = true;
                    break;
                }
                d.s -= net.lanes[d.lane()].polyline.length();
                d.k += 1;
                d.change = None;
                d.committed = false;
                d.stop_sign = StopSignState::Approaching;
            }
        }
        self.inflow(net, cfg, rng);
    }

    /// Records every driver's pose for the current step (`None` when not on the map).
    pub fn record(&mut self, net: &RoadNetwork, t: f64, step: usize) {
        for i in 0..self.drivers.len() {
            let pose = if self.drivers[i].gone {
                None
            } else {
                Some(self.pose(net, i, t))
            };
            let d = &mut self.drivers[i];
            // Agents that appeared during the scene have no poses for the earlier steps.
            while d.poses.len() < step {
                d.poses.push(None);
            }
            d.poses.push(pose);
        }
    }

    /// The ground truth of all drivers that were on the map during the recorded steps.
    pub fn into_truth(self, sdc: Option<usize>, steps: usize) -> Vec<AgentTruth> {
        self.drivers
            .into_iter()
            .enumerate()
            .filter(|(_, d)| d.poses.iter().any(Option::is_some))
            .map(|(i, mut d)| {
                d.poses.resize(steps, None);
                AgentTruth {
                    driver_uid: Some(d.uid),
                    object_type: d.object_type,
                    length: d.length,
                    width: d.width,
                    height: d.height,
                    poses: d.poses,
                    is_sdc: Some(i) == sdc,
                    parked: false,
                }
            })
            .collect()
    }
}

/// Poisson draw by inversion (small means only).
pub(crate) fn poisson(mean: f64, rng: &mut impl Rng) -> usize {
    let limit = (-mean).exp();
    let mut k = 0;
    let mut p: f64 = rng.random();
    while p > limit && k < 200 {
        k += 1;
        p *= rng.random::<f64>();
    }
    k
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
