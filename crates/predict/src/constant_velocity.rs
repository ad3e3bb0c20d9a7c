//! The constant-velocity baseline: every target keeps its current velocity.

use scene::Scenario;

use crate::Predictor;
use crate::error::{PredictError, Result};
use crate::forecast::{AgentForecast, Mode, SceneForecast};
use crate::targets::Target;

/// Constant-velocity extrapolation from the last valid state at or before the current step.
///
/// The velocity is the state's recorded velocity when finite, else the finite difference of the
/// last two valid positions (zero when there is only one). One mode with confidence 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantVelocity {
    /// Forecast length in track steps (80 = 8 s at 10 Hz).
    pub horizon: usize,
    /// Seconds per track step (0.1).
    pub dt: f64,
}

impl Default for ConstantVelocity {
    fn default() -> Self {
        Self {
            horizon: 80,
            dt: 0.1,
        }
    }
}

impl ConstantVelocity {
    /// The forecast of one target. Errors when the target has no valid state up to now.
    pub fn forecast(&self, s: &Scenario, target: Target) -> Result<AgentForecast> {
        let track = s
            .tracks
            .get(target.track_index)
            .ok_or_else(|| PredictError::Scene {
                scenario_id: s.id.clone(),
                what: format!("target track index {} out of range", target.track_index),
            })?;
        let now = s
            .current_time_index
            .min(track.states.len().saturating_sub(1));
        let mut valid = (0..=now).rev().filter(|&i| track.states[i].valid);
        let last = valid.next().ok_or_else(|| PredictError::Scene {
            scenario_id: s.id.clone(),
            what: format!(
                "object {} has no valid state up to the current step",
                track.id
            ),
        })?;
        let st = &track.states[last];
        let (vx, vy) = if st.velocity_x.is_finite() && st.velocity_y.is_finite() {
            (st.velocity_x, st.velocity_y)
        } else if let Some(prev) = valid.next() {
            let p = &track.states[prev];
            let dt = (last - prev) as f64 * self.dt;
            (
                (st.center_x - p.center_x) / dt,
                (st.center_y - p.center_y) / dt,
            )
        } else {
            (0.0, 0.0)
        };
        let lead = (now - last) as f64;
        let xy = (0..self.horizon)
            .map(|i| {
                let t = (lead + i as f64 + 1.0) * self.dt;
                [st.center_x + vx * t, st.center_y + vy * t]
            })
            .collect();
        Ok(AgentForecast {
            target,
            modes: vec![Mode {
                confidence: 1.0,
                xy,
            }],
        })
    }
}

impl Predictor for ConstantVelocity {
    fn name(&self) -> &str {
        "constant-velocity"
    }

    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>> {
        scenes
            .iter()
            .zip(targets)
            .map(|(s, ts)| {
                Ok(SceneForecast {
                    scenario_id: s.id.clone(),
                    agents: ts
                        .iter()
                        .map(|&t| self.forecast(s, t))
                        .collect::<Result<Vec<_>>>()?,
                })
            })
            .collect()
    }
}
