//! What a driver does each step: IDM car following with braking for curves, stops and
//! yielding, and lane changes with gap acceptance.

use super::spawn::plan_route;
use super::*;

/// Deceleration needed to slow from `v` to `target` within `dist` metres (at once when the
/// limit already applies).
pub(super) fn brake_for(v: f64, target: f64, dist: f64) -> f64 {
    if dist <= 0.5 {
        (target - v) / 0.5
    } else {
        (target * target - v * v) / (2.0 * dist)
    }
}

impl Traffic {
    pub(super) fn decide(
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

    pub(super) fn try_lane_change(
        &mut self,
        net: &RoadNetwork,
        i: usize,
        t: f64,
        rng: &mut impl Rng,
    ) {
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
}
