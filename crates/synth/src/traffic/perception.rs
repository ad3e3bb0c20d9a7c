//! What a driver sees: lane occupancy, its leader, the stop line, busy connectors, whether it
//! may enter an intersection, crosswalks in use.

use super::*;

impl Traffic {
    pub(super) fn rebuild_occupancy(&mut self, net: &RoadNetwork) {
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
    pub(super) fn leader(&self, net: &RoadNetwork, i: usize) -> Option<(f64, f64)> {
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
    pub(super) fn to_stop_line(&self, net: &RoadNetwork, i: usize) -> Option<f64> {
        let d = &self.drivers[i];
        let next = d.next_lane()?;
        if !matches!(net.lanes[next].kind, LaneKind::Connector { .. }) {
            return None;
        }
        Some(net.lanes[d.lane()].polyline.length() - d.s - d.length / 2.0)
    }

    pub(super) fn connector_busy(&self, net: &RoadNetwork, i: usize, connector: usize) -> bool {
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
    pub(super) fn may_enter(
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
}
