//! From a scenario, predictions and options to the drawing context: checks, targets, static
//! agents, the modes to draw, and the view.

use metrics::prediction::ScenarioPrediction;
use scene::{ObjectState, Scenario, Track};

use super::options::{Centre, Radius, SceneRender, Targets};
use super::view::View;
use super::{Ctx, ModePath};
use crate::error::RenderError;

/// Smallest auto-fitted radius and the margin around fitted content, metres.
const MIN_AUTO_RADIUS: f64 = 25.0;
const FIT_MARGIN: f64 = 8.0;
/// Auto-fitting never zooms out further than this (a diverged prediction must not shrink the
/// scene to a dot).
const MAX_AUTO_RADIUS: f64 = 250.0;

pub(super) fn context<'a>(
    scenario: &'a Scenario,
    predictions: Option<&ScenarioPrediction>,
    opts: &'a SceneRender,
) -> Result<Ctx<'a>, RenderError> {
    opts.check()?;
    scenario.validate()?;
    let targets = resolve_targets(scenario, &opts.targets)?;
    let is_static = scenario
        .tracks
        .iter()
        .map(|t| is_static(t, opts.static_threshold_m))
        .collect();
    let mut modes = match predictions {
        Some(p) => modes_of(scenario, p, &targets)?,
        None => Vec::new(),
    };
    modes.sort_by(|a, b| a.confidence.total_cmp(&b.confidence));
    let (conf_lo, conf_hi) = confidence_range(&modes);
    let layout = opts.layout();
    let (cx, cy) = centre(scenario, &targets, &modes, &opts.centre)?;
    let radius = match opts.radius {
        Radius::Metres(r) => r,
        Radius::Auto => auto_radius(scenario, &targets, &modes, &opts.centre, (cx, cy)),
    };
    Ok(Ctx {
        scenario,
        opts,
        layout,
        view: View::new(cx, cy, radius, &layout),
        targets,
        is_static,
        modes,
        conf_lo,
        conf_hi,
    })
}

fn unknown_track(scenario: &Scenario, id: i32) -> RenderError {
    let mut ids: Vec<String> = scenario
        .tracks
        .iter()
        .take(12)
        .map(|t| t.id.to_string())
        .collect();
    if scenario.tracks.len() > 12 {
        ids.push(format!("... ({} tracks)", scenario.tracks.len()));
    }
    RenderError::UnknownTrack {
        scenario: scenario.id.clone(),
        id,
        known: if ids.is_empty() {
            "none".into()
        } else {
            ids.join(", ")
        },
    }
}

fn resolve_targets(scenario: &Scenario, targets: &Targets) -> Result<Vec<usize>, RenderError> {
    let mut out: Vec<usize> = match targets {
        Targets::TracksToPredict => scenario
            .tracks_to_predict
            .iter()
            .map(|r| r.track_index)
            .collect(),
        Targets::Ids(ids) => ids
            .iter()
            .map(|&id| {
                scenario
                    .track_index_by_id(id)
                    .ok_or_else(|| unknown_track(scenario, id))
            })
            .collect::<Result<_, _>>()?,
        Targets::Sdc => scenario.sdc_track_index.into_iter().collect(),
        Targets::None => Vec::new(),
    };
    let mut seen = std::collections::HashSet::new();
    out.retain(|i| seen.insert(*i));
    Ok(out)
}

/// Static: every valid position lies within `threshold` metres of the first valid one (twice
/// that between any two).
fn is_static(track: &Track, threshold: f64) -> bool {
    let mut valid = track.states.iter().filter(|s| s.valid);
    let Some(first) = valid.next() else {
        return true;
    };
    valid.all(|s| (s.center_x - first.center_x).hypot(s.center_y - first.center_y) <= threshold)
}

/// The state at the current step, when observed.
pub(super) fn current(scenario: &Scenario, track_index: usize) -> Option<&ObjectState> {
    scenario.tracks[track_index]
        .states
        .get(scenario.current_time_index)
        .filter(|s| s.valid)
}

fn modes_of(
    scenario: &Scenario,
    p: &ScenarioPrediction,
    targets: &[usize],
) -> Result<Vec<ModePath>, RenderError> {
    let bad = |what: String| RenderError::InvalidPrediction {
        scenario: p.scenario_id.clone(),
        what,
    };
    if p.scenario_id != scenario.id {
        return Err(bad(format!(
            "belongs to scenario {}, not to the scenario drawn ({})",
            p.scenario_id, scenario.id
        )));
    }
    let mut out = Vec::new();
    for (gi, group) in p.groups.iter().enumerate() {
        for (mi, mode) in group.modes.iter().enumerate() {
            let conf = mode.confidence as f64;
            if !conf.is_finite() {
                return Err(bad(format!(
                    "group {gi} mode {mi}: confidence {conf} is not finite"
                )));
            }
            for agent in &mode.agents {
                let ti = scenario.track_index_by_id(agent.object_id).ok_or_else(|| {
                    bad(format!(
                        "group {gi} mode {mi}: object {} is not a track of the scenario",
                        agent.object_id
                    ))
                })?;
                if agent.center_x.len() != agent.center_y.len() {
                    return Err(bad(format!(
                        "group {gi} mode {mi} object {}: {} x values but {} y values",
                        agent.object_id,
                        agent.center_x.len(),
                        agent.center_y.len()
                    )));
                }
                if let Some(k) = agent
                    .center_x
                    .iter()
                    .zip(&agent.center_y)
                    .position(|(x, y)| !(x.is_finite() && y.is_finite()))
                {
                    return Err(bad(format!(
                        "group {gi} mode {mi} object {}: point {k} is not finite",
                        agent.object_id
                    )));
                }
                if !targets.contains(&ti) {
                    continue;
                }
                let mut points = Vec::with_capacity(agent.center_x.len() + 1);
                if let Some(s) = current(scenario, ti) {
                    points.push((s.center_x, s.center_y));
                }
                points.extend(
                    agent
                        .center_x
                        .iter()
                        .zip(&agent.center_y)
                        .map(|(&x, &y)| (x as f64, y as f64)),
                );
                out.push(ModePath {
                    track_index: ti,
                    confidence: conf,
                    points,
                });
            }
        }
    }
    Ok(out)
}

/// The colour-scale range: from 0 (or the lowest confidence, if negative) to the highest
/// confidence rounded up to a tenth (scores above 1 are allowed: the scale then grows).
fn confidence_range(modes: &[ModePath]) -> (f64, f64) {
    let lo = modes.iter().map(|m| m.confidence).fold(0.0, f64::min);
    let hi = modes
        .iter()
        .map(|m| m.confidence)
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = if hi.is_finite() {
        ((hi * 10.0).ceil() / 10.0).max(lo + 0.1)
    } else {
        1.0
    };
    (lo, hi)
}

/// All world points the targets occupy (observed states and predicted modes).
fn target_points(scenario: &Scenario, targets: &[usize], modes: &[ModePath]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = targets
        .iter()
        .flat_map(|&ti| {
            scenario.tracks[ti]
                .states
                .iter()
                .filter(|s| s.valid)
                .map(|s| (s.center_x, s.center_y))
        })
        .collect();
    pts.extend(modes.iter().flat_map(|m| m.points.iter().copied()));
    pts
}

/// Current positions of the agents observed at the current step.
fn current_points(scenario: &Scenario) -> Vec<(f64, f64)> {
    (0..scenario.tracks.len())
        .filter_map(|ti| current(scenario, ti).map(|s| (s.center_x, s.center_y)))
        .collect()
}

fn bbox(pts: &[(f64, f64)]) -> Option<[f64; 4]> {
    if pts.is_empty() {
        return None;
    }
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for &(x, y) in pts {
        b[0] = b[0].min(x);
        b[1] = b[1].max(x);
        b[2] = b[2].min(y);
        b[3] = b[3].max(y);
    }
    Some(b)
}

fn mid(b: [f64; 4]) -> (f64, f64) {
    ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0)
}

/// The middle of the observed agents, else of the map, else the origin.
fn scene_centre(scenario: &Scenario) -> (f64, f64) {
    if let Some(b) = bbox(&current_points(scenario)) {
        return mid(b);
    }
    let map: Vec<(f64, f64)> = scenario
        .map_features
        .iter()
        .flat_map(|f| f.kind.points().iter().map(|p| (p.x, p.y)))
        .collect();
    bbox(&map).map(mid).unwrap_or((0.0, 0.0))
}

fn centre(
    scenario: &Scenario,
    targets: &[usize],
    modes: &[ModePath],
    centre: &Centre,
) -> Result<(f64, f64), RenderError> {
    let track_position = |ti: usize| -> Option<(f64, f64)> {
        let t = &scenario.tracks[ti];
        // The current state, else the observed state nearest to it.
        let now = scenario.current_time_index as isize;
        t.states
            .iter()
            .enumerate()
            .filter(|(_, s)| s.valid)
            .min_by_key(|(i, _)| (*i as isize - now).abs())
            .map(|(_, s)| (s.center_x, s.center_y))
    };
    Ok(match centre {
        Centre::Point { x, y } => (*x, *y),
        Centre::Scene => scene_centre(scenario),
        Centre::Track(id) => {
            let ti = scenario
                .track_index_by_id(*id)
                .ok_or_else(|| unknown_track(scenario, *id))?;
            track_position(ti).ok_or_else(|| RenderError::InvalidOption {
                option: "centre",
                what: format!("track {id} of scenario {} is never observed", scenario.id),
            })?
        }
        Centre::FirstTarget => targets
            .iter()
            .find_map(|&ti| track_position(ti))
            .unwrap_or_else(|| scene_centre(scenario)),
        Centre::Targets => bbox(&target_points(scenario, targets, modes))
            .map(mid)
            .unwrap_or_else(|| scene_centre(scenario)),
    })
}

fn auto_radius(
    scenario: &Scenario,
    targets: &[usize],
    modes: &[ModePath],
    centre: &Centre,
    (cx, cy): (f64, f64),
) -> f64 {
    let mut pts = target_points(scenario, targets, modes);
    if pts.is_empty() || matches!(centre, Centre::Scene) {
        pts.extend(current_points(scenario));
    }
    let reach = pts
        .iter()
        .map(|&(x, y)| (x - cx).abs().max((y - cy).abs()))
        .fold(0.0, f64::max);
    (reach + FIT_MARGIN).clamp(MIN_AUTO_RADIUS, MAX_AUTO_RADIUS)
}
