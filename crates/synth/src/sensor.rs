//! The perception model: turns ground truth into WOMD-like tracks. Objects are seen only within
//! range of the self-driving car, tracks drop out for a few frames now and then, positions,
//! headings and box sizes carry noise, and every stored value is representable in the proto
//! (headings and velocities are `float` there), so a file written and read back is equal.

use crate::config::SynthConfig;
use crate::geometry::{Vec2, wrap_angle};
use crate::map::Frame;
use crate::traffic::DT;
use crate::truth::AgentTruth;
use rand::Rng;
use scene::{ObjectState, ObjectType, Track};

/// A standard normal draw (Box–Muller), so that no distribution crate is needed.
pub(crate) fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn f32_exact(v: f64) -> f64 {
    f64::from(v as f32)
}

/// True kinematics of one agent: heading and velocity per present step.
fn kinematics(a: &AgentTruth) -> Vec<Option<(Vec2, f64, Vec2)>> {
    let n = a.poses.len();
    (0..n)
        .map(|i| {
            let p = a.poses[i]?;
            let prev = i.checked_sub(1).and_then(|j| a.poses[j]);
            let next = a.poses.get(i + 1).copied().flatten();
            let vel = match (prev, next) {
                (Some(q), Some(r)) => r.pos.sub(q.pos).scale(1.0 / (2.0 * DT)),
                (None, Some(r)) => r.pos.sub(p.pos).scale(1.0 / DT),
                (Some(q), None) => p.pos.sub(q.pos).scale(1.0 / DT),
                (None, None) => Vec2::default(),
            };
            let heading = if vel.norm() > 0.5 {
                vel.angle()
            } else {
                p.heading_hint
            };
            Some((p.pos, heading, vel))
        })
        .collect()
}

/// The observed tracks, in the order of `truth`, with the indices into `truth` they came from.
/// Agents never perceived are left out.
pub(crate) fn observe(
    truth: &[AgentTruth],
    frame: &Frame,
    cfg: &SynthConfig,
    rng: &mut impl Rng,
) -> (Vec<Track>, Vec<usize>) {
    let sdc = truth.iter().find(|a| a.is_sdc);
    let mut next_id: i32 = rng.random_range(1..1500);
    let mut tracks = Vec::new();
    let mut from = Vec::new();
    for (ai, a) in truth.iter().enumerate() {
        let kin = kinematics(a);
        let type_range = match a.object_type {
            ObjectType::Pedestrian => 0.7,
            ObjectType::Cyclist => 0.85,
            _ => 1.0,
        };
        let range = cfg.sensor_range_m * type_range * rng.random_range(0.85..1.1);
        let mut visible: Vec<bool> = a
            .poses
            .iter()
            .enumerate()
            .map(|(i, p)| match (p, sdc.and_then(|s| s.poses[i])) {
                (Some(_), _) if a.is_sdc => true,
                (Some(p), Some(s)) => p.pos.dist(s.pos) <= range,
                (Some(_), None) => true,
                (None, _) => false,
            })
            .collect();
        if !a.is_sdc && rng.random_bool(cfg.validity_gap_probability) {
            let len = rng.random_range(1..=6);
            let start = rng.random_range(0..visible.len());
            for v in visible.iter_mut().skip(start).take(len) {
                *v = false;
            }
        }
        if !visible.iter().any(|v| *v) {
            continue;
        }
        let (pos_sigma, heading_sigma) = match a.object_type {
            ObjectType::Pedestrian => (cfg.position_noise_m * 2.0, cfg.heading_noise_rad * 8.0),
            ObjectType::Cyclist => (cfg.position_noise_m * 1.5, cfg.heading_noise_rad * 3.0),
            _ => (cfg.position_noise_m, cfg.heading_noise_rad),
        };
        let states = kin
            .iter()
            .zip(&visible)
            .map(|(k, &vis)| match (k, vis) {
                (Some((pos, heading, vel)), true) => {
                    let p = Vec2::new(
                        pos.x + pos_sigma * normal(rng),
                        pos.y + pos_sigma * normal(rng),
                    );
                    let length = a.length + 0.02 * a.length * normal(rng);
                    let width = a.width + 0.01 * normal(rng);
                    ObjectState {
                        center_x: p.x + frame.offset.x,
                        center_y: p.y + frame.offset.y,
                        center_z: frame.ground_z(*pos) + a.height / 2.0 + 0.02 * normal(rng),
                        length: length.max(0.2) as f32,
                        width: width.max(0.2) as f32,
                        height: a.height as f32,
                        heading: f32_exact(wrap_angle(heading + heading_sigma * normal(rng))),
                        velocity_x: f32_exact(vel.x + 0.03 * normal(rng)),
                        velocity_y: f32_exact(vel.y + 0.03 * normal(rng)),
                        valid: true,
                    }
                }
                _ => ObjectState::default(),
            })
            .collect();
        next_id += rng.random_range(1..6);
        tracks.push(Track {
            id: next_id,
            object_type: a.object_type,
            states,
            av2: None,
        });
        from.push(ai);
    }
    (tracks, from)
}
