//! Training losses: MotionCNN mixture NLL (model A), HPTR NLL (model B), Barlow Twins (RBT).

use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};

use crate::error::{ModelError, Result};
use crate::nn::from_host;

/// `-log Σ_k exp(x_k)` over `dim` 1 with the max trick. x: [B, K] -> [B]
fn neg_logsumexp(x: Tensor<2>) -> Tensor<1> {
    let b = x.dims()[0];
    let m = x.clone().max_dim(1).detach();
    let s = (x - m.clone()).exp().sum_dim(1).log() + m;
    s.neg().reshape([b])
}

/// MotionCNN multimodal NLL with unit variance (spec 4A), per sample.
/// gt: [B, T, 2], traj: [B, K, T, 2], logits: [B, K], avail: [B, T] (0/1) -> [B]
pub fn motion_cnn_nll(
    gt: Tensor<3>,
    traj: Tensor<4>,
    logits: Tensor<2>,
    avail: Tensor<2>,
) -> Tensor<1> {
    mixture_nll(gt, traj, logits, avail, 1.0)
}

/// The mixture NLL of [`motion_cnn_nll`] with each mode an isotropic Gaussian of standard
/// deviation `sigma_m` (metres) at every point, without the constant `T·log 2πσ²`:
/// `−log Σ_k softmax(logits)_k · exp(−Σ_t avail_t ‖y_t − μ_k,t‖² / 2σ²)`.
///
/// `sigma_m = 1` is the reference's loss, exactly (the same operations). With errors of many
/// metres, unit variance makes each sample's posterior over the modes one-hot: only the
/// closest mode learns from it and the confidences learn to name that mode. A larger σ
/// spreads the posterior over the modes near the truth, so that they, and the confidences,
/// learn from every sample they nearly explain.
/// gt: [B, T, 2], traj: [B, K, T, 2], logits: [B, K], avail: [B, T] (0/1) -> [B]
pub fn mixture_nll(
    gt: Tensor<3>,
    traj: Tensor<4>,
    logits: Tensor<2>,
    avail: Tensor<2>,
    sigma_m: f32,
) -> Tensor<1> {
    let [b, t, _] = gt.dims();
    let k = traj.dims()[1];
    let diff = (gt.unsqueeze_dim::<4>(1) - traj) * avail.reshape([b, 1, t, 1]);
    let err = diff.square().sum_dim(3).sum_dim(2).reshape([b, k]);
    let e = log_softmax(logits, 1) - err.mul_scalar(0.5 / (sigma_m * sigma_m));
    neg_logsumexp(e)
}

/// Take the ground-truth steps matching a subsampled prediction: `r-1, 2r-1, ... < horizon`.
/// gt: [B, T_gt, 2] plain array, avail: [B, T_gt] -> ([B, horizon/r, 2], [B, horizon/r])
pub fn subsample_gt(
    gt: &[f32],
    avail: &[f32],
    batch: usize,
    t_gt: usize,
    horizon: usize,
    r: usize,
) -> Result<(Vec<f32>, Vec<f32>)> {
    if r == 0 || horizon > t_gt || gt.len() != batch * t_gt * 2 || avail.len() != batch * t_gt {
        return Err(ModelError::Input {
            name: "future_ego_trajectory".into(),
            message: format!("cannot subsample {t_gt} steps to horizon {horizon} / {r}"),
        });
    }
    let steps: Vec<usize> = (r - 1..horizon).step_by(r).collect();
    let mut g = Vec::with_capacity(batch * steps.len() * 2);
    let mut a = Vec::with_capacity(batch * steps.len());
    for bi in 0..batch {
        for &s in &steps {
            g.push(gt[(bi * t_gt + s) * 2]);
            g.push(gt[(bi * t_gt + s) * 2 + 1]);
            a.push(avail[bi * t_gt + s]);
        }
    }
    Ok((g, a))
}

/// Barlow Twins loss (λ = `lambda`): standardise each dimension over the batch with the unbiased
/// std, C = ẑ_Aᵀ ẑ_B / `n`, L = Σ (1 − C_ii)² + λ Σ_{i≠j} C_ij².
/// z_a, z_b: [N, Z] -> [1]
pub fn barlow_twins(z_a: Tensor<2>, z_b: Tensor<2>, lambda: f32, n: usize) -> Tensor<1> {
    let z = z_a.dims()[1];
    let device = z_a.device();
    let standardise = |x: Tensor<2>| {
        let (var, mean) = x.clone().var_mean(0);
        (x - mean) / var.sqrt()
    };
    let c = standardise(z_a)
        .transpose()
        .matmul(standardise(z_b))
        .div_scalar(n as f32);
    let mut eye = vec![0.0f32; z * z];
    for i in 0..z {
        eye[i * z + i] = 1.0;
    }
    let eye: Tensor<2> = from_host(eye, [z, z], &device);
    let diag = (c.clone() * eye.clone()).sum_dim(1);
    let on = (diag.sub_scalar(1.0)).square().sum();
    let off = (c.square() * (eye.neg().add_scalar(1.0))).sum();
    on + off.mul_scalar(lambda)
}

/// HPTR `NllMetrics` result (spec 4B).
#[derive(Debug, Clone)]
pub struct HptrNll {
    /// error_pos / counter_traj + error_conf / counter_conf, [1].
    pub loss: Tensor<1>,
    /// Σ position NLL over used (agent, step), [1].
    pub error_pos: Tensor<1>,
    /// Σ −log softmax(conf)_k* over used agents, [1].
    pub error_conf: Tensor<1>,
    /// Used (agent, step) pairs.
    pub counter_traj: f32,
    /// Used agents.
    pub counter_conf: f32,
    /// [A] winner per agent (A = scenes·targets).
    pub winner: Vec<i64>,
    /// [A] agent used.
    pub used: Vec<bool>,
    /// [A] used steps per agent.
    pub n_steps: Vec<i64>,
    /// [A, K] Σ_t A_t ‖μ_k,t − y_t‖ with A_t = gt_valid_t ∧ has_role.
    pub sum_dist_per_mode: Vec<f32>,
    /// [A] per-agent position NLL sum (0 if unused).
    pub pos_nll_sum: Tensor<1>,
    /// [A] per-agent confidence CE (0 if unused).
    pub conf_ce: Tensor<1>,
}

/// HPTR NLL with hard winner-takes-all (`hard1`), `nll_torch` position term (bivariate Gaussian
/// with scale_tril [[σx,0],[ρ',σy]], σ = exp(clamp(a|b, −1.609, 5)), ρ' = clamp(c, −5, 5)) and
/// confidence cross-entropy.
/// pred: [A, K, T, 5], conf: [A, K], gt_pos: [A, T, 2] (plain), gt_valid: [A, T], has_role: [A].
pub fn hptr_nll(
    pred: Tensor<4>,
    conf: Tensor<2>,
    gt_pos: &[f32],
    gt_valid: &[bool],
    has_role: &[bool],
    device: &Device,
) -> Result<HptrNll> {
    let [a, k, t, f] = pred.dims();
    if f != 5 || gt_pos.len() != a * t * 2 || gt_valid.len() != a * t || has_role.len() != a {
        return Err(ModelError::Input {
            name: "gt_pos".into(),
            message: format!("shapes disagree with pred [{a}, {k}, {t}, {f}]"),
        });
    }
    let pv: Vec<f32> = crate::try_to_vec(pred.clone().detach())?;
    let mut winner = vec![0i64; a];
    let mut used = vec![false; a];
    let mut n_steps = vec![0i64; a];
    let mut sum_dist = vec![0.0f32; a * k];
    for ai in 0..a {
        // availability includes the role: agents without one see no valid step (winner 0)
        let steps: Vec<usize> = (0..t)
            .filter(|&s| has_role[ai] && gt_valid[ai * t + s])
            .collect();
        n_steps[ai] = steps.len() as i64;
        used[ai] = has_role[ai] && !steps.is_empty();
        let mut best = (f32::INFINITY, 0usize);
        for ki in 0..k {
            let mut sd = 0.0f32;
            for &s in &steps {
                let base = ((ai * k + ki) * t + s) * 5;
                let dx = pv[base] - gt_pos[(ai * t + s) * 2];
                let dy = pv[base + 1] - gt_pos[(ai * t + s) * 2 + 1];
                sd += (dx * dx + dy * dy).sqrt();
            }
            sum_dist[ai * k + ki] = sd;
            if sd < best.0 {
                best = (sd, ki);
            }
        }
        winner[ai] = best.1 as i64;
        if !used[ai] {
            n_steps[ai] = 0;
        }
    }
    let mut onehot = vec![0.0f32; a * k];
    let mut step_w = vec![0.0f32; a * t];
    for ai in 0..a {
        if used[ai] {
            onehot[ai * k + winner[ai] as usize] = 1.0;
            for s in 0..t {
                if gt_valid[ai * t + s] {
                    step_w[ai * t + s] = 1.0;
                }
            }
        }
    }
    let oh: Tensor<2> = from_host(onehot, [a, k], device);
    let sw: Tensor<2> = from_host(step_w, [a, t], device);
    let gt: Tensor<3> = from_host(gt_pos.to_vec(), [a, t, 2], device);
    // winner's prediction: [A, T, 5]
    let pw = (pred * oh.clone().reshape([a, k, 1, 1]))
        .sum_dim(1)
        .reshape([a, t, 5]);
    let comp = |i: usize| pw.clone().slice([0..a, 0..t, i..i + 1]).reshape([a, t]);
    let (mx, my) = (comp(0), comp(1));
    let la = comp(2).clamp(-1.609, 5.0);
    let lb = comp(3).clamp(-1.609, 5.0);
    let rho = comp(4).clamp(-5.0, 5.0);
    let gx = gt.clone().slice([0..a, 0..t, 0..1]).reshape([a, t]);
    let gy = gt.slice([0..a, 0..t, 1..2]).reshape([a, t]);
    let z1 = (gx - mx) / la.clone().exp();
    let z2 = (gy - my - rho * z1.clone()) / lb.clone().exp();
    let log2pi = (2.0 * std::f32::consts::PI).ln();
    let nll = (z1.square() + z2.square()).mul_scalar(0.5) + la + lb;
    let nll = nll.add_scalar(log2pi) * sw;
    let pos_nll_sum = nll.sum_dim(1).reshape([a]);
    let ce = (log_softmax(conf, 1) * oh).sum_dim(1).reshape([a]).neg();
    let error_pos = pos_nll_sum.clone().sum();
    let error_conf = ce.clone().sum();
    let counter_traj: f32 = (0..a).filter(|&i| used[i]).map(|i| n_steps[i] as f32).sum();
    let counter_conf = used.iter().filter(|&&u| u).count() as f32;
    let loss = error_pos.clone().div_scalar(counter_traj.max(1.0))
        + error_conf.clone().div_scalar(counter_conf.max(1.0));
    Ok(HptrNll {
        loss,
        error_pos,
        error_conf,
        counter_traj,
        counter_conf,
        winner,
        used,
        n_steps,
        sum_dist_per_mode: sum_dist,
        pos_nll_sum,
        conf_ce: ce,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `mixture_nll` against its formula on the host, for two σ; σ = 1 is `motion_cnn_nll`.
    #[test]
    fn mixture_nll_is_the_isotropic_gaussian_mixture() {
        let device = crate::cpu();
        let (b, k, t) = (2usize, 3usize, 4usize);
        let gt: Vec<f32> = (0..b * t * 2)
            .map(|i| (i as f32 * 0.37).sin() * 3.0)
            .collect();
        let traj: Vec<f32> = (0..b * k * t * 2)
            .map(|i| (i as f32 * 0.91).cos() * 4.0)
            .collect();
        let logits: Vec<f32> = (0..b * k).map(|i| i as f32 * 0.3 - 0.5).collect();
        // the second sample's last step is unavailable
        let avail: Vec<f32> = (0..b * t).map(|i| f32::from(i != b * t - 1)).collect();
        let run = |sigma: f32| -> Vec<f32> {
            crate::to_vec(mixture_nll(
                from_host(gt.clone(), [b, t, 2], &device),
                from_host(traj.clone(), [b, k, t, 2], &device),
                from_host(logits.clone(), [b, k], &device),
                from_host(avail.clone(), [b, t], &device),
                sigma,
            ))
        };
        for sigma in [1.0f32, 3.0] {
            let got = run(sigma);
            for bi in 0..b {
                let lg = &logits[bi * k..(bi + 1) * k];
                let norm = lg.iter().map(|&l| (l as f64).exp()).sum::<f64>();
                let mut like = 0.0f64;
                for ki in 0..k {
                    let mut err = 0.0f64;
                    for s in 0..t {
                        for c in 0..2 {
                            let d =
                                gt[(bi * t + s) * 2 + c] - traj[((bi * k + ki) * t + s) * 2 + c];
                            err += (avail[bi * t + s] * d * d) as f64;
                        }
                    }
                    let sd = sigma as f64;
                    like += (lg[ki] as f64).exp() / norm * (-err / (2.0 * sd * sd)).exp();
                }
                let want = -like.ln();
                assert!(
                    (got[bi] as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
                    "sigma {sigma}, sample {bi}: {} vs {want}",
                    got[bi]
                );
            }
        }
        let reference = crate::to_vec(motion_cnn_nll(
            from_host(gt.clone(), [b, t, 2], &device),
            from_host(traj.clone(), [b, k, t, 2], &device),
            from_host(logits.clone(), [b, k], &device),
            from_host(avail.clone(), [b, t], &device),
        ));
        assert_eq!(run(1.0), reference);
    }
}
