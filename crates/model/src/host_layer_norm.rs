//! Layer normalisation over the last axis for the training op of [`crate::nn::LayerNorm`]
//! (forward keeping each row's mean and 1/σ, backward), on host f32 rows.
//!
//! Why not burn's decomposed form: besides its ten elementwise passes and their backward
//! nodes, its γ and β gradients are column sums over every row of the batch accumulated in
//! f32, and those sums cancel (a LayerNorm weight's gradient is small next to its terms). In
//! the `b-grads` fixture the LayerNorm weights were the worst gradient norms. Here the column
//! sums are accumulated in f64, in a fixed order whatever the thread count.
//!
//! Allows `unsafe` only through [`crate::host_math::vectorised`] (run-time CPU dispatch).
#![allow(unsafe_code)]

use crate::host_math::vectorised;
use rayon::prelude::*;

/// Rows per parallel task (a fixed split, so the f64 column sums are added in one order).
const ROWS_PER_TASK: usize = 64;

/// Independent accumulators of the row reductions (float folds are not reassociated by the
/// compiler; one AVX-512 register of f32).
const LANES: usize = 16;

/// Σ f(a[j], b[j], c[j]) over a row (three slices of one length) by [`LANES`] accumulators,
/// then the tail in order. By iterators: indexing through a closure kept these loops scalar
/// (the forward ran ~3× slower per row than burn's row kernel).
#[inline(always)]
fn lane_sum_of3([a, b, c]: [&[f32]; 3], f: impl Fn(f32, f32, f32) -> f32) -> f32 {
    let mut acc = [0f32; LANES];
    let (ca, cb, cc) = (
        a.chunks_exact(LANES),
        b.chunks_exact(LANES),
        c.chunks_exact(LANES),
    );
    let tail = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .zip(cc.remainder());
    let tail: f32 = tail.map(|((&a, &b), &c)| f(a, b, c)).sum();
    for ((a, b), c) in ca.zip(cb).zip(cc) {
        for (acc, ((&a, &b), &c)) in acc.iter_mut().zip(a.iter().zip(b).zip(c)) {
            *acc += f(a, b, c);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// [`lane_sum_of3`] of one slice.
#[inline(always)]
fn lane_sum_of(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    lane_sum_of3([x, x, x], |v, _, _| f(v))
}

/// Per-row statistics: `[mean, 1/√(var + eps)]` for each row.
pub(crate) const STATS: usize = 2;

/// y = (x − mean)·rstd·γ + β per row of width `gamma.len()`, the rows' (mean, rstd) in `stats`
/// (rstd = 1/√(var + eps), var the biased two-pass variance, as PyTorch).
/// x, y: [R, D], gamma, beta: [D], stats: [R, 2]
pub(crate) fn forward(x: &[f32], gamma: &[f32], beta: &[f32], eps: f32) -> (Vec<f32>, Vec<f32>) {
    let d = gamma.len();
    assert!(
        d > 0 && beta.len() == d && x.len().is_multiple_of(d),
        "layer norm shapes"
    );
    let rows = x.len() / d;
    let (mut y, mut stats) = (crate::parallel::zeros(x.len()), vec![0f32; rows * STATS]);
    y.par_chunks_mut(ROWS_PER_TASK * d)
        .zip(stats.par_chunks_mut(ROWS_PER_TASK * STATS))
        .zip(x.par_chunks(ROWS_PER_TASK * d))
        .for_each(|((y, stats), x)| forward_rows(x, gamma, beta, eps, y, stats));
    (y, stats)
}

vectorised! {
    fn forward_rows(
        x: &[f32],
        gamma: &[f32],
        beta: &[f32],
        eps: f32,
        y: &mut [f32],
        stats: &mut [f32],
    ) {
        let d = gamma.len();
        for ((x, y), st) in x
            .chunks_exact(d)
            .zip(y.chunks_exact_mut(d))
            .zip(stats.chunks_exact_mut(STATS))
        {
            let mean = lane_sum_of(x, |v| v) / d as f32;
            let var = lane_sum_of(x, |v| (v - mean) * (v - mean)) / d as f32;
            let rstd = 1.0 / (var + eps).sqrt();
            for (((y, &x), &g), &b) in y.iter_mut().zip(x).zip(gamma).zip(beta) {
                *y = (x - mean) * rstd * g + b;
            }
            st[0] = mean;
            st[1] = rstd;
        }
    }
}

/// The gradients of [`forward`] from `dy`: (dx [R, D], dγ [D], dβ [D]). With x̂ the normalised
/// row and g = dy·γ: dx = rstd·(g − mean(g) − x̂·mean(g·x̂)); dγ = Σ_rows dy·x̂, dβ = Σ_rows dy
/// (in f64).
pub(crate) fn backward(
    x: &[f32],
    gamma: &[f32],
    stats: &[f32],
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let d = gamma.len();
    assert!(
        d > 0
            && x.len().is_multiple_of(d)
            && dy.len() == x.len()
            && stats.len() == x.len() / d * STATS,
        "layer norm gradient shapes"
    );
    let mut dx = crate::parallel::zeros(x.len());
    // One (dγ, dβ) partial per task, in task order.
    let partials: Vec<Vec<f64>> = dx
        .par_chunks_mut(ROWS_PER_TASK * d)
        .zip(x.par_chunks(ROWS_PER_TASK * d))
        .zip(dy.par_chunks(ROWS_PER_TASK * d))
        .zip(stats.par_chunks(ROWS_PER_TASK * STATS))
        .map(|(((dx, x), dy), stats)| {
            let mut sums = vec![0f64; 2 * d];
            backward_rows(x, gamma, stats, dy, dx, &mut sums);
            sums
        })
        .collect();
    let mut sums = vec![0f64; 2 * d];
    for p in &partials {
        for (s, v) in sums.iter_mut().zip(p) {
            *s += v;
        }
    }
    let (dgamma, dbeta) = sums.split_at(d);
    let f32s = |v: &[f64]| v.iter().map(|&s| s as f32).collect();
    (dx, f32s(dgamma), f32s(dbeta))
}

vectorised! {
    /// `sums`: [dγ (D) | dβ (D)], added to.
    fn backward_rows(
        x: &[f32],
        gamma: &[f32],
        stats: &[f32],
        dy: &[f32],
        dx: &mut [f32],
        sums: &mut [f64],
    ) {
        let d = gamma.len();
        let (dgamma, dbeta) = sums.split_at_mut(d);
        let inv_d = 1.0 / d as f32;
        for (((x, dy), dx), st) in x
            .chunks_exact(d)
            .zip(dy.chunks_exact(d))
            .zip(dx.chunks_exact_mut(d))
            .zip(stats.chunks_exact(STATS))
        {
            let (mean, rstd) = (st[0], st[1]);
            let xhat = |x: f32| (x - mean) * rstd;
            let mean_g = lane_sum_of3([dy, gamma, x], |dy, g, _| dy * g) * inv_d;
            let mean_gx = lane_sum_of3([dy, gamma, x], |dy, g, x| dy * g * xhat(x)) * inv_d;
            let grads = dx.iter_mut().zip(dgamma.iter_mut()).zip(dbeta.iter_mut());
            for (((dx, dg), db), ((&x, &dy), &g)) in grads.zip(x.iter().zip(dy).zip(gamma)) {
                let xh = xhat(x);
                *dx = rstd * (dy * g - mean_g - xh * mean_gx);
                *dg += (dy * xh) as f64;
                *db += dy as f64;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same formulas in f64: (y, dx, dγ, dβ).
    fn reference(x: &[f32], gamma: &[f32], beta: &[f32], dy: &[f32], eps: f64) -> [Vec<f64>; 4] {
        let d = gamma.len();
        let (mut y, mut dx) = (vec![], vec![]);
        let (mut dg, mut db) = (vec![0f64; d], vec![0f64; d]);
        for (x, dy) in x.chunks(d).zip(dy.chunks(d)) {
            let mean = x.iter().map(|&v| v as f64).sum::<f64>() / d as f64;
            let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / d as f64;
            let rstd = 1.0 / (var + eps).sqrt();
            let xh: Vec<f64> = x.iter().map(|&v| (v as f64 - mean) * rstd).collect();
            let g: Vec<f64> = (0..d).map(|j| dy[j] as f64 * gamma[j] as f64).collect();
            let mg = g.iter().sum::<f64>() / d as f64;
            let mgx = (0..d).map(|j| g[j] * xh[j]).sum::<f64>() / d as f64;
            for j in 0..d {
                y.push(xh[j] * gamma[j] as f64 + beta[j] as f64);
                dx.push(rstd * (g[j] - mg - xh[j] * mgx));
                dg[j] += dy[j] as f64 * xh[j];
                db[j] += dy[j] as f64;
            }
        }
        [y, dx, dg, db]
    }

    #[test]
    fn forward_and_backward_match_f64_formulas() {
        // Widths with and without a lane tail; row counts below, at and across a task.
        for (rows, d) in [(1, 5), (3, 16), (64, 128), (130, 37)] {
            let x: Vec<f32> = (0..rows * d)
                .map(|i| (i as f32 * 0.37).sin() * 3.0 + (i / d) as f32 * 0.5)
                .collect();
            let dy: Vec<f32> = (0..rows * d).map(|i| (i as f32 * 0.11).cos()).collect();
            let gamma: Vec<f32> = (0..d).map(|j| 0.5 + j as f32 * 0.03).collect();
            let beta: Vec<f32> = (0..d).map(|j| j as f32 * -0.01).collect();
            let (y, stats) = forward(&x, &gamma, &beta, 1e-5);
            let (dx, dg, db) = backward(&x, &gamma, &stats, &dy);
            let want = reference(&x, &gamma, &beta, &dy, 1e-5);
            for (k, (got, what)) in [(&y, "y"), (&dx, "dx"), (&dg, "dgamma"), (&db, "dbeta")]
                .into_iter()
                .enumerate()
            {
                let scale = want[k].iter().fold(1f64, |m, v| m.max(v.abs()));
                for (i, (&g, &w)) in got.iter().zip(&want[k]).enumerate() {
                    assert!(
                        (g as f64 - w).abs() <= 1e-5 * scale,
                        "[{rows}, {d}] {what}[{i}]: {g} vs {w}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_constant_row_normalises_to_beta_with_finite_gradients() {
        let d = 8;
        let x = vec![3.25f32; d];
        let gamma = vec![2.0f32; d];
        let beta: Vec<f32> = (0..d).map(|j| j as f32).collect();
        let (y, stats) = forward(&x, &gamma, &beta, 1e-5);
        assert_eq!(y, beta);
        let (dx, dg, db) = backward(&x, &gamma, &stats, &vec![1.0; d]);
        assert!(dx.iter().chain(&dg).all(|v| v.is_finite() && *v == 0.0));
        assert_eq!(db, vec![1.0; d]);
    }
}
