//! Validation: the variant's loss and minADE/minFDE (metrics crate, L5Kit protocol, agent
//! frame) on the validation batches, next to a constant-velocity baseline on the same samples.

use burn::module::Module;
use features::kinematics::CurrentMotion;
use features::stream::ABatch;
use std::collections::BTreeMap;

use metrics::l5kit::{L5kitProtocol, l5kit_metrics};
use serde::{Deserialize, Serialize};

use crate::config::{Objective, TrainConfig};
use crate::data::DataSource;
use crate::error::{Result, TrainError};
use crate::loader::BatchLoader;
use crate::net::{
    Batch, StepLoss, TrainedNetwork, a_forward_loss, a_pretrain_loss, baseline_forward_loss,
    baseline_pretrain_loss,
};

/// Validation metrics (means over samples; distances in metres, agent frame). A pre-training
/// run has only `val_loss` (its pre-training loss); its distances are NaN (`null` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValMetrics {
    /// Mean loss.
    pub val_loss: f64,
    /// minADE over the K modes at the predicted points.
    #[serde(with = "nan_as_null")]
    pub min_ade: f64,
    /// minFDE at the last predicted point.
    #[serde(with = "nan_as_null")]
    pub min_fde: f64,
    /// minADE over all 10 Hz steps of the horizon, predictions linearly interpolated between
    /// the current position and the predicted points.
    #[serde(with = "nan_as_null")]
    pub min_ade_10hz: f64,
    /// minFDE at the last horizon step (10 Hz).
    #[serde(with = "nan_as_null")]
    pub min_fde_10hz: f64,
    /// The paper's Table 1 protocol (L5Kit, as its reference evaluates): minADE over the
    /// predicted points up to 3 s (steps <= 29) against the ground truth at those steps (no
    /// upsampling), averaged per class (vehicle, pedestrian, cyclist), then over the classes
    /// present. Variant A and the baseline, with a predicted point at or before 3 s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_ade_3s: Option<f64>,
    /// minFDE at the last predicted point up to 3 s, per-class mean as `min_ade_3s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_fde_3s: Option<f64>,
    /// minADE up to 5 s (steps <= 49), per-class mean as `min_ade_3s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_ade_5s: Option<f64>,
    /// minFDE up to 5 s, per-class mean as `min_ade_3s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_fde_5s: Option<f64>,
    /// The per-class values behind them: class -> [minADE 3 s, minADE 5 s, minFDE 3 s,
    /// minFDE 5 s] (NaN where the class has no sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table1_per_class: Option<BTreeMap<String, [f64; 4]>>,
    /// Constant-velocity baseline (the target's current velocity, as `predict::ConstantVelocity`
    /// extrapolates it) at the predicted points (variant A; absent for B).
    pub cv_min_ade: Option<f64>,
    /// Constant-velocity minFDE at the last predicted point.
    pub cv_min_fde: Option<f64>,
    /// Constant-velocity minADE over all 10 Hz steps.
    pub cv_min_ade_10hz: Option<f64>,
    /// `min_ade_10hz / cv_min_ade_10hz`.
    pub ratio_to_cv: Option<f64>,
    /// Samples evaluated.
    pub samples: usize,
}

impl ValMetrics {
    /// The value of a selection metric.
    pub fn get(&self, m: crate::config::SelectMetric) -> f64 {
        match m {
            crate::config::SelectMetric::ValLoss => self.val_loss,
            crate::config::SelectMetric::MinAde => self.min_ade,
            crate::config::SelectMetric::MinFde => self.min_fde,
        }
    }
}

/// NaN is written as `null` (JSON has no NaN) and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

#[derive(Default)]
struct Sums {
    loss: f64,
    ade: f64,
    fde: f64,
    ade10: f64,
    fde10: f64,
    /// Table 1: per (class, horizon key 30 / 50) at the predicted points.
    table1: L5kitProtocol,
    cv_ade: f64,
    cv_fde: f64,
    cv_ade10: f64,
    n: usize,
}

/// Evaluate `net` (in validation mode, no autodiff) on the loader's batches (at most
/// `max_batches`, 0 = all) for `loss` (its objective; the motion loss at its settings).
pub(crate) fn validate(
    net: &TrainedNetwork,
    loader: &mut BatchLoader,
    max_batches: usize,
    loss: StepLoss,
    device: &model::Device,
) -> Result<Option<ValMetrics>> {
    let a_model = match net {
        TrainedNetwork::A(m) => Some(m.valid()),
        _ => None,
    };
    let base_model = match net {
        TrainedNetwork::Baseline(m) => Some(m.valid()),
        _ => None,
    };
    loader.start_epoch(0, 0)?;
    let mut s = Sums::default();
    let mut batches = 0;
    while let Some(b) = loader.next_batch() {
        match (b?, net) {
            (Batch::A(b), _) => {
                if loss.objective == Objective::Pretrain {
                    // a fixed device seed: random masks are the same at every validation
                    device.seed(0x5a1d ^ batches as u64);
                    let p = match (&a_model, &base_model) {
                        (Some(m), _) => a_pretrain_loss(m, &b, device, false)?,
                        (_, Some(m)) => baseline_pretrain_loss(m, &b, device, false)?,
                        _ => return Err(TrainError::Data("a batch of the other variant".into())),
                    };
                    s.loss += model::to_vec(p.loss)[0] as f64 * b.size as f64;
                    s.n += b.size;
                } else {
                    let out = match (&a_model, &base_model) {
                        (Some(m), _) => {
                            let c = m.config();
                            let (out, nll) =
                                a_forward_loss(m, &b, loss.mixture_sigma_m, device, false)?;
                            MotionOut {
                                traj: model::to_vec(out.traj),
                                logits: model::to_vec(out.conf_logits),
                                nll: model::to_vec(nll),
                                k: c.proposals,
                                steps: c.predicted_steps(),
                                horizon: c.horizon,
                            }
                        }
                        (_, Some(m)) => {
                            let c = m.config();
                            let (logits, traj, nll) =
                                baseline_forward_loss(m, &b, loss.mixture_sigma_m, device, false)?;
                            MotionOut {
                                traj: model::to_vec(traj),
                                logits: model::to_vec(logits),
                                nll: model::to_vec(nll),
                                k: c.proposals,
                                steps: c.predicted_steps(),
                                horizon: c.horizon,
                            }
                        }
                        _ => return Err(TrainError::Data("a batch of the other variant".into())),
                    };
                    eval_a_batch(&out, &b, &mut s)?;
                }
            }
            (Batch::B(b), TrainedNetwork::B(m)) => {
                let (loss, ade, fde, n) = crate::variant_b::eval_b_batch(m, &b, device)?;
                s.loss += loss;
                s.ade += ade;
                s.fde += fde;
                s.ade10 += ade;
                s.fde10 += fde;
                s.n += n;
            }
            _ => return Err(TrainError::Data("a batch of the other variant".into())),
        }
        batches += 1;
        if max_batches > 0 && batches >= max_batches {
            break;
        }
    }
    if s.n == 0 {
        return Ok(None);
    }
    let n = s.n as f64;
    if loss.objective == Objective::Pretrain {
        return Ok(Some(ValMetrics {
            val_loss: s.loss / n,
            min_ade: f64::NAN,
            min_fde: f64::NAN,
            min_ade_10hz: f64::NAN,
            min_fde_10hz: f64::NAN,
            min_ade_3s: None,
            min_fde_3s: None,
            min_ade_5s: None,
            min_fde_5s: None,
            table1_per_class: None,
            cv_min_ade: None,
            cv_min_fde: None,
            cv_min_ade_10hz: None,
            ratio_to_cv: None,
            samples: s.n,
        }));
    }
    let cv = a_model.is_some() || base_model.is_some();
    let table1 = s.table1.summary();
    let at = |key: usize, fde: bool| {
        table1
            .per_horizon
            .get(&key)
            .map(|&(ade, f)| if fde { f } else { ade })
    };
    let mut per_class: BTreeMap<String, [f64; 4]> = BTreeMap::new();
    for ((class, key), &(ade, fde, _)) in &table1.per_class {
        let v = per_class.entry(class.clone()).or_insert([f64::NAN; 4]);
        let i = usize::from(*key == 50);
        (v[i], v[2 + i]) = (ade, fde);
    }
    Ok(Some(ValMetrics {
        val_loss: s.loss / n,
        min_ade: s.ade / n,
        min_fde: s.fde / n,
        min_ade_10hz: s.ade10 / n,
        min_fde_10hz: s.fde10 / n,
        min_ade_3s: at(30, false),
        min_fde_3s: at(30, true),
        min_ade_5s: at(50, false),
        min_fde_5s: at(50, true),
        table1_per_class: (!per_class.is_empty()).then_some(per_class),
        cv_min_ade: cv.then_some(s.cv_ade / n),
        cv_min_fde: cv.then_some(s.cv_fde / n),
        cv_min_ade_10hz: cv.then_some(s.cv_ade10 / n),
        ratio_to_cv: (cv && s.cv_ade10 > 0.0).then_some(s.ade10 / s.cv_ade10),
        samples: s.n,
    }))
}

/// Evaluate a network on a data source with the motion metrics of [`ValMetrics`] (the scenes'
/// tracks to predict, all scenes, no shuffling), e.g. a held-out split after training; inputs
/// are created on `device` (the network's device, without autodiff).
pub fn evaluate(
    net: &TrainedNetwork,
    config: &TrainConfig,
    source: &DataSource,
    max_batches: usize,
    device: &model::Device,
) -> Result<Option<ValMetrics>> {
    let mut dc = config.data.clone();
    dc.targets = crate::config::Targets::TracksToPredict;
    dc.train_fraction = 1.0;
    dc.rbt_view = false;
    let b = matches!(net, TrainedNetwork::B(_));
    let mut loader = BatchLoader::new(source, &dc, config.seed, false, b)?;
    validate(
        net,
        &mut loader,
        max_batches,
        StepLoss::motion(config),
        device,
    )
}

/// Seconds per track step (10 Hz).
const STEP_S: f64 = 0.1;

/// The classes of Table 1 by the target's ego token type / 2 (0/1 vehicle, 2/3 pedestrian,
/// 4/5 cyclist).
const TABLE1_CLASSES: [&str; 3] = ["vehicle", "pedestrian", "cyclist"];

/// Motion outputs of a variant-A-style network on one batch, on the host.
struct MotionOut {
    /// [B, K, P, 2]
    traj: Vec<f32>,
    /// [B, K]
    logits: Vec<f32>,
    /// [B]
    nll: Vec<f32>,
    k: usize,
    /// The P predicted future steps.
    steps: Vec<usize>,
    horizon: usize,
}

fn eval_a_batch(out: &MotionOut, b: &ABatch, s: &mut Sums) -> Result<()> {
    let (nll, traj, logits) = (&out.nll, &out.traj, &out.logits);
    let steps = &out.steps;
    let (k, p, h) = (out.k, steps.len(), out.horizon);
    let t_gt = b.gt_future_avail.len() / b.size;
    let hist_len = b.ego_pos.len() / (2 * b.size);
    for i in 0..b.size {
        let l = &logits[i * k..(i + 1) * k];
        let mx = l.iter().fold(f32::NEG_INFINITY, |a, &x| a.max(x)) as f64;
        let e: Vec<f64> = l.iter().map(|&x| (x as f64 - mx).exp()).collect();
        let z: f64 = e.iter().sum();
        let conf: Vec<f64> = e.iter().map(|x| x / z).collect();
        let modes: Vec<Vec<[f64; 2]>> = (0..k)
            .map(|ki| {
                (0..p)
                    .map(|pi| {
                        let o = ((i * k + ki) * p + pi) * 2;
                        [traj[o] as f64, traj[o + 1] as f64]
                    })
                    .collect()
            })
            .collect();
        let gt_at = |t: usize| {
            let o = (i * t_gt + t) * 2;
            [b.gt_future[o] as f64, b.gt_future[o + 1] as f64]
        };
        let av_at = |t: usize| b.gt_future_avail[i * t_gt + t] as f64;
        let gt_p: Vec<[f64; 2]> = steps.iter().map(|&t| gt_at(t)).collect();
        let av_p: Vec<f64> = steps.iter().map(|&t| av_at(t)).collect();
        let at_points = l5kit_metrics(&gt_p, &modes, &conf, &av_p, p)?;
        let hist: Vec<[f64; 2]> = (0..hist_len)
            .map(|t| {
                let o = (i * hist_len + t) * 2;
                [b.ego_pos[o] as f64, b.ego_pos[o + 1] as f64]
            })
            .collect();
        let origin = hist[hist_len - 1];
        let up: Vec<Vec<[f64; 2]>> = modes
            .iter()
            .map(|md| metrics::resample::upsample(origin, steps, md, h))
            .collect();
        let gt_h: Vec<[f64; 2]> = (0..h).map(gt_at).collect();
        let av_h: Vec<f64> = (0..h).map(av_at).collect();
        let dense = l5kit_metrics(&gt_h, &up, &conf, &av_h, h)?;
        // Table 1: the predicted points up to 3 s / 5 s against the ground truth at those
        // steps, per class (none without a point there or ground truth that far).
        let class = TABLE1_CLASSES.get(b.ego_idx[(i + 1) * hist_len - 1] as usize / 2);
        for (key, last_step) in [(30usize, 29usize), (50, 49)] {
            let n = steps.iter().take_while(|&&t| t <= last_step).count();
            if let Some(class) = class
                && n > 0
                && t_gt > last_step
            {
                let pre: Vec<Vec<[f64; 2]>> = modes.iter().map(|m| m[..n].to_vec()).collect();
                let r = l5kit_metrics(&gt_p[..n], &pre, &conf, &av_p[..n], n)?;
                s.table1.add(class, key, &r);
            }
        }
        // The predictors' constant-velocity baseline, in the target frame: the target is at
        // the origin, valid now, heading along +x.
        let cv = CurrentMotion {
            position: [0.0, 0.0],
            velocity: [
                b.ego_velocity[2 * i] as f64,
                b.ego_velocity[2 * i + 1] as f64,
            ],
            heading: 0.0,
            lead_steps: 0,
        }
        .constant_velocity(h, STEP_S);
        let cv_p: Vec<[f64; 2]> = steps.iter().map(|&t| cv[t]).collect();
        let cv_points = l5kit_metrics(&gt_p, &[cv_p], &[1.0], &av_p, p)?;
        let cv_dense = l5kit_metrics(&gt_h, &[cv], &[1.0], &av_h, h)?;
        s.loss += nll[i] as f64;
        s.ade += at_points.min_ade;
        s.fde += at_points.min_fde;
        s.ade10 += dense.min_ade;
        s.fde10 += dense.min_fde;
        s.cv_ade += cv_points.min_ade;
        s.cv_fde += cv_points.min_fde;
        s.cv_ade10 += cv_dense.min_ade;
        s.n += 1;
    }
    Ok(())
}
