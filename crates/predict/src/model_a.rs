//! A RedMotion variant-A network as a [`Predictor`]: scene -> variant-A features (the reference
//! pipeline on [`Scenario`]s) -> batched forward -> modes mapped back to the world frame.

use std::sync::atomic::{AtomicUsize, Ordering};

use burn::tensor::Tensor;
use burn::tensor::activation::softmax;
use features::a::example::ExampleArrays;
use features::a::sample::{AOptions, ASample, a_samples};
use features::a::tokens::TokenOptions;
use features::a::vectorize::TargetSelection;
use features::stream::ABatch;
use model::baseline::BaselineModel;
use model::{Device, ModelAInputs, RedMotionA};
use scene::Scenario;

use crate::error::{PredictError, Result};
use crate::forecast::{AgentForecast, Mode, SceneForecast};
use crate::kinematic::ConstantVelocity;
use crate::targets::Target;
use crate::{CHALLENGE_MODES, Predictor};
use metrics::resample::upsample;

/// Variant-A predictor.
///
/// Targets that the network cannot take — not valid at the current step (no frame can be
/// built) or of type unset/other (no ego embedding) — are forecast by the constant-velocity
/// baseline instead, and counted in [`Predictor::fallbacks`], so that a submission always
/// covers every requested object.
pub struct ModelAPredictor {
    model: ANetwork,
    tokens: TokenOptions,
    batch_size: usize,
    device: Device,
    fallback: ConstantVelocity,
    fallbacks: AtomicUsize,
}

/// A network that reads variant-A inputs: RedMotion A or the RedMotion baseline.
#[derive(Debug)]
// One value per predictor, so the size difference of the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum ANetwork {
    /// `RedMotionCrossFusion`.
    RedMotion(RedMotionA),
    /// The baseline (`TransformerMotionPredictor`).
    Baseline(BaselineModel),
}

impl ANetwork {
    /// Horizon H in 10 Hz steps.
    fn horizon(&self) -> usize {
        match self {
            ANetwork::RedMotion(m) => m.config().horizon,
            ANetwork::Baseline(m) => m.config().horizon,
        }
    }

    /// The NMS distance that reduces K > 6 proposals to 6 (the baseline: the reference's
    /// 2.5 m).
    fn nms_dist_m(&self) -> f64 {
        match self {
            ANetwork::RedMotion(m) => m.config().nms_dist_m,
            ANetwork::Baseline(_) => 2.5,
        }
    }

    /// The future steps the head predicts (every r-th, or 29, 49, 79).
    fn predicted_steps(&self) -> Vec<usize> {
        match self {
            ANetwork::RedMotion(m) => m.config().predicted_steps(),
            ANetwork::Baseline(m) => m.config().predicted_steps(),
        }
    }

    /// x -> (conf_logits [B, K], traj [B, K, P, 2])
    fn forward(&self, x: &ModelAInputs, device: &Device) -> Result<(Tensor<2>, Tensor<4>)> {
        Ok(match self {
            ANetwork::RedMotion(m) => {
                let out = m.forward(&x.to_batch(m.config(), device)?);
                (out.conf_logits, out.traj)
            }
            ANetwork::Baseline(m) => {
                let out = m.forward(&m.to_batch(x, device)?);
                (out.conf_logits, out.traj)
            }
        })
    }
}

impl ModelAPredictor {
    /// A predictor running `model` with the token options it was trained with (the stream
    /// truncates to the nearest `max_len` tokens; so does the predictor), `batch_size` samples
    /// per forward.
    pub fn new(model: RedMotionA, tokens: TokenOptions, batch_size: usize, device: Device) -> Self {
        Self::with_network(ANetwork::RedMotion(model), tokens, batch_size, device)
    }

    /// As [`Self::new`] for either network reading variant-A inputs.
    pub fn with_network(
        model: ANetwork,
        tokens: TokenOptions,
        batch_size: usize,
        device: Device,
    ) -> Self {
        let horizon = model.horizon();
        Self {
            model,
            tokens: TokenOptions {
                truncate_nearest: true,
                ..tokens
            },
            batch_size: batch_size.max(1),
            device,
            fallback: ConstantVelocity {
                horizon,
                ..Default::default()
            },
            fallbacks: AtomicUsize::new(0),
        }
    }

    /// The network.
    pub fn model(&self) -> &ANetwork {
        &self.model
    }

    /// Whether the network can take this target (valid now, vehicle/pedestrian/cyclist).
    fn usable(s: &Scenario, t: Target) -> bool {
        use scene::ObjectType::{Cyclist, Pedestrian, Vehicle};
        s.tracks.get(t.track_index).is_some_and(|tr| {
            matches!(tr.object_type, Vehicle | Pedestrian | Cyclist)
                && tr
                    .states
                    .get(s.current_time_index)
                    .is_some_and(|st| st.valid)
        })
    }

    /// Samples of the usable targets of one scene, in target order.
    fn samples(&self, s: &Scenario, slots: Vec<usize>) -> Result<Vec<ASample>> {
        if slots.is_empty() {
            return Ok(Vec::new());
        }
        let wrap = |source| PredictError::Features {
            scenario_id: s.id.clone(),
            source,
        };
        let arrays = ExampleArrays::from_scenario(s).map_err(wrap)?;
        let opts = AOptions {
            targets: TargetSelection::Slots(slots),
            tokens: self.tokens,
            augment_seed: None,
        };
        a_samples(&arrays, &opts).map_err(wrap)
    }

    /// Network inputs of `samples` padded to a common length (the rows training reads).
    fn inputs(&self, samples: &[&ASample]) -> ModelAInputs {
        let n = samples
            .iter()
            .map(|s| s.env.idx.len())
            .max()
            .unwrap_or(0)
            .max(self.tokens.max_len);
        let rows: Vec<ABatch> = samples.iter().map(|s| ABatch::of_sample(s, n)).collect();
        ModelAInputs::from_batch(&ABatch::concat(&rows.iter().collect::<Vec<_>>()))
    }

    /// Forward of one chunk of samples -> per sample its modes (world frame, sorted by
    /// decreasing confidence).
    fn forward(&self, samples: &[&ASample]) -> Result<Vec<Vec<Mode>>> {
        let (logits, traj) = self.model.forward(&self.inputs(samples), &self.device)?;
        let [b, k, p, _] = traj.dims();
        let mut conf = model::try_to_vec(softmax(logits, 1))?;
        let mut traj = model::try_to_vec(traj)?;
        // More proposals than the challenge takes: reduced by the reference's NMS.
        let k = if k > CHALLENGE_MODES {
            (conf, traj) = metrics::nms::reduce_proposals(
                &conf,
                &traj,
                b,
                k,
                p,
                CHALLENGE_MODES,
                self.model.nms_dist_m(),
            );
            CHALLENGE_MODES
        } else {
            k
        };
        let (steps, horizon) = (self.model.predicted_steps(), self.model.horizon());
        (0..b)
            .map(|row| {
                let frame = samples[row].stage1.frame;
                let origin = frame.to_world([0.0, 0.0]);
                let mut modes: Vec<Mode> = (0..k)
                    .map(|m| {
                        let base = (row * k + m) * p * 2;
                        let world: Vec<[f64; 2]> = (0..p)
                            .map(|i| {
                                frame.to_world([
                                    traj[base + 2 * i] as f64,
                                    traj[base + 2 * i + 1] as f64,
                                ])
                            })
                            .collect();
                        Mode {
                            confidence: conf[row * k + m],
                            xy: upsample(origin, &steps, &world, horizon),
                        }
                    })
                    .collect();
                if modes.iter().any(|m| {
                    !m.confidence.is_finite() || m.xy.iter().flatten().any(|v| !v.is_finite())
                }) {
                    return Err(PredictError::Predictor {
                        predictor: "redmotion-a".into(),
                        what: format!(
                            "non-finite output for scenario {} object {}",
                            samples[row].stage1.scenario_id, samples[row].stage1.object_id
                        ),
                    });
                }
                modes.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
                Ok(modes)
            })
            .collect()
    }
}

impl Predictor for ModelAPredictor {
    fn name(&self) -> &str {
        "redmotion-a"
    }

    fn fallbacks(&self) -> usize {
        self.fallbacks.load(Ordering::Relaxed)
    }

    fn num_parameters(&self) -> Option<usize> {
        use burn::module::Module;
        Some(match &self.model {
            ANetwork::RedMotion(m) => m.num_params(),
            ANetwork::Baseline(m) => m.num_params(),
        })
    }

    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>> {
        use rayon::prelude::*;
        // Features in parallel (pure CPU work per scene); forwards in chunks afterwards.
        let per_scene: Vec<Vec<ASample>> = scenes
            .par_iter()
            .zip(targets.par_iter())
            .map(|(s, ts)| {
                let slots = ts
                    .iter()
                    .filter(|&&t| Self::usable(s, t))
                    .map(|t| t.track_index)
                    .collect();
                self.samples(s, slots)
            })
            .collect::<Result<_>>()?;
        let flat: Vec<&ASample> = per_scene.iter().flatten().collect();
        let mut modes = Vec::with_capacity(flat.len());
        for chunk in flat.chunks(self.batch_size) {
            modes.extend(self.forward(chunk)?);
        }
        let mut modes = modes.into_iter();
        scenes
            .iter()
            .zip(targets)
            .map(|(s, ts)| {
                let agents = ts
                    .iter()
                    .map(|&t| {
                        if Self::usable(s, t) {
                            let m = modes.next().ok_or_else(|| PredictError::Predictor {
                                predictor: "redmotion-a".into(),
                                what: "fewer outputs than samples".into(),
                            })?;
                            Ok(AgentForecast {
                                target: t,
                                modes: m,
                            })
                        } else {
                            self.fallbacks.fetch_add(1, Ordering::Relaxed);
                            self.fallback.forecast(s, t)
                        }
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok(SceneForecast {
                    scenario_id: s.id.clone(),
                    agents,
                })
            })
            .collect()
    }
}
