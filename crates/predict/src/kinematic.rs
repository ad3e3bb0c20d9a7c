//! The kinematic baselines: constant velocity (one mode) and the multimodal kinematic baseline
//! (six manoeuvres scored by a fixed prior). Both extrapolate [`CurrentMotion`], the same
//! definition training-time validation uses.

use features::kinematics::{CurrentMotion, KINEMATIC_MANOEUVRES};
use scene::Scenario;

use crate::Predictor;
use crate::error::{PredictError, Result};
use crate::forecast::{AgentForecast, Mode, SceneForecast};
use crate::targets::Target;

/// The current motion of a target: its last valid state at or before the current step.
fn current_motion(s: &Scenario, target: Target, dt: f64) -> Result<CurrentMotion> {
    let track = s
        .tracks
        .get(target.track_index)
        .ok_or_else(|| PredictError::Scene {
            scenario_id: s.id.clone(),
            what: format!("target track index {} out of range", target.track_index),
        })?;
    CurrentMotion::of_track(track, s.current_time_index, dt).ok_or_else(|| PredictError::Scene {
        scenario_id: s.id.clone(),
        what: format!(
            "object {} has no valid state up to the current step",
            track.id
        ),
    })
}

/// Forecasts of every target of every scene by `forecast`.
fn predict_each(
    scenes: &[Scenario],
    targets: &[Vec<Target>],
    forecast: impl Fn(&Scenario, Target) -> Result<AgentForecast>,
) -> Result<Vec<SceneForecast>> {
    scenes
        .iter()
        .zip(targets)
        .map(|(s, ts)| {
            Ok(SceneForecast {
                scenario_id: s.id.clone(),
                agents: ts
                    .iter()
                    .map(|&t| forecast(s, t))
                    .collect::<Result<Vec<_>>>()?,
            })
        })
        .collect()
}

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
        let motion = current_motion(s, target, self.dt)?;
        Ok(AgentForecast {
            target,
            modes: vec![Mode {
                confidence: 1.0,
                xy: motion.constant_velocity(self.horizon, self.dt),
            }],
        })
    }
}

impl Predictor for ConstantVelocity {
    fn name(&self) -> &str {
        "constant-velocity"
    }

    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>> {
        predict_each(scenes, targets, |s, t| self.forecast(s, t))
    }
}

/// The multimodal kinematic baseline: per target the six manoeuvres of
/// [`KINEMATIC_MANOEUVRES`] (keep going, turn left, turn right, brake, accelerate, stand
/// still) from its current motion, each scored by its fixed prior. A network that only
/// beats [`ConstantVelocity`] because it predicts six modes does not beat this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicModes {
    /// Forecast length in track steps (80).
    pub horizon: usize,
    /// Seconds per track step (0.1).
    pub dt: f64,
}

impl Default for KinematicModes {
    fn default() -> Self {
        Self {
            horizon: 80,
            dt: 0.1,
        }
    }
}

impl KinematicModes {
    /// The forecast of one target (modes by decreasing prior). Errors when the target has no
    /// valid state up to now.
    pub fn forecast(&self, s: &Scenario, target: Target) -> Result<AgentForecast> {
        let motion = current_motion(s, target, self.dt)?;
        let mut modes: Vec<Mode> = motion
            .kinematic_modes(self.horizon, self.dt)
            .into_iter()
            .map(|(confidence, xy)| Mode { confidence, xy })
            .collect();
        // Stable: equal priors keep the manoeuvre order.
        modes.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
        Ok(AgentForecast { target, modes })
    }
}

impl Predictor for KinematicModes {
    fn name(&self) -> &str {
        "kinematic-6"
    }

    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>> {
        debug_assert_eq!(KINEMATIC_MANOEUVRES.len(), crate::CHALLENGE_MODES);
        predict_each(scenes, targets, |s, t| self.forecast(s, t))
    }
}
