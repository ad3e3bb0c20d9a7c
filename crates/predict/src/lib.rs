//! Predictors over scenes and what follows from their forecasts.
//!
//! - [`forecast`]: world-frame forecasts at 10 Hz ([`SceneForecast`]) and their conversion to
//!   WOMD predictions (16 points at 2 Hz) and AV2 submission rows (60 points at 10 Hz).
//! - [`targets`]: which agents a benchmark asks for (WOMD `tracks_to_predict`, AV2 focal track).
//! - [`kinematic`]: the constant-velocity and multimodal kinematic baselines.
//! - [`model_a`]: a RedMotion variant-A network as a predictor (features -> forward -> world).
//! - [`model_b`]: the variant-B (tra-dec) network as a predictor, with MPA rescoring.
//! - [`evaluate`]: WOMD / AV2 metrics of a predictor on in-memory scenes.
//! - [`submission`]: challenge files from forecasts.

pub mod error;
pub mod evaluate;
pub mod forecast;
pub mod kinematic;
pub mod model_a;
pub mod model_b;
pub mod submission;
pub mod targets;

/// Trajectories per object the WOMD challenge scores (`max_predictions`); networks with more
/// proposals are reduced to these by `metrics::nms`.
pub const CHALLENGE_MODES: usize = 6;

pub use error::{PredictError, Result};
pub use forecast::{AgentForecast, Mode, SceneForecast};
pub use kinematic::{ConstantVelocity, KinematicModes};
pub use model_a::ModelAPredictor;
pub use model_b::ModelBPredictor;
pub use targets::Target;

use scene::Scenario;

/// Something that forecasts the future of the benchmark's target agents of each scene.
pub trait Predictor {
    /// A short name for reports (`constant-velocity`, `redmotion-a`).
    fn name(&self) -> &str;

    /// Forecasts for `targets[i]` of `scenes[i]`, one [`SceneForecast`] per scene in order,
    /// each holding one [`AgentForecast`] per target (in the order of `targets` unless the
    /// predictor documents another, e.g. variant B's submission order; consumers match
    /// forecasts by [`AgentForecast::target`]).
    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>>;

    /// Targets so far that the predictor could not take and forecast with the
    /// constant-velocity fallback instead (0 for predictors without one).
    fn fallbacks(&self) -> usize {
        0
    }

    /// Trainable parameters of the network behind the predictor (`None`: not a network).
    /// Challenge submissions state it in their header (`num_model_parameters`).
    fn num_parameters(&self) -> Option<usize> {
        None
    }
}
