//! Choosing the tracks to predict and the objects of interest, the way WOMD does: targets are
//! valid now and over (nearly) the whole future, favour motion a constant-velocity guess gets
//! wrong (turns, stops, starts, yielding), and carry a difficulty level; the objects of
//! interest are a pair whose futures come close.

use crate::geometry::{Vec2, wrap_angle};
use crate::truth::AgentTruth;
use rand::Rng;
use rand::seq::SliceRandom;
use scene::{Difficulty, ObjectType, RequiredPrediction, Track};

/// How far a constant-velocity extrapolation from the current step ends from the truth at the
/// last step, and how much the heading turns, from the observed track.
struct Motion {
    cv_error: f64,
    turn: f64,
    speed_change: f64,
}

fn motion(track: &Track, current: usize) -> Option<Motion> {
    let last = track.states.len() - 1;
    let (c, e) = (track.states[current], track.states[last]);
    if !c.valid || !e.valid {
        return None;
    }
    let future_valid = track.states[current + 1..]
        .iter()
        .filter(|s| s.valid)
        .count();
    if future_valid * 10 < (last - current) * 9 {
        return None;
    }
    let horizon = (last - current) as f64 * 0.1;
    let pred = Vec2::new(
        c.center_x + c.velocity_x * horizon,
        c.center_y + c.velocity_y * horizon,
    );
    let cv_error = pred.dist(Vec2::new(e.center_x, e.center_y));
    let (vc, ve) = (
        c.velocity_x.hypot(c.velocity_y),
        e.velocity_x.hypot(e.velocity_y),
    );
    let turn = if vc.max(ve) > 1.0 {
        wrap_angle(e.heading - c.heading).abs()
    } else {
        0.0
    };
    Some(Motion {
        cv_error,
        turn,
        speed_change: (ve - vc).abs(),
    })
}

/// Picks up to `max` tracks to predict (indices into `tracks`), never the SDC nor a car that is
/// parked throughout (`parked[i]`).
pub(crate) fn tracks_to_predict(
    tracks: &[Track],
    parked: &[bool],
    sdc: Option<usize>,
    current: usize,
    max: usize,
    rng: &mut impl Rng,
) -> Vec<RequiredPrediction> {
    let mut interesting = Vec::new();
    let mut plain = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        if Some(i) == sdc
            || parked[i]
            || !matches!(
                t.object_type,
                ObjectType::Vehicle | ObjectType::Pedestrian | ObjectType::Cyclist
            )
        {
            continue;
        }
        let Some(m) = motion(t, current) else {
            continue;
        };
        let hard = m.cv_error > 3.0 || m.turn > 0.5 || m.speed_change > 3.0;
        // Level 2: turns, or motion a constant-velocity guess misses by more than 25 m in 8 s.
        let difficulty = if m.cv_error > 25.0 || m.turn > 0.8 {
            Difficulty::Level2
        } else {
            Difficulty::Level1
        };
        if hard {
            interesting.push((i, difficulty, m.cv_error + 30.0 * m.turn));
        } else {
            plain.push((i, difficulty));
        }
    }
    // Strongest motion first, with some shuffling among similar scores.
    interesting.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut chosen: Vec<RequiredPrediction> = Vec::new();
    let mut per_type = [0usize; 5];
    let cap = |t: ObjectType| match t {
        ObjectType::Pedestrian => 3,
        ObjectType::Cyclist => 2,
        _ => usize::MAX,
    };
    for (i, difficulty, _) in interesting {
        let ty = tracks[i].object_type;
        if chosen.len() + 1 >= max || per_type[ty as usize] >= cap(ty) || !rng.random_bool(0.9) {
            continue;
        }
        per_type[ty as usize] += 1;
        chosen.push(RequiredPrediction {
            track_index: i,
            difficulty,
        });
    }
    plain.shuffle(rng);
    let plain_quota = if chosen.is_empty() { 2 } else { 1 };
    for (i, difficulty) in plain.into_iter().take(plain_quota) {
        if chosen.len() >= max {
            break;
        }
        chosen.push(RequiredPrediction {
            track_index: i,
            difficulty,
        });
    }
    chosen.sort_by_key(|r| r.track_index);
    chosen
}

/// The ids of two agents (targets or the SDC) whose true futures pass closest to each other
/// within two seconds, if they come within 6 m; empty otherwise.
pub(crate) fn objects_of_interest(
    tracks: &[Track],
    truth: &[AgentTruth],
    from: &[usize],
    candidates: &[usize],
    current: usize,
) -> Vec<i32> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (x, &a) in candidates.iter().enumerate() {
        for &b in &candidates[x + 1..] {
            let (ta, tb) = (&truth[from[a]], &truth[from[b]]);
            let mut closest = f64::INFINITY;
            for i in (current..ta.poses.len()).step_by(2) {
                let Some(pa) = ta.poses[i] else { continue };
                for j in
                    (i.saturating_sub(20).max(current)..(i + 21).min(tb.poses.len())).step_by(2)
                {
                    if let Some(pb) = tb.poses[j] {
                        closest = closest.min(pa.pos.dist(pb.pos));
                    }
                }
            }
            if closest < 6.0 && best.is_none_or(|(d, _, _)| closest < d) {
                best = Some((closest, a, b));
            }
        }
    }
    best.map(|(_, a, b)| vec![tracks[a].id, tracks[b].id])
        .unwrap_or_default()
}
