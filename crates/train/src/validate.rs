//! Validation: the variant's loss and minADE/minFDE (metrics crate, L5Kit protocol, agent
//! frame) on the validation batches, next to a constant-velocity baseline on the same samples.

use burn::module::Module;
use features::stream::ABatch;
use metrics::l5kit::l5kit_metrics;
use serde::{Deserialize, Serialize};

use crate::config::{Objective, TrainConfig};
use crate::data::DataSource;
use crate::error::{Result, TrainError};
use crate::net::{
    Batch, Net, a_forward_loss, a_pred_steps, a_pretrain_loss, baseline_forward_loss,
    baseline_pretrain_loss, pred_steps,
};
use crate::run::AnyLoader;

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
    /// minADE over the first 3 s (10 Hz steps 0..30, interpolated as `min_ade_10hz`; the
    /// paper's Table 1 averages the 3 s and 5 s values). Variant A with H >= 30 only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_ade_3s: Option<f64>,
    /// minFDE at 3 s (step 29).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_fde_3s: Option<f64>,
    /// minADE over the first 5 s (steps 0..50). Variant A with H >= 50 only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_ade_5s: Option<f64>,
    /// minFDE at 5 s (step 49).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_fde_5s: Option<f64>,
    /// Constant-velocity baseline (last two history points) at the predicted points (variant
    /// A; the constant-velocity fields are absent for B).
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
    ade3: f64,
    fde3: f64,
    ade5: f64,
    fde5: f64,
    cv_ade: f64,
    cv_fde: f64,
    cv_ade10: f64,
    n: usize,
}

/// Evaluate `net` (in validation mode, no autodiff) on the loader's batches (at most
/// `max_batches`, 0 = all) for `objective`.
pub(crate) fn validate(
    net: &Net,
    loader: &mut AnyLoader,
    max_batches: usize,
    objective: Objective,
    device: &model::Device,
) -> Result<Option<ValMetrics>> {
    let a_model = match net {
        Net::A(m) => Some(m.valid()),
        _ => None,
    };
    let base_model = match net {
        Net::Baseline(m) => Some(m.valid()),
        _ => None,
    };
    loader.start_epoch(0, 0)?;
    let mut s = Sums::default();
    let mut batches = 0;
    while let Some(b) = loader.next_batch() {
        match (b?, net) {
            (Batch::A(b), _) => {
                if objective == Objective::Pretrain {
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
                            let (out, nll) = a_forward_loss(m, &b, device, false)?;
                            MotionOut {
                                traj: model::to_vec(out.traj),
                                logits: model::to_vec(out.conf_logits),
                                nll: model::to_vec(nll),
                                k: c.proposals,
                                steps: a_pred_steps(c),
                                horizon: c.horizon,
                            }
                        }
                        (_, Some(m)) => {
                            let c = m.config();
                            let (logits, traj, nll) = baseline_forward_loss(m, &b, device, false)?;
                            MotionOut {
                                traj: model::to_vec(traj),
                                logits: model::to_vec(logits),
                                nll: model::to_vec(nll),
                                k: c.proposals,
                                steps: pred_steps(c.subsampling, c.horizon, false),
                                horizon: c.horizon,
                            }
                        }
                        _ => return Err(TrainError::Data("a batch of the other variant".into())),
                    };
                    eval_a_batch(&out, &b, &mut s)?;
                }
            }
            (Batch::B(b), Net::B(m)) => {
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
    if objective == Objective::Pretrain {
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
            cv_min_ade: None,
            cv_min_fde: None,
            cv_min_ade_10hz: None,
            ratio_to_cv: None,
            samples: s.n,
        }));
    }
    let cv = a_model.is_some() || base_model.is_some();
    let horizon = match net {
        Net::A(m) => m.config().horizon,
        Net::Baseline(m) => m.config().horizon,
        Net::B(_) => 0,
    };
    let at = |sum: f64, steps: usize| (cv && horizon >= steps).then_some(sum / n);
    Ok(Some(ValMetrics {
        val_loss: s.loss / n,
        min_ade: s.ade / n,
        min_fde: s.fde / n,
        min_ade_10hz: s.ade10 / n,
        min_fde_10hz: s.fde10 / n,
        min_ade_3s: at(s.ade3, 30),
        min_fde_3s: at(s.fde3, 30),
        min_ade_5s: at(s.ade5, 50),
        min_fde_5s: at(s.fde5, 50),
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
    net: &Net,
    config: &TrainConfig,
    source: &DataSource,
    max_batches: usize,
    device: &model::Device,
) -> Result<Option<ValMetrics>> {
    let mut dc = config.data.clone();
    dc.targets = crate::config::Targets::TracksToPredict;
    dc.train_fraction = 1.0;
    dc.rbt_view = false;
    let b = matches!(net, Net::B(_));
    let mut loader = AnyLoader::new(source, &dc, config.seed, false, b)?;
    validate(net, &mut loader, max_batches, Objective::Motion, device)
}

/// Linear interpolation of predicted points at `steps` (0-based future steps) to every step
/// `0..horizon`, starting from `origin` at step −1. points: [P][2] -> [horizon][2]
pub fn upsample(
    origin: [f64; 2],
    steps: &[usize],
    points: &[[f64; 2]],
    horizon: usize,
) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(horizon);
    let mut prev_t = -1.0f64;
    let mut prev = origin;
    let mut k = 0;
    for t in 0..horizon {
        while k < steps.len() && steps[k] < t {
            prev_t = steps[k] as f64;
            prev = points[k];
            k += 1;
        }
        if k == steps.len() {
            out.push(prev);
            continue;
        }
        let (t1, p1) = (steps[k] as f64, points[k]);
        let w = (t as f64 - prev_t) / (t1 - prev_t);
        out.push([
            prev[0] + w * (p1[0] - prev[0]),
            prev[1] + w * (p1[1] - prev[1]),
        ]);
    }
    out
}

/// The constant-velocity path from the last two history points. hist: [T][2] -> [horizon][2]
pub fn constant_velocity(hist: &[[f64; 2]], horizon: usize) -> Vec<[f64; 2]> {
    let n = hist.len();
    let last = hist[n - 1];
    let v = if n >= 2 {
        [last[0] - hist[n - 2][0], last[1] - hist[n - 2][1]]
    } else {
        [0.0, 0.0]
    };
    (1..=horizon)
        .map(|t| [last[0] + v[0] * t as f64, last[1] + v[1] * t as f64])
        .collect()
}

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
            .map(|md| upsample(origin, steps, md, h))
            .collect();
        let gt_h: Vec<[f64; 2]> = (0..h).map(gt_at).collect();
        let av_h: Vec<f64> = (0..h).map(av_at).collect();
        let dense = l5kit_metrics(&gt_h, &up, &conf, &av_h, h)?;
        // the paper's 3 s / 5 s horizons: prefixes of the 10 Hz paths (none without ground truth)
        for (len, ade, fde) in [
            (30usize, &mut s.ade3, &mut s.fde3),
            (50, &mut s.ade5, &mut s.fde5),
        ] {
            if h >= len {
                let pre: Vec<Vec<[f64; 2]>> = up.iter().map(|m| m[..len].to_vec()).collect();
                let r = l5kit_metrics(&gt_h[..len], &pre, &conf, &av_h[..len], len)?;
                *ade += r.min_ade;
                *fde += r.min_fde;
            }
        }
        let cv = constant_velocity(&hist, h);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsample_interpolates_from_the_origin_and_hits_the_points() {
        let up = upsample([0.0, 0.0], &[4, 9], &[[5.0, 0.0], [10.0, 5.0]], 10);
        assert_eq!(up.len(), 10);
        assert_eq!(up[4], [5.0, 0.0]);
        assert_eq!(up[9], [10.0, 5.0]);
        assert!((up[0][0] - 1.0).abs() < 1e-12);
        assert!((up[6][1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn constant_velocity_extends_the_last_step() {
        let cv = constant_velocity(&[[0.0, 0.0], [1.0, 0.5]], 3);
        assert_eq!(cv, vec![[2.0, 1.0], [3.0, 1.5], [4.0, 2.0]]);
    }
}
