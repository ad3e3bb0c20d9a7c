//! Vehicles and cyclists on the lane graph: IDM car following, turn choices, signals, all-way
//! stops with first-come-first-served priority, yielding (left turns to oncoming traffic,
//! everyone to pedestrians on crosswalks), lane changes with gap acceptance, pulling over to
//! park, inflow at the far ends of the arms.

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

fn vehicle_body(rng: &mut impl Rng) -> (f64, f64, f64, f64) {
    let r: f64 = rng.random();
    // (length, width, height, acceleration scale): cars, vans/SUVs, trucks and buses.
    if r < 0.78 {
        (
            rng.random_range(4.2..5.0),
            rng.random_range(1.8..2.05),
            rng.random_range(1.45..1.8),
            1.0,
        )
    } else if r < 0.95 {
        (
            rng.random_range(4.8..5.8),
            rng.random_range(2.0..2.25),
            rng.random_range(1.8..2.4),
            0.85,
        )
    } else {
        (
            rng.random_range(8.0..12.0),
            rng.random_range(2.4..2.6),
            rng.random_range(3.0..3.6),
            0.6,
        )
    }
}

fn plan_route(net: &RoadNetwork, start: usize, rng: &mut impl Rng) -> Vec<usize> {
    let mut route = vec![start];
    loop {
        let last = *route.last().expect("route starts with a lane");
        let succ = &net.lanes[last].successors;
        if succ.is_empty() || route.len() > 4 {
            return route;
        }
        let weight = |l: usize| match net.lanes[l].kind {
            LaneKind::Connector { turn, .. } => match turn {
                Movement::Straight => 0.45,
                Movement::Left => 0.3,
                Movement::Right => 0.3,
                Movement::UTurn => 0.12,
            },
            _ => 1.0,
        };
        let total: f64 = succ.iter().map(|&l| weight(l)).sum();
        let mut pick = rng.random_range(0.0..total);
        let mut chosen = succ[0];
        for &l in succ {
            pick -= weight(l);
            if pick <= 0.0 {
                chosen = l;
                break;
            }
        }
        route.push(chosen);
    }
}

fn curve_speed_profile(net: &RoadNetwork, lane: usize) -> Vec<f64> {
    let p = &net.lanes[lane].polyline;
    let n = (p.length() / 2.0).ceil() as usize + 1;
    (0..n)
        .map(|i| {
            let s = i as f64 * 2.0;
            let dh = wrap_angle(p.heading_at(s + 2.0) - p.heading_at(s - 2.0)).abs();
            let kappa = dh / 4.0;
            if kappa < 1e-4 {
                40.0
            } else {
                (LATERAL_ACCEL / kappa).sqrt().min(40.0)
            }
        })
        .collect()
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

    fn make_driver(
        net: &RoadNetwork,
        lane: usize,
        s: f64,
        cyclist: bool,
        pull_over_probability: f64,
        lane_change_probability: f64,
        rng: &mut impl Rng,
    ) -> Driver {
        let (length, width, height, scale) = if cyclist {
            (
                rng.random_range(1.6..1.95),
                rng.random_range(0.55..0.8),
                rng.random_range(1.6..1.9),
                1.0,
            )
        } else {
            vehicle_body(rng)
        };
        let limit = net.lanes[lane].speed_limit;
        let idm = if cyclist {
            Idm {
                desired_speed: rng.random_range(3.5..6.5),
                max_accel: rng.random_range(0.8..1.4),
                comfort_decel: 1.5,
                headway_s: 1.0,
                min_gap: 1.5,
            }
        } else {
            Idm {
                desired_speed: limit * rng.random_range(0.85..1.15),
                max_accel: rng.random_range(1.2..2.4) * scale,
                comfort_decel: rng.random_range(1.8..2.6),
                headway_s: rng.random_range(1.0..1.8),
                min_gap: 2.0,
            }
        };
        let route = plan_route(net, lane, rng);
        let mut pull_over = None;
        let mut planned_change = None;
        if !cyclist {
            if let LaneKind::Exit { arm } = net.lanes[lane].kind {
                let len = net.lanes[lane].polyline.length();
                if net.arms[arm].parking
                    && net.lanes[lane].right.is_none()
                    && s + 25.0 < len - 20.0
                    && rng.random_bool(pull_over_probability * 4.0)
                {
                    pull_over = Some(PullOver {
                        stop_s: rng.random_range((s + 25.0).max(20.0)..len - 15.0),
                        offset: net.arms[arm].lane_width / 2.0 + 1.2,
                    });
                }
            }
            let l = &net.lanes[lane];
            let neighbours: Vec<usize> = l.left.iter().chain(l.right.iter()).copied().collect();
            if pull_over.is_none()
                && !neighbours.is_empty()
                && rng.random_bool(lane_change_probability)
            {
                let len = l.polyline.length();
                let latest = len - 40.0;
                if latest > s + 5.0 {
                    let target = neighbours[rng.random_range(0..neighbours.len())];
                    planned_change = Some((rng.random_range(s + 2.0..latest), target));
                }
            }
        }
        Driver {
            uid: 0,
            object_type: if cyclist {
                ObjectType::Cyclist
            } else {
                ObjectType::Vehicle
            },
            length,
            width,
            height,
            idm,
            route,
            k: 0,
            s,
            v: 0.0,
            gone: false,
            change: None,
            planned_change,
            pull_over,
            lateral: 0.0,
            stop_sign: StopSignState::Approaching,
            committed: false,
            poses: Vec::new(),
        }
    }

    /// Places the initial traffic on approach and exit lanes, spaced so that nobody overlaps
    /// and everyone can still stop for the stop line.
    pub fn populate(
        &mut self,
        net: &RoadNetwork,
        cfg: &SynthConfig,
        cyclists: usize,
        rng: &mut impl Rng,
    ) {
        for lane in 0..net.lanes.len() {
            let l = &net.lanes[lane];
            if l.bike || matches!(l.kind, LaneKind::Connector { .. }) {
                continue;
            }
            let len = l.polyline.length();
            let expected = cfg.vehicle_density_per_km * len / 1000.0;
            let count = poisson(expected, rng);
            let mut taken: Vec<f64> = Vec::new();
            for _ in 0..count {
                let s = rng.random_range(0.0..(len - 8.0).max(1.0));
                if taken.iter().any(|&t| (t - s).abs() < 16.0) {
                    continue;
                }
                taken.push(s);
                let mut d = Self::make_driver(
                    net,
                    lane,
                    s,
                    false,
                    cfg.pull_over_probability,
                    self.lane_change_probability,
                    rng,
                );
                d.v = d.idm.desired_speed * rng.random_range(0.5..1.0);
                self.add(d);
            }
        }
        let bike_lanes: Vec<usize> = (0..net.lanes.len())
            .filter(|&l| {
                net.lanes[l].bike && !matches!(net.lanes[l].kind, LaneKind::Connector { .. })
            })
            .collect();
        if !bike_lanes.is_empty() {
            for _ in 0..cyclists {
                let lane = bike_lanes[rng.random_range(0..bike_lanes.len())];
                let len = net.lanes[lane].polyline.length();
                let s = rng.random_range(0.0..(len - 5.0).max(1.0));
                let clash = self
                    .drivers
                    .iter()
                    .any(|d| d.route[0] == lane && (d.s - s).abs() < 8.0);
                if clash {
                    continue;
                }
                let mut d = Self::make_driver(net, lane, s, true, 0.0, 0.0, rng);
                d.v = d.idm.desired_speed * rng.random_range(0.6..1.0);
                self.add(d);
            }
        }
        // Everybody must be able to stop comfortably before the stop line at the start.
        for d in &mut self.drivers {
            if matches!(net.lanes[d.lane()].kind, LaneKind::Approach { .. }) {
                let dist = (net.lanes[d.lane()].polyline.length() - d.s - d.length / 2.0).max(0.0);
                d.v = d.v.min((2.0 * 1.5 * dist).sqrt());
            }
        }
        self.drivers.sort_by(|a, b| {
            (a.route[0], a.s)
                .partial_cmp(&(b.route[0], b.s))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        // Remove the second of any initial pair closer than a safe following distance.
        let keep: Vec<bool> = (0..self.drivers.len())
            .map(|i| {
                i == 0 || {
                    let (a, b) = (&self.drivers[i - 1], &self.drivers[i]);
                    a.route[0] != b.route[0]
                        || (b.s - a.s) >= (a.length + b.length) / 2.0 + 4.0 + a.v
                }
            })
            .collect();
        let mut it = keep.iter();
        self.drivers
            .retain(|_| *it.next().expect("one flag per driver"));
    }

    /// Drivers who could be the self-driving car: a car on an approach lane with enough road
    /// ahead to stay on the map for the whole scene.
    pub fn sdc_candidate(&self, net: &RoadNetwork, horizon_s: f64) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, d) in self.drivers.iter().enumerate() {
            if d.gone
                || d.object_type != ObjectType::Vehicle
                || d.length > 6.0
                || d.pull_over.is_some()
            {
                continue;
            }
            if !matches!(net.lanes[d.lane()].kind, LaneKind::Approach { .. }) {
                continue;
            }
            let remaining: f64 = d.route[d.k..]
                .iter()
                .map(|&l| net.lanes[l].polyline.length())
                .sum::<f64>()
                - d.s;
            // Prefer a car that stays on the map for the whole scene, about 40 m from the stop
            // line; one that would run out of road is a fallback (it stops at the map's end).
            let runs_out = remaining < d.idm.desired_speed * horizon_s + 15.0;
            let to_stop = net.lanes[d.lane()].polyline.length() - d.s;
            let score = (to_stop - 40.0).abs() + if runs_out { 1000.0 - remaining } else { 0.0 };
            if best.is_none_or(|(_, b)| score < b) {
                best = Some((i, score));
            }
        }
        best.map(|(i, _)| i)
    }

    /// Adds a car on a free stretch of an approach lane, for scenes that have no car that could
    /// be the self-driving car; `None` if every approach is full.
    pub fn spawn_sdc(&mut self, net: &RoadNetwork, rng: &mut impl Rng) -> Option<usize> {
        let mut approaches: Vec<usize> = net
            .arms
            .iter()
            .flat_map(|a| a.approach.iter().copied())
            .collect();
        approaches.shuffle(rng);
        for lane in approaches {
            let len = net.lanes[lane].polyline.length();
            let mut s = (len - 60.0).max(0.0);
            loop {
                let free = self.drivers.iter().all(|d| {
                    d.gone
                        || (d.lane() != lane && d.change.is_none_or(|c| c.from != lane))
                        || (d.s - s).abs() > 25.0
                });
                if free {
                    let mut d = Self::make_driver(net, lane, s, false, 0.0, 0.0, rng);
                    let to_stop = (len - s - d.length / 2.0).max(0.0);
                    d.v = d.idm.desired_speed.min((2.0 * 1.5 * to_stop).sqrt()) * 0.8;
                    let before = self.drivers.len();
                    self.add(d);
                    return (self.drivers.len() > before).then_some(before);
                }
                if s < 10.0 {
                    break;
                }
                s -= 10.0;
            }
        }
        None
    }

    /// Makes driver `i` the self-driving car: it drives plainly (no lane change, no parking) and
    /// stops before the end of the map rather than leaving it, so that it is valid throughout.
    pub fn make_sdc(&mut self, i: usize) {
        self.drivers[i].planned_change = None;
        self.drivers[i].pull_over = None;
        self.sdc = Some(i);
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

    fn rebuild_occupancy(&mut self, net: &RoadNetwork) {
        for o in &mut self.occupancy {
            o.clear();
        }
        for (i, d) in self.drivers.iter().enumerate() {
            if d.gone || d.lateral > 1.8 {
                continue;
            }
            self.occupancy[d.lane()].push((i, d.s));
            if let Some(c) = d.change {
                let lane = &net.lanes[d.lane()].polyline;
                let (idx, f) = lane.locate(d.s);
                let from = &net.lanes[c.from].polyline;
                let s_from = if idx + 1 < from.points.len() {
                    from.s_at_index(idx, f)
                } else {
                    d.s
                };
                self.occupancy[c.from].push((i, s_from));
            }
        }
    }

    /// Nearest agent ahead along driver `i`'s route: (bumper gap, its speed).
    fn leader(&self, net: &RoadNetwork, i: usize) -> Option<(f64, f64)> {
        let me = &self.drivers[i];
        let mut offset = -me.s;
        let mut best: Option<(f64, f64)> = None;
        for &lane in &me.route[me.k..] {
            let mut candidates: Vec<(usize, f64)> = self.occupancy[lane].clone();
            // Connectors leaving the same lane overlap at first: treat their first metres as
            // one lane so that a car turning behind a car going straight keeps its distance.
            if let LaneKind::Connector { from, .. } = net.lanes[lane].kind {
                for &sib in &net.lanes[from].successors {
                    if sib != lane {
                        candidates.extend(self.occupancy[sib].iter().filter(|(_, s)| *s < 15.0));
                    }
                }
            }
            for (j, sj) in candidates {
                if j == i {
                    continue;
                }
                let dist = offset + sj;
                if dist <= 0.0 {
                    continue;
                }
                let other = &self.drivers[j];
                let gap = dist - (me.length + other.length) / 2.0;
                if best.is_none_or(|(g, _)| gap < g) {
                    best = Some((gap, other.v));
                }
            }
            offset += net.lanes[lane].polyline.length();
            if offset > LOOKAHEAD_M || best.is_some() {
                break;
            }
        }
        best
    }

    /// Distance from the front of driver `i` to the stop line at the end of its approach lane.
    fn to_stop_line(&self, net: &RoadNetwork, i: usize) -> Option<f64> {
        let d = &self.drivers[i];
        let next = d.next_lane()?;
        if !matches!(net.lanes[next].kind, LaneKind::Connector { .. }) {
            return None;
        }
        Some(net.lanes[d.lane()].polyline.length() - d.s - d.length / 2.0)
    }

    fn connector_busy(&self, net: &RoadNetwork, i: usize, connector: usize) -> bool {
        net.lanes[connector].conflicts.iter().any(|&c| {
            self.occupancy[c].iter().any(|&(j, _)| j != i)
                || self
                    .drivers
                    .iter()
                    .enumerate()
                    .any(|(j, d)| j != i && !d.gone && d.committed && d.next_lane() == Some(c))
        })
    }

    /// May driver `i` enter the intersection now?
    fn may_enter(
        &self,
        net: &RoadNetwork,
        plan: Option<&SignalPlan>,
        i: usize,
        t: f64,
        to_stop: f64,
    ) -> bool {
        let d = &self.drivers[i];
        let Some(connector) = d.next_lane() else {
            return true;
        };
        let LaneKind::Approach { arm } = net.lanes[d.lane()].kind else {
            return true;
        };
        let turn = match net.lanes[connector].kind {
            LaneKind::Connector { turn, .. } => turn,
            _ => Movement::Straight,
        };
        match (net.control, plan) {
            (Control::Signalised, Some(plan)) => {
                match plan.light(net.arms[arm].axis, t) {
                    Light::Red => return false,
                    Light::Yellow => {
                        // Go on only when stopping would need more than firm braking.
                        if to_stop > d.v * d.v / (2.0 * 3.5) {
                            return false;
                        }
                    }
                    Light::Green => {}
                }
                if self.connector_busy(net, i, connector) {
                    return false;
                }
                if matches!(turn, Movement::Left | Movement::UTurn) {
                    // Permissive left: wait for a gap in the oncoming traffic.
                    let conflicts = &net.lanes[connector].conflicts;
                    for (j, o) in self.drivers.iter().enumerate() {
                        if j == i || o.gone || o.v < 1.0 {
                            continue;
                        }
                        let Some(oc) = o.next_lane() else { continue };
                        if !conflicts.contains(&oc) {
                            continue;
                        }
                        let LaneKind::Approach { arm: oa } = net.lanes[o.lane()].kind else {
                            continue;
                        };
                        if plan.light(net.arms[oa].axis, t) == Light::Red {
                            continue;
                        }
                        let dist = net.lanes[o.lane()].polyline.length() - o.s;
                        if dist / o.v < 5.0 {
                            return false;
                        }
                    }
                }
                true
            }
            _ => {
                let StopSignState::Stopped { since } = d.stop_sign else {
                    return false;
                };
                if t - since < 1.0 || self.connector_busy(net, i, connector) {
                    return false;
                }
                // First come, first served among those waiting at conflicting approaches.
                let conflicts = &net.lanes[connector].conflicts;
                !self.drivers.iter().enumerate().any(|(j, o)| {
                    j != i
                        && !o.gone
                        && !o.committed
                        && matches!(o.stop_sign, StopSignState::Stopped { since: s2 } if s2 < since)
                        && o.next_lane().is_some_and(|c| conflicts.contains(&c))
                })
            }
        }
    }

    /// Which crosswalks have a vehicle on them or one too close to stop before them.
    pub fn crosswalks_unsafe(&self, net: &RoadNetwork) -> Vec<bool> {
        let mut busy = vec![false; net.crosswalks.len()];
        for d in self.drivers.iter().filter(|d| !d.gone) {
            let mut offset = -d.s;
            for &lane in d.route[d.k..].iter().take(2) {
                for &(ci, a, b) in &net.lanes[lane].crosswalks {
                    let front_to_start = offset + a - d.length / 2.0;
                    let rear_to_end = offset + b + d.length / 2.0;
                    let inside = front_to_start < 0.0 && rear_to_end > 0.0;
                    let close = front_to_start >= 0.0
                        && d.v > 0.5
                        && front_to_start < d.v * d.v / (2.0 * 2.5) + 4.0;
                    if inside || close {
                        busy[ci] = true;
                    }
                }
                offset += net.lanes[lane].polyline.length();
            }
        }
        busy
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

    fn decide(
        &mut self,
        net: &RoadNetwork,
        plan: Option<&SignalPlan>,
        peds_on_crosswalk: &[bool],
        i: usize,
        t: f64,
        rng: &mut impl Rng,
    ) -> f64 {
        self.try_lane_change(net, i, t, rng);
        let d = &self.drivers[i];
        let idm = d.idm;
        let v = d.v;
        let mut v0 = idm.desired_speed.min(net.lanes[d.lane()].speed_limit * 1.2);
        if d.object_type == ObjectType::Cyclist {
            v0 = idm.desired_speed;
        }
        let mut obstacles: Vec<(f64, f64)> = Vec::new();
        if let Some(l) = self.leader(net, i) {
            obstacles.push(l);
        }
        // Intersection entry.
        if let Some(to_stop) = self.to_stop_line(net, i)
            && !d.committed
            && to_stop < LOOKAHEAD_M
        {
            if net.control == Control::AllWayStop
                && d.stop_sign == StopSignState::Approaching
                && d.v < 0.3
                && to_stop < 3.0
            {
                self.drivers[i].stop_sign = StopSignState::Stopped { since: t };
            }
            let decision_range = v * v / (2.0 * idm.comfort_decel) + 12.0;
            let go = to_stop < decision_range && self.may_enter(net, plan, i, t, to_stop);
            if go {
                // Reserve the intersection only when about to enter it, so that a car still
                // far away keeps watching the signal; going on at yellow is final.
                let yellow = match (net.control, plan, net.lanes[self.drivers[i].lane()].kind) {
                    (Control::Signalised, Some(p), LaneKind::Approach { arm }) => {
                        p.light(net.arms[arm].axis, t) == Light::Yellow
                    }
                    _ => false,
                };
                if yellow || to_stop < 2.0 + v * 0.6 {
                    self.drivers[i].committed = true;
                }
            } else if to_stop > -0.5 {
                obstacles.push((to_stop + idm.min_gap - 0.3, 0.0));
            }
        }
        let d = &self.drivers[i];
        // Pedestrians on crosswalks ahead, bumps and curves.
        let mut offset = -d.s;
        let mut a_limit = f64::INFINITY;
        for &lane in &d.route[d.k..] {
            let l = &net.lanes[lane];
            for &(ci, a, _) in &l.crosswalks {
                let front_to = offset + a - d.length / 2.0;
                if peds_on_crosswalk[ci] && front_to > -0.3 && front_to > v * v / (2.0 * HARD_BRAKE)
                {
                    obstacles.push((front_to - 1.0 + idm.min_gap, 0.0));
                }
            }
            for &(a, b) in &l.bumps {
                let dist = offset + a - d.length / 2.0;
                let past = offset + b + d.length / 2.0;
                if past > 0.0 && v > BUMP_SPEED {
                    a_limit = a_limit.min(brake_for(v, BUMP_SPEED, dist));
                }
            }
            // Only the samples from just behind the car to 50 m ahead matter.
            let prof = &self.curve_speed[lane];
            let first = ((-offset - d.length) / 2.0).floor().max(0.0) as usize;
            let last = (((50.0 - offset + d.length / 2.0) / 2.0).ceil().max(0.0) as usize + 1)
                .min(prof.len());
            for (k, &vl) in prof.iter().enumerate().take(last).skip(first) {
                let dist = offset + k as f64 * 2.0 - d.length / 2.0;
                if dist < -d.length || dist > 50.0 || vl >= v {
                    continue;
                }
                a_limit = a_limit.min(brake_for(v, vl, dist));
            }
            if self.sdc == Some(i) && Some(&lane) == d.route.last() {
                obstacles.push((
                    offset + l.polyline.length() - d.length / 2.0 - 3.0 + idm.min_gap,
                    0.0,
                ));
            }
            if let Some(p) = d.pull_over
                && lane == d.lane()
            {
                obstacles.push((p.stop_s - d.s + idm.min_gap, 0.0));
            }
            offset += l.polyline.length();
            if offset > LOOKAHEAD_M {
                break;
            }
        }
        let nearest = obstacles.iter().copied().min_by(|a, b| {
            let ia = idm.accel(v, v0, Some(*a));
            let ib = idm.accel(v, v0, Some(*b));
            ia.total_cmp(&ib)
        });
        let a = idm.accel(v, v0, nearest).min(a_limit);
        a.clamp(-HARD_BRAKE, idm.max_accel)
    }

    fn try_lane_change(&mut self, net: &RoadNetwork, i: usize, t: f64, rng: &mut impl Rng) {
        let d = &self.drivers[i];
        let Some((at, target)) = d.planned_change else {
            return;
        };
        if d.change.is_some() || d.s < at {
            return;
        }
        let lane = d.lane();
        let len = net.lanes[lane].polyline.length();
        if d.s > len - 30.0
            || net.lanes[lane].left != Some(target) && net.lanes[lane].right != Some(target)
        {
            self.drivers[i].planned_change = None;
            return;
        }
        let duration = 4.0;
        if d.s + d.v * duration > len - 12.0 {
            self.drivers[i].planned_change = None;
            return;
        }
        let (idx, f) = net.lanes[lane].polyline.locate(d.s);
        let s_target = net.lanes[target].polyline.s_at_index(idx, f);
        let safe = self.occupancy[target].iter().all(|&(j, sj)| {
            let o = &self.drivers[j];
            let half = (o.length + d.length) / 2.0;
            if sj >= s_target {
                sj - s_target - half > (d.v * 1.0).max(6.0) + (d.v - o.v).max(0.0) * 2.0
            } else {
                s_target - sj - half > (o.v * 1.2).max(6.0) + (o.v - d.v).max(0.0) * 2.0
            }
        });
        if !safe {
            return;
        }
        let new_route = plan_route(net, target, rng);
        let d = &mut self.drivers[i];
        d.planned_change = None;
        d.change = Some(LaneChange {
            from: lane,
            start: t,
            duration,
        });
        let mut route = d.route[..d.k].to_vec();
        route.extend(new_route);
        d.route = route;
        d.s = s_target;
    }

    fn inflow(&mut self, net: &RoadNetwork, cfg: &SynthConfig, rng: &mut impl Rng) {
        for arm in &net.arms {
            for (k, &lane) in arm
                .approach
                .iter()
                .chain(arm.bike_approach.iter())
                .enumerate()
            {
                let bike = k >= arm.approach.len();
                let rate = if bike {
                    self.inflow_per_step * 0.2
                } else {
                    self.inflow_per_step
                };
                if !rng.random_bool(rate.min(1.0)) {
                    continue;
                }
                let first = self
                    .drivers
                    .iter()
                    .filter(|d| {
                        !d.gone && (d.lane() == lane || d.change.is_some_and(|c| c.from == lane))
                    })
                    .map(|d| (d.s - d.length / 2.0, d.v))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                let mut d = Self::make_driver(
                    net,
                    lane,
                    0.0,
                    bike,
                    cfg.pull_over_probability,
                    self.lane_change_probability,
                    rng,
                );
                let v = d.idm.desired_speed * 0.9;
                if let Some((rear, lead_v)) = first {
                    let gap = rear - d.length / 2.0;
                    if gap < 10.0 + v * 1.5 + (v - lead_v).max(0.0) * 3.0 {
                        continue;
                    }
                }
                d.v = v;
                self.add(d);
            }
        }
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

/// Deceleration needed to slow from `v` to `target` within `dist` metres (at once when the
/// limit already applies).
fn brake_for(v: f64, target: f64, dist: f64) -> f64 {
    if dist <= 0.5 {
        (target - v) / 0.5
    } else {
        (target * target - v * v) / (2.0 * dist)
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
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
