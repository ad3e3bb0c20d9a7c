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
