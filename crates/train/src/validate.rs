//! Validation: the variant's loss and minADE/minFDE (metrics crate, L5Kit protocol, agent
//! frame) on the validation batches, next to a constant-velocity baseline on the same samples.

use burn::module::Module;
use features::stream::ABatch;
use metrics::l5kit::l5kit_metrics;
use model::RedMotionA;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};
use crate::net::{Batch, Net, a_forward_loss, a_pred_steps};
use crate::run::AnyLoader;

/// Validation metrics (means over samples; distances in metres, agent frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValMetrics {
    /// Mean loss.
    pub val_loss: f64,
    /// minADE over the K modes at the predicted points.
    pub min_ade: f64,
    /// minFDE at the last predicted point.
    pub min_fde: f64,
    /// minADE over all 10 Hz steps of the horizon, predictions linearly interpolated between
    /// the current position and the predicted points.
    pub min_ade_10hz: f64,
    /// minFDE at the last horizon step (10 Hz).
    pub min_fde_10hz: f64,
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

#[derive(Default)]
struct Sums {
    loss: f64,
    ade: f64,
    fde: f64,
    ade10: f64,
    fde10: f64,
    cv_ade: f64,
    cv_fde: f64,
    cv_ade10: f64,
    n: usize,
}

/// Evaluate `net` (in validation mode, no autodiff) on the loader's batches (at most
/// `max_batches`, 0 = all).
pub(crate) fn validate(
    net: &Net,
    loader: &mut AnyLoader,
    max_batches: usize,
) -> Result<Option<ValMetrics>> {
    let device = model::cpu();
    let a_model = match net {
        Net::A(m) => Some(m.valid()),
        Net::B(_) => None,
    };
    loader.start_epoch(0, 0)?;
    let mut s = Sums::default();
    let mut batches = 0;
    while let Some(b) = loader.next_batch() {
        match (b?, net) {
            (Batch::A(b), _) => {
                let m = a_model
                    .as_ref()
                    .ok_or_else(|| TrainError::Data("a batch of the other variant".into()))?;
                eval_a_batch(m, &b, &device, &mut s)?;
            }
            (Batch::B(b), Net::B(m)) => {
                let (loss, ade, fde, n) = crate::variant_b::eval_b_batch(m, &b)?;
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
    let cv = a_model.is_some();
    Ok(Some(ValMetrics {
        val_loss: s.loss / n,
        min_ade: s.ade / n,
        min_fde: s.fde / n,
        min_ade_10hz: s.ade10 / n,
        min_fde_10hz: s.fde10 / n,
        cv_min_ade: cv.then_some(s.cv_ade / n),
        cv_min_fde: cv.then_some(s.cv_fde / n),
        cv_min_ade_10hz: cv.then_some(s.cv_ade10 / n),
        ratio_to_cv: (cv && s.cv_ade10 > 0.0).then_some(s.ade10 / s.cv_ade10),
        samples: s.n,
    }))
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

fn eval_a_batch(m: &RedMotionA, b: &ABatch, device: &model::Device, s: &mut Sums) -> Result<()> {
    let c = m.config();
    let (out, nll) = a_forward_loss(m, b, device, false)?;
    let nll = model::to_vec(nll);
    let traj = model::to_vec(out.traj);
    let logits = model::to_vec(out.conf_logits);
    let steps = a_pred_steps(c);
    let (k, p, h) = (c.proposals, steps.len(), c.horizon);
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
            .map(|md| upsample(origin, &steps, md, h))
            .collect();
        let gt_h: Vec<[f64; 2]> = (0..h).map(gt_at).collect();
        let av_h: Vec<f64> = (0..h).map(av_at).collect();
        let dense = l5kit_metrics(&gt_h, &up, &conf, &av_h, h)?;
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
