//! One synthetic scenario end to end: map, signal plan, warm-up, simulation, perception,
//! target selection.

use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::geometry::{OrientedBox, Vec2};
use crate::map::{self, RoadNetwork};
use crate::pedestrians::Crowd;
use crate::select;
use crate::sensor;
use crate::signals::{self, SignalPlan};
use crate::traffic::{DT, Traffic};
use crate::truth::{AgentTruth, Pose};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scene::{ObjectType, Scenario, SourceFormat};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Seconds simulated before the first recorded step, so that queues at red lights and stop
/// signs have formed and nobody starts in an implausible state.
const WARMUP_S: f64 = 6.0;

/// The time grid of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timeline {
    /// Number of steps at 10 Hz.
    pub steps: usize,
    /// Index of the current ("now") step.
    pub current: usize,
}

impl Timeline {
    /// WOMD: 91 steps (1.1 s history including now, 8 s future), current step 10.
    pub const WOMD: Timeline = Timeline {
        steps: 91,
        current: 10,
    };
    /// Argoverse 2: 110 steps (5 s history, 6 s future), current step 49.
    pub const AV2: Timeline = Timeline {
        steps: 110,
        current: 49,
    };
}

/// Mixes the dataset seed and the scenario index into one well-spread 64-bit value
/// (SplitMix64 finaliser), so that neighbouring indices give unrelated worlds.
fn scene_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed
        ^ index
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x6A09_E667_F3BC_C909);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of scene `index`'s AV2 facts (stream 3; 0-2 are map, simulation, sensor).
pub(crate) fn fact_stream(seed: u64, index: u64) -> ChaCha8Rng {
    stream(scene_seed(seed, index), 3)
}

fn stream(key: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(key);
    rng.set_stream(stream);
    rng
}

/// Generates scenario `index` of the dataset with seed `seed` on the WOMD time grid.
/// The same `(config, seed, index)` always gives the same scenario.
pub fn generate_scenario(
    config: &SynthConfig,
    seed: u64,
    index: u64,
) -> Result<Scenario, SynthError> {
    generate_scenario_on(config, seed, index, Timeline::WOMD)
}

/// [`generate_scenario`] on another time grid (e.g. [`Timeline::AV2`]).
pub fn generate_scenario_on(
    config: &SynthConfig,
    seed: u64,
    index: u64,
    timeline: Timeline,
) -> Result<Scenario, SynthError> {
    config.validate().map_err(SynthError::Config)?;
    if timeline.steps < 2 || timeline.current + 1 >= timeline.steps {
        return Err(SynthError::Config(format!(
            "timeline needs a current step before the last one, got {} steps with current {}",
            timeline.steps, timeline.current
        )));
    }
    let key = scene_seed(seed, index);
    let mut map_rng = stream(key, 0);
    let mut sim_rng = stream(key, 1);
    let mut sensor_rng = stream(key, 2);

    let net = map::build(config, &mut map_rng);
    let plan = (net.control == map::Control::Signalised).then(|| SignalPlan::random(&mut map_rng));
    let (mut truth, plan) = simulate(&net, plan, config, timeline, &mut sim_rng);
    truth.shuffle(&mut sensor_rng);

    let (tracks, from) = sensor::observe(&truth, &net.frame, config, &mut sensor_rng);
    let sdc_track_index = from.iter().position(|&a| truth[a].is_sdc);
    let parked: Vec<bool> = from.iter().map(|&a| truth[a].parked).collect();
    let tracks_to_predict = select::tracks_to_predict(
        &tracks,
        &parked,
        sdc_track_index,
        timeline.current,
        config.max_tracks_to_predict,
        &mut sensor_rng,
    );
    let mut candidates: Vec<usize> = tracks_to_predict.iter().map(|r| r.track_index).collect();
    candidates.extend(sdc_track_index);
    let objects_of_interest =
        select::objects_of_interest(&tracks, &truth, &from, &candidates, timeline.current);
    let times: Vec<f64> = (0..timeline.steps).map(|i| i as f64 / 10.0).collect();
    let dynamic_map_states = signals::dynamic_map_states(&net, plan.as_ref(), &times);
    let scenario = Scenario {
        id: format!("{key:016x}"),
        source: SourceFormat::Synthetic,
        timestamps_seconds: times,
        current_time_index: timeline.current,
        tracks,
        map_features: net.features,
        dynamic_map_states,
        sdc_track_index,
        objects_of_interest,
        tracks_to_predict,
        av2: None,
    };
    scenario.validate()?;
    Ok(scenario)
}

/// Runs the world and returns the true motion of every agent (vehicles, cyclists, pedestrians,
/// parked cars). Should two vehicles ever overlap, the scene is simulated again without the
/// later of them, so that no scene shows a collision.
fn simulate(
    net: &RoadNetwork,
    plan: Option<SignalPlan>,
    cfg: &SynthConfig,
    timeline: Timeline,
    rng: &mut ChaCha8Rng,
) -> (Vec<AgentTruth>, Option<SignalPlan>) {
    let base = rng.clone();
    let mut banned: Vec<usize> = Vec::new();
    for _attempt in 0..4 {
        let mut rng = base.clone();
        let truth = run_once(net, plan.as_ref(), cfg, timeline, &banned, &mut rng);
        match first_collision(&truth).and_then(|c| truth[c].driver_uid) {
            Some(uid) if !truth.iter().any(|a| a.is_sdc && a.driver_uid == Some(uid)) => {
                banned.push(uid)
            }
            _ => return (truth, plan),
        }
    }
    let mut rng = base;
    let mut truth = run_once(net, plan.as_ref(), cfg, timeline, &banned, &mut rng);
    // Last resort: drop whoever still collides (never the SDC).
    while let Some(c) = first_collision(&truth) {
        if truth[c].is_sdc {
            break;
        }
        truth.remove(c);
    }
    (truth, plan)
}

fn run_once(
    net: &RoadNetwork,
    plan: Option<&SignalPlan>,
    cfg: &SynthConfig,
    timeline: Timeline,
    banned: &[usize],
    rng: &mut ChaCha8Rng,
) -> Vec<AgentTruth> {
    let mut traffic = Traffic::new(net, cfg, banned);
    let cyclists = rng.random_range(cfg.cyclists.0..=cfg.cyclists.1);
    traffic.populate(net, cfg, cyclists, rng);
    let mut crowd = Crowd::new(net, cfg, rng);
    let parked = parked_vehicles(net, cfg, timeline.steps, rng);
    let warmup = (WARMUP_S / DT).round() as i64;
    let mut sdc = None;
    for step in -warmup..timeline.steps as i64 {
        let t = step as f64 * DT;
        if step == 0 {
            sdc = traffic
                .sdc_candidate(net, (timeline.steps - 1) as f64 * DT + 0.5)
                .or_else(|| traffic.spawn_sdc(net, rng));
            if let Some(i) = sdc {
                traffic.make_sdc(i);
            }
        }
        if step >= 0 {
            traffic.record(net, t, step as usize);
            crowd.record();
        }
        if step + 1 < timeline.steps as i64 {
            let on_crosswalks = crowd.on_crosswalks(net.crosswalks.len());
            let unsafe_crosswalks = traffic.crosswalks_unsafe(net);
            crowd.step(net, plan, &unsafe_crosswalks, t);
            traffic.step(net, cfg, plan, &on_crosswalks, t, rng);
        }
    }
    let mut truth = traffic.into_truth(sdc, timeline.steps);
    truth.extend(crowd.into_truth());
    truth.extend(parked);
    truth
}

/// Cars parked in the parking strips of the approach side and in driveways.
fn parked_vehicles(
    net: &RoadNetwork,
    cfg: &SynthConfig,
    steps: usize,
    rng: &mut impl Rng,
) -> Vec<AgentTruth> {
    let wanted = rng.random_range(cfg.parked_vehicles.0..=cfg.parked_vehicles.1);
    let mut spots: Vec<(Vec2, f64)> = Vec::new();
    for d in &net.driveways {
        let flip = if rng.random_bool(0.5) { PI } else { 0.0 };
        spots.push((d.center, d.heading + flip));
    }
    for arm in net.arms.iter().filter(|a| a.parking) {
        let d = arm.outer_lane_edge + 1.2;
        let mut s = 12.0 + rng.random_range(0.0..10.0);
        while s < arm.length - 8.0 {
            let (_, h) = arm.reference(s);
            spots.push((arm.offset_point(s, d), h + PI));
            s += rng.random_range(6.5..25.0);
        }
    }
    spots.shuffle(rng);
    spots
        .into_iter()
        .take(wanted)
        .map(|(pos, heading)| {
            let length = rng.random_range(4.2..5.0);
            AgentTruth {
                driver_uid: None,
                object_type: ObjectType::Vehicle,
                length,
                width: rng.random_range(1.8..2.0),
                height: rng.random_range(1.45..1.8),
                poses: vec![
                    Some(Pose {
                        pos,
                        heading_hint: heading,
                    });
                    steps
                ],
                is_sdc: false,
                parked: true,
            }
        })
        .collect()
}

/// Index of the later-appearing vehicle of the first overlapping pair, if any.
pub(crate) fn first_collision(truth: &[AgentTruth]) -> Option<usize> {
    let steps = truth.iter().map(|a| a.poses.len()).max().unwrap_or(0);
    let vehicles: Vec<usize> = (0..truth.len())
        .filter(|&i| truth[i].object_type == ObjectType::Vehicle)
        .collect();
    for step in 0..steps {
        let boxes: Vec<(usize, OrientedBox)> = vehicles
            .iter()
            .filter_map(|&i| {
                let a = &truth[i];
                let p = a.poses.get(step).copied().flatten()?;
                Some((
                    i,
                    OrientedBox {
                        center: p.pos,
                        heading: heading_at(a, step),
                        length: a.length,
                        width: a.width,
                    },
                ))
            })
            .collect();
        for x in 0..boxes.len() {
            for y in x + 1..boxes.len() {
                if boxes[x].1.overlaps(&boxes[y].1) {
                    let (i, j) = (boxes[x].0, boxes[y].0);
                    let first = |k: usize| truth[k].poses.iter().position(Option::is_some);
                    // Parked cars and the SDC stay; otherwise blame the one that appeared last.
                    let keep_i = truth[i].is_sdc || truth[i].driver_uid.is_none();
                    let keep_j = truth[j].is_sdc || truth[j].driver_uid.is_none();
                    let later = if keep_i || (!keep_j && first(j) >= first(i)) {
                        j
                    } else {
                        i
                    };
                    return Some(later);
                }
            }
        }
    }
    None
}

fn heading_at(a: &AgentTruth, step: usize) -> f64 {
    let get = |k: usize| a.poses.get(k).copied().flatten();
    let p = get(step).expect("caller checked presence");
    let prev = step.checked_sub(1).and_then(get);
    let next = get(step + 1);
    let d = match (prev, next) {
        (Some(q), Some(r)) => r.pos.sub(q.pos),
        (None, Some(r)) => r.pos.sub(p.pos),
        (Some(q), None) => p.pos.sub(q.pos),
        (None, None) => Vec2::default(),
    };
    if d.norm() > 0.1 {
        d.angle()
    } else {
        p.heading_hint
    }
}
