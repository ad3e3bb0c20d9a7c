//! A RedMotion variant-B (tra-dec) network as a [`Predictor`]: scene -> variant-B packing and
//! eval-mode preprocessing (8 targets, `tracks_to_predict` first) -> batched forward -> MPA
//! rescoring -> modes mapped back to the world frame.

use std::sync::atomic::{AtomicUsize, Ordering};

use burn::tensor::activation::softmax;
use features::b::batch::BBatch;
use features::b::pack::{PackOptions, pack_scenario};
use features::b::preprocess::{PreprocessOptions, preprocess};
use metrics::mpa::{MPA_THRESHOLDS, mpa_rescore};
use model::{BTensors, Device, RedMotionB};
use scene::Scenario;

use crate::error::{PredictError, Result};
use crate::forecast::{AgentForecast, Mode, SceneForecast};
use crate::kinematic::ConstantVelocity;
use crate::targets::Target;
use crate::{CHALLENGE_MODES, Predictor};
use metrics::resample::upsample;

/// Variant-B predictor. The reference picks 8 targets per scene (tracks to predict first); a
/// requested target that is not among them, or that the network marks invalid, is forecast by
/// the constant-velocity baseline and counted in [`Predictor::fallbacks`].
///
/// Each scene's forecasts come in the order the reference's submission writer uses (ascending
/// packed agent slot, the SDC first), not in the order of the requested targets; the
/// fallback ones follow in request order. Modes are sorted by confidence.
pub struct ModelBPredictor {
    model: RedMotionB,
    scenes_per_batch: usize,
    device: Device,
    rescore: bool,
    fallback: ConstantVelocity,
    fallbacks: AtomicUsize,
}

impl ModelBPredictor {
    /// A predictor running `model` on `scenes_per_batch` scenes per forward; `rescore`
    /// applies MPA confidence rescoring (the reference's submission post-processing).
    pub fn new(model: RedMotionB, scenes_per_batch: usize, rescore: bool, device: Device) -> Self {
        let horizon = model.config().horizon;
        Self {
            model,
            scenes_per_batch: scenes_per_batch.max(1),
            device,
            rescore,
            fallback: ConstantVelocity {
                horizon,
                ..Default::default()
            },
            fallbacks: AtomicUsize::new(0),
        }
    }

    fn scene_inputs(s: &Scenario) -> Result<BBatch> {
        // The variant-B features follow the reference's WOMD pipeline (91 steps at 10 Hz, WOMD
        // map and signal types); the reference's AV2 path (hptr's AV2 packing, 110 steps) is a
        // different preprocessing that is not implemented.
        if s.source == scene::SourceFormat::Av2 {
            return Err(PredictError::Scene {
                scenario_id: s.id.clone(),
                what: "variant B (tra-dec) predicts on WOMD data only; the reference's AV2 \
                       preprocessing is not implemented (use a variant-A network for AV2)"
                    .into(),
            });
        }
        let wrap = |source| PredictError::Features {
            scenario_id: s.id.clone(),
            source,
        };
        let packed = pack_scenario(s, &PackOptions::default()).map_err(wrap)?;
        Ok(preprocess(&packed, &PreprocessOptions::default()))
    }

    /// Forward of a batch of scenes -> per scene, per target slot its modes (None: invalid).
    fn forward(&self, scenes: &BBatch) -> Result<Vec<Vec<Option<Vec<Mode>>>>> {
        let c = self.model.config();
        let batch = BTensors::new(&scenes.inputs, c, &self.device)?;
        let out = self.model.forward(&batch);
        let [_, s, nt, k, h, _] = out.pred.dims();
        let mut conf = model::try_to_vec(softmax(out.conf_logits, 3))?;
        let pred = model::try_to_vec(out.pred)?;
        let a = s * nt;
        // Means (mu_x, mu_y) in the target frame: [A, K, H, 2].
        let mut mu = Vec::with_capacity(a * k * h * 2);
        for i in 0..a * k * h {
            mu.push(pred[i * 5]);
            mu.push(pred[i * 5 + 1]);
        }
        // More proposals than the challenge takes: reduced by the reference's NMS, then MPA
        // rescores the 6 (hptr `WaymoPostProcessing`'s order).
        let k = if k > CHALLENGE_MODES {
            (conf, mu) =
                metrics::nms::reduce_proposals(&conf, &mu, a, k, h, CHALLENGE_MODES, c.nms_dist_m);
            CHALLENGE_MODES
        } else {
            k
        };
        let scores = if self.rescore {
            mpa_rescore(
                &conf,
                &mu,
                &scenes.ref_type,
                &out.valid,
                k,
                h,
                MPA_THRESHOLDS,
            )?
        } else {
            conf
        };
        // The network upsamples itself in some configurations (then h = H).
        let steps: Vec<usize> = if h == c.horizon {
            (0..h).collect()
        } else {
            c.predicted_steps()
        };
        Ok((0..s)
            .map(|si| {
                (0..nt)
                    .map(|t| {
                        let row = si * nt + t;
                        if !out.valid[row] {
                            return None;
                        }
                        let origin = scenes.to_world(si, t, [0.0, 0.0]);
                        let mut modes: Vec<Mode> = (0..k)
                            .map(|m| {
                                let base = (row * k + m) * h * 2;
                                let world: Vec<[f64; 2]> = (0..h)
                                    .map(|st| {
                                        scenes.to_world(
                                            si,
                                            t,
                                            [
                                                mu[base + 2 * st] as f64,
                                                mu[base + 2 * st + 1] as f64,
                                            ],
                                        )
                                    })
                                    .collect();
                                Mode {
                                    confidence: scores[row * k + m],
                                    xy: upsample(origin, &steps, &world, c.horizon),
                                }
                            })
                            .collect();
                        modes.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
                        Some(modes)
                    })
                    .collect()
            })
            .collect())
    }
}

impl Predictor for ModelBPredictor {
    fn name(&self) -> &str {
        "redmotion-b"
    }

    fn fallbacks(&self) -> usize {
        self.fallbacks.load(Ordering::Relaxed)
    }

    fn num_parameters(&self) -> Option<usize> {
        use burn::module::Module;
        Some(self.model.num_params())
    }

    fn predict(&self, scenes: &[Scenario], targets: &[Vec<Target>]) -> Result<Vec<SceneForecast>> {
        use rayon::prelude::*;
        let inputs: Vec<BBatch> = scenes
            .par_iter()
            .map(Self::scene_inputs)
            .collect::<Result<_>>()?;
        let refs: Vec<&BBatch> = inputs.iter().collect();
        let mut per_scene = Vec::with_capacity(scenes.len());
        for chunk in refs.chunks(self.scenes_per_batch) {
            per_scene.extend(self.forward(&BBatch::concat(chunk))?);
        }
        scenes
            .iter()
            .zip(targets)
            .zip(inputs.iter().zip(per_scene))
            .map(|((s, ts), (item, slots))| {
                let agents = ts
                    .iter()
                    .map(|&t| {
                        let slot = item
                            .target_object_id
                            .iter()
                            .position(|&id| id == t.object_id as i64);
                        match slot.and_then(|i| slots[i].clone()) {
                            Some(modes)
                                if modes.iter().all(|m| {
                                    m.confidence.is_finite()
                                        && m.xy.iter().flatten().all(|v| v.is_finite())
                                }) =>
                            {
                                Ok(AgentForecast { target: t, modes })
                            }
                            Some(_) => Err(PredictError::Predictor {
                                predictor: "redmotion-b".into(),
                                what: format!(
                                    "non-finite output for scenario {} object {}",
                                    s.id, t.object_id
                                ),
                            }),
                            None => {
                                self.fallbacks.fetch_add(1, Ordering::Relaxed);
                                self.fallback.forecast(s, t)
                            }
                        }
                    })
                    .collect::<Result<Vec<_>>>()?;
                // The reference's submission order: network targets by ascending packed
                // slot (`ref_idx`), then the fallback ones in request order.
                let mut agents = agents;
                agents.sort_by_key(|a| {
                    item.target_object_id
                        .iter()
                        .position(|&id| id == a.target.object_id as i64)
                        .map_or(i64::MAX, |i| item.ref_idx[i])
                });
                Ok(SceneForecast {
                    scenario_id: s.id.clone(),
                    agents,
                })
            })
            .collect()
    }
}
