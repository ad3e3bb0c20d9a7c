//! World-frame forecasts at the track rate (10 Hz) and their conversion into the challenge
//! formats.

use metrics::MotionMetricsConfig;
use metrics::prediction::{PredictionGroup, ScenarioPrediction};
use metrics::submission::av2_parquet::Av2SubmissionRow;
use scene::Scenario;

use crate::error::{PredictError, Result};
use crate::targets::Target;

/// One predicted future of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// Probability-like score (softmax of the network's logits; 1 for a single-mode baseline).
    pub confidence: f32,
    /// `[H]` world positions (m); `xy[i]` is the position `i + 1` track steps after the current one.
    pub xy: Vec<[f64; 2]>,
}

/// The modes predicted for one target, ordered by decreasing confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentForecast {
    pub target: Target,
    pub modes: Vec<Mode>,
}

/// All forecasts of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneForecast {
    pub scenario_id: String,
    pub agents: Vec<AgentForecast>,
}

/// Positions at every track step from points predicted every `r` steps (at steps `r-1, 2r-1, …`
/// after the current one), by linear interpolation starting from `origin` (the position at the
/// current step). Steps after the last predicted point keep extrapolating its last segment.
/// points: [P, 2] -> [horizon, 2]
pub fn upsample(origin: [f64; 2], points: &[[f64; 2]], r: usize, horizon: usize) -> Vec<[f64; 2]> {
    let r = r.max(1);
    if r == 1 || points.is_empty() {
        let mut v: Vec<[f64; 2]> = points.iter().copied().take(horizon).collect();
        let last = v.last().copied().unwrap_or(origin);
        v.resize(horizon, last);
        return v;
    }
    // Knots: (step, position) with the origin at step -1 (the current step).
    let knot = |j: isize| -> (f64, [f64; 2]) {
        if j < 0 {
            (-1.0, origin)
        } else {
            (((j as usize + 1) * r - 1) as f64, points[j as usize])
        }
    };
    (0..horizon)
        .map(|s| {
            // Segment j-1 .. j containing step s (clamped to the last segment).
            let j = ((s + 1).div_ceil(r) as isize - 1).clamp(0, points.len() as isize - 1);
            let (t0, p0) = knot(j - 1);
            let (t1, p1) = knot(j);
            let w = (s as f64 - t0) / (t1 - t0);
            [p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1])]
        })
        .collect()
}

impl SceneForecast {
    /// The WOMD motion-challenge prediction: per target one group with its modes (at most
    /// `config.max_predictions`), each with the `config.trajectory_points()` points at 2 Hz.
    pub fn to_womd(&self, config: &MotionMetricsConfig) -> Result<ScenarioPrediction> {
        let ratio = config.step_ratio();
        let n = config.trajectory_points();
        let groups = self
            .agents
            .iter()
            .map(|a| {
                let modes = a
                    .modes
                    .iter()
                    .take(config.max_predictions)
                    .map(|m| {
                        if m.xy.len() < n * ratio {
                            return Err(PredictError::Scene {
                                scenario_id: self.scenario_id.clone(),
                                what: format!(
                                    "forecast of object {} has {} steps, WOMD needs {}",
                                    a.target.object_id,
                                    m.xy.len(),
                                    n * ratio
                                ),
                            });
                        }
                        let pick = |c: usize| -> Vec<f32> {
                            (0..n)
                                .map(|j| m.xy[(j + 1) * ratio - 1][c] as f32)
                                .collect()
                        };
                        Ok((m.confidence, pick(0), pick(1)))
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok(PredictionGroup::single(a.target.object_id, modes))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(ScenarioPrediction {
            scenario_id: self.scenario_id.clone(),
            groups,
        })
    }

    /// AV2 single-agent submission rows (one per mode, probabilities renormalised to sum 1) for
    /// the targets that are AV2 tracks, with the first `steps` (60) future positions.
    pub fn to_av2_rows(&self, scene: &Scenario, steps: usize) -> Result<Vec<Av2SubmissionRow>> {
        let mut rows = Vec::new();
        for a in &self.agents {
            let track_id = scene
                .tracks
                .get(a.target.track_index)
                .and_then(|t| t.av2.as_ref())
                .map(|i| i.track_id.clone())
                .ok_or_else(|| PredictError::Scene {
                    scenario_id: self.scenario_id.clone(),
                    what: format!("target track {} is not an AV2 track", a.target.track_index),
                })?;
            let total: f64 = a.modes.iter().map(|m| m.confidence as f64).sum();
            for m in &a.modes {
                if m.xy.len() < steps {
                    return Err(PredictError::Scene {
                        scenario_id: self.scenario_id.clone(),
                        what: format!(
                            "forecast of track {track_id} has {} steps, AV2 needs {steps}",
                            m.xy.len()
                        ),
                    });
                }
                let p = if total > 0.0 {
                    m.confidence as f64 / total
                } else {
                    1.0 / a.modes.len() as f64
                };
                rows.push(Av2SubmissionRow {
                    scenario_id: self.scenario_id.clone(),
                    track_id: track_id.clone(),
                    probability: p,
                    predicted_trajectory_x: m.xy[..steps].iter().map(|q| q[0]).collect(),
                    predicted_trajectory_y: m.xy[..steps].iter().map(|q| q[1]).collect(),
                });
            }
        }
        Ok(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsample_is_identity_at_full_rate() {
        let p = vec![[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        assert_eq!(upsample([0.0, 0.0], &p, 1, 3), p);
        // Shorter than the horizon: the last point repeats.
        assert_eq!(upsample([0.0, 0.0], &p, 1, 4)[3], [3.0, 0.0]);
    }

    #[test]
    fn upsample_interpolates_between_knots_and_from_the_origin() {
        // Points at steps 4 and 9 (r = 5) of a straight line x = step + 1.
        let p = vec![[5.0, 0.0], [10.0, 0.0]];
        let u = upsample([0.0, 0.0], &p, 5, 10);
        for (s, q) in u.iter().enumerate() {
            assert!((q[0] - (s as f64 + 1.0)).abs() < 1e-12, "step {s}: {q:?}");
        }
        // Beyond the last knot the last segment extrapolates.
        let u = upsample([0.0, 0.0], &p, 5, 12);
        assert!((u[11][0] - 12.0).abs() < 1e-12);
    }
}
