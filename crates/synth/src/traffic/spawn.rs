//! Who enters the scene: vehicle bodies, routes, curve speeds, the initial population, the
//! self-driving car, and inflow at the far ends of the arms.

use super::*;

pub(super) fn vehicle_body(rng: &mut impl Rng) -> (f64, f64, f64, f64) {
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

pub(super) fn plan_route(net: &RoadNetwork, start: usize, rng: &mut impl Rng) -> Vec<usize> {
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

pub(super) fn curve_speed_profile(net: &RoadNetwork, lane: usize) -> Vec<f64> {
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
    pub(super) fn make_driver(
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

    pub(super) fn inflow(&mut self, net: &RoadNetwork, cfg: &SynthConfig, rng: &mut impl Rng) {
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
}
