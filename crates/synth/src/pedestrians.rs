//! Pedestrians: some walk the sidewalks (pausing, or standing about), others walk to a
//! crosswalk, wait at the kerb for the signal or a gap in the traffic, and cross.

use crate::config::SynthConfig;
use crate::geometry::{Polyline, Vec2};
use crate::map::{Control, RoadNetwork};
use crate::signals::{Light, SignalPlan};
use crate::traffic::DT;
use crate::truth::{AgentTruth, Pose};
use rand::Rng;
use scene::ObjectType;

const SIDEWALK_OFFSET: f64 = 2.0;
const CROSSWALK_S: f64 = 2.5;
/// Walking acceleration and deceleration, m/s².
const PED_ACCEL: f64 = 1.2;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Walking,
    Waiting,
    Crossing,
}

#[derive(Debug, Clone, Copy)]
struct Crossing {
    crosswalk: usize,
    axis: usize,
    /// Arc lengths of the near and far kerb along the path.
    kerb: f64,
    far_kerb: f64,
}

#[derive(Debug, Clone)]
struct Pedestrian {
    path: Polyline,
    s: f64,
    /// Preferred walking speed, and the speed now (people do not start or stop instantly).
    speed: f64,
    v: f64,
    /// Arc length and duration of a pause on the sidewalk.
    pause: Option<(f64, f64)>,
    paused_for: f64,
    crossing: Option<Crossing>,
    phase: Phase,
    facing: f64,
    length: f64,
    width: f64,
    height: f64,
    poses: Vec<Option<Pose>>,
}

/// All pedestrians of the scene.
pub(crate) struct Crowd {
    peds: Vec<Pedestrian>,
}

fn sidewalk(
    net: &RoadNetwork,
    arm: usize,
    side: f64,
    from: f64,
    to: f64,
    jitter: f64,
) -> Vec<Vec2> {
    let a = &net.arms[arm];
    let d = side * (a.edge + SIDEWALK_OFFSET + jitter);
    let n = ((to - from).abs() / 1.0).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| a.offset_point(from + (to - from) * k as f64 / n as f64, d))
        .collect()
}

/// Chaikin corner cutting (ends kept): people walk round corners, they do not turn on the spot.
fn round_corners(pts: &[Vec2], iterations: usize) -> Vec<Vec2> {
    let mut cur = pts.to_vec();
    for _ in 0..iterations {
        if cur.len() < 3 {
            break;
        }
        let mut next = vec![cur[0]];
        for w in cur.windows(2) {
            next.push(w[0].lerp(w[1], 0.25));
            next.push(w[0].lerp(w[1], 0.75));
        }
        next.push(*cur.last().expect("at least three points"));
        cur = next;
    }
    cur
}

impl Crowd {
    pub fn new(net: &RoadNetwork, cfg: &SynthConfig, rng: &mut impl Rng) -> Self {
        let count = rng.random_range(cfg.pedestrians.0..=cfg.pedestrians.1);
        let mut peds = Vec::with_capacity(count);
        for _ in 0..count {
            let speed = rng.random_range(1.0..1.7);
            let (length, width, height) = (
                rng.random_range(0.45..0.9),
                rng.random_range(0.45..0.9),
                rng.random_range(1.5..1.95),
            );
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let jitter = rng.random_range(-0.6..0.6);
            let ped = if !net.crosswalks.is_empty() && rng.random_bool(0.55) {
                let ci = rng.random_range(0..net.crosswalks.len());
                let arm = net.crosswalks[ci].arm;
                let a = &net.arms[arm];
                let mut pts = sidewalk(
                    net,
                    arm,
                    side,
                    rng.random_range(6.0..30.0),
                    CROSSWALK_S,
                    jitter,
                );
                let near = a.offset_point(CROSSWALK_S, side * (a.edge + 0.3));
                let far = a.offset_point(CROSSWALK_S, -side * (a.edge + 0.3));
                pts.push(near);
                pts.push(far);
                pts.extend(sidewalk(
                    net,
                    arm,
                    -side,
                    CROSSWALK_S,
                    rng.random_range(6.0..30.0),
                    jitter,
                ));
                let path = Polyline::new(round_corners(&pts, 3));
                let kerb = path.project(near).0;
                let far_kerb = path.project(far).0;
                let s = rng.random_range(0.0..far_kerb);
                let phase = if s > kerb {
                    Phase::Crossing
                } else {
                    Phase::Walking
                };
                Pedestrian {
                    path,
                    s,
                    speed,
                    v: speed,
                    pause: None,
                    paused_for: 0.0,
                    crossing: Some(Crossing {
                        crosswalk: ci,
                        axis: a.axis,
                        kerb,
                        far_kerb,
                    }),
                    phase,
                    facing: 0.0,
                    length,
                    width,
                    height,
                    poses: Vec::new(),
                }
            } else {
                let arm = rng.random_range(0..net.arms.len());
                let len = net.arms[arm].length;
                let (from, to) = if rng.random_bool(0.5) {
                    (8.0, len - 5.0)
                } else {
                    (len - 5.0, 8.0)
                };
                let path = Polyline::new(sidewalk(net, arm, side, from, to, jitter));
                let standing = rng.random_bool(0.3);
                let s = rng.random_range(0.0..path.length() * 0.8);
                let pause = rng
                    .random_bool(0.35)
                    .then(|| (s + rng.random_range(0.5..8.0), rng.random_range(1.5..5.0)));
                Pedestrian {
                    facing: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                    path,
                    s,
                    speed: if standing { 0.0 } else { speed },
                    v: if standing { 0.0 } else { speed },
                    pause,
                    paused_for: 0.0,
                    crossing: None,
                    phase: Phase::Walking,
                    length,
                    width,
                    height,
                    poses: Vec::new(),
                }
            };
            peds.push(ped);
        }
        Self { peds }
    }

    /// Which crosswalks have a pedestrian on them (or stepping onto them).
    pub fn on_crosswalks(&self, ncrosswalks: usize) -> Vec<bool> {
        let mut out = vec![false; ncrosswalks];
        for p in &self.peds {
            if let (Phase::Crossing, Some(c)) = (p.phase, p.crossing)
                && p.s < c.far_kerb + 0.5
            {
                out[c.crosswalk] = true;
            }
        }
        out
    }

    /// Advances everyone by one step; `vehicles_near[c]` says a vehicle is on or about to reach
    /// crosswalk `c`.
    pub fn step(
        &mut self,
        net: &RoadNetwork,
        plan: Option<&SignalPlan>,
        vehicles_near: &[bool],
        t: f64,
    ) {
        for p in &mut self.peds {
            let mut target = p.speed;
            if p.phase != Phase::Crossing
                && let Some(c) = p.crossing
            {
                let to_kerb = c.kerb - p.s;
                if to_kerb < 1.0 {
                    let crossing_time = (c.far_kerb - c.kerb) / p.speed.max(0.5) + 1.0;
                    let signal_ok = match (net.control, plan) {
                        (Control::Signalised, Some(plan)) => {
                            plan.light(c.axis, t) == Light::Red
                                && plan.time_to_green(c.axis, t) > crossing_time
                        }
                        _ => true,
                    };
                    p.phase = if signal_ok && !vehicles_near[c.crosswalk] {
                        Phase::Crossing
                    } else {
                        Phase::Waiting
                    };
                }
                if p.phase != Phase::Crossing {
                    // Slow down to stand at the kerb.
                    target = target.min((2.0 * PED_ACCEL * to_kerb.max(0.0)).sqrt());
                }
            }
            if let Some((at, dur)) = p.pause
                && p.s >= at
            {
                target = 0.0;
                if p.v < 0.05 {
                    p.paused_for += DT;
                    if p.paused_for >= dur {
                        p.pause = None;
                    }
                }
            }
            let dv = (target - p.v).clamp(-PED_ACCEL * DT, PED_ACCEL * DT);
            p.v = (p.v + dv).max(0.0);
            p.s = (p.s + p.v * DT).min(p.path.length());
            if let Some(c) = p.crossing
                && p.phase != Phase::Crossing
            {
                p.s = p.s.min(c.kerb);
            }
        }
    }

    pub fn record(&mut self) {
        for p in &mut self.peds {
            // Walkers face along their path even while paused; people standing about face
            // wherever they happen to.
            let pose = Pose {
                pos: p.path.point_at(p.s),
                heading_hint: if p.speed > 0.0 || p.crossing.is_some() {
                    p.path.heading_at(p.s)
                } else {
                    p.facing
                },
            };
            p.poses.push(Some(pose));
        }
    }

    pub fn into_truth(self) -> Vec<AgentTruth> {
        self.peds
            .into_iter()
            .map(|p| AgentTruth {
                driver_uid: None,
                object_type: ObjectType::Pedestrian,
                length: p.length,
                width: p.width,
                height: p.height,
                poses: p.poses,
                is_sdc: false,
                parked: false,
            })
            .collect()
    }
}
