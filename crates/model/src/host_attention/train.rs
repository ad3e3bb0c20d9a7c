//! Multi-head attention from packed projections for training: the forward keeps the softmax
//! weights, the backward computes the gradients of the packed q / kv projections with the same
//! `gemm` calls and row loops as the inference kernels.
//!
//! Why: under autodiff the decomposed form (`heads` split, scale, `q·kᵀ`, bias add, softmax,
//! dropout, `p·v`, merge) records about ten ops whose forward and backward each allocate and
//! stream a `[B, H, Lq, Lk]` or `[B, H, L, dh]` tensor, and the split/merge copies and the
//! `slice` backward (a zero-filled full-size gradient per q, k, v column block) add more. Here one
//! node holds q, kv and the weights P, and the backward is, per (batch, head):
//!
//! ```text
//! Pd = P ⊙ M                       (M: the dropout mask, scaled by 1/keep; M = 1 without dropout)
//! dV = Pdᵀ dO
//! dP = (dO Vᵀ) ⊙ M
//! dS = P ⊙ (dP − rowsum(dP ⊙ P))   (the softmax backward)
//! dQ = scale · dS K,  dK = scale · dSᵀ Q
//! ```
//!
//! The dropout mask is not stored: both passes regenerate it from its seed
//! ([`crate::nn::fill_keep_mask`]). Rows without a finite logit have P = 0 (as in the inference
//! kernels), so they give 0 and pass no gradient, where PyTorch gives NaN.

use super::{Bias, BiasMode, Mat, merge_heads, softmax_row};
use crate::nn::{DropMask, fill_keep_mask};
use rayon::prelude::*;

/// Where the heads are in the packed projections: head `h` of the queries is columns
/// `q_col + h·dh ..` of `q`, its keys and values columns `k_col + h·dh ..` and `v_col + h·dh ..`
/// of `kv` (for self-attention `kv` is `q`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct PackedHeads {
    pub(crate) q_col: usize,
    pub(crate) k_col: usize,
    pub(crate) v_col: usize,
    pub(crate) heads: usize,
    pub(crate) dh: usize,
}

/// The shapes of one packed attention: q `[b, lq, cq]`, kv `[b, lk, ckv]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct PackedShapes {
    pub(crate) b: usize,
    pub(crate) lq: usize,
    pub(crate) cq: usize,
    pub(crate) lk: usize,
    pub(crate) ckv: usize,
}

impl PackedShapes {
    /// Panics (a caller's bug) unless every head's columns lie inside its projection.
    fn check(&self, at: &PackedHeads) {
        let width = at.heads * at.dh;
        assert!(
            at.q_col + width <= self.cq,
            "query heads exceed {} columns",
            self.cq
        );
        assert!(
            at.k_col + width <= self.ckv && at.v_col + width <= self.ckv,
            "key/value heads exceed {} columns",
            self.ckv
        );
    }
}

/// dst `[m, n]` (dense) = beta · op(a) · op(b), where op transposes when asked.
fn matmul_into(dst: &mut [f32], a: Mat, ta: bool, b: Mat, tb: bool, beta: f32) {
    let (m, ka, a_rs, a_cs) = if ta {
        (a.cols, a.rows, 1, a.rs as isize)
    } else {
        (a.rows, a.cols, a.rs as isize, 1)
    };
    let (kb, n, b_rs, b_cs) = if tb {
        (b.cols, b.rows, 1, b.rs as isize)
    } else {
        (b.rows, b.cols, b.rs as isize, 1)
    };
    assert_eq!(ka, kb, "inner dimensions disagree");
    assert!(dst.len() >= m * n, "destination too small");
    if m == 0 || n == 0 {
        return;
    }
    if ka == 0 {
        dst[..m * n].fill(0.0);
        return;
    }
    // SAFETY: `Mat::strided` checked that a and b lie inside their slices (a transposed view
    // reads the same elements), dst holds m·n values (checked above), and the strides passed
    // are exactly those layouts.
    unsafe {
        gemm::gemm(
            m,
            n,
            ka,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.ptr(),
            a_cs,
            a_rs,
            b.ptr(),
            b_cs,
            b_rs,
            0.0,
            beta,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The views of one (batch, head) pair: q `[lq, dh]`, k and v `[lk, dh]`.
fn pair_views<'a>(
    q: &'a [f32],
    kv: &'a [f32],
    sh: &PackedShapes,
    at: &PackedHeads,
    pair: usize,
) -> (Mat<'a>, Mat<'a>, Mat<'a>) {
    let (bi, hi) = (pair / at.heads, pair % at.heads);
    let qm = Mat::strided(
        q,
        bi * sh.lq * sh.cq + at.q_col + hi * at.dh,
        sh.cq,
        sh.lq,
        at.dh,
    );
    let base = bi * sh.lk * sh.ckv + hi * at.dh;
    let km = Mat::strided(kv, base + at.k_col, sh.ckv, sh.lk, at.dh);
    let vm = Mat::strided(kv, base + at.v_col, sh.ckv, sh.lk, at.dh);
    (qm, km, vm)
}

/// Training forward: the output `[b, lq, heads·dh]` and the softmax weights
/// `[b·heads, lq, lk]` before dropout (what the backward needs).
/// q: [b, lq, cq], kv: [b, lk, ckv] (`q` itself for self-attention), bias: broadcastable to
/// [b, heads, lq, lk], added to the logits.
pub(crate) fn forward(
    q: &[f32],
    kv: &[f32],
    sh: PackedShapes,
    at: PackedHeads,
    bias: Option<&Bias>,
    drop: Option<DropMask>,
) -> (Vec<f32>, Vec<f32>) {
    sh.check(&at);
    let (lq, lk, dh) = (sh.lq, sh.lk, at.dh);
    let pairs = sh.b * at.heads;
    let mut per_head = vec![0f32; pairs * lq * dh];
    let mut weights = vec![0f32; pairs * lq * lk];
    let scale = 1.0 / (dh as f32).sqrt();
    if lq * lk * dh > 0 {
        per_head
            .par_chunks_mut(lq * dh)
            .zip(weights.par_chunks_mut(lq * lk))
            .enumerate()
            .for_each_init(
                || vec![0f32; if drop.is_some() { lq * lk } else { 0 }],
                |dropped, (pair, (o, p))| {
                    let (qm, km, vm) = pair_views(q, kv, &sh, &at, pair);
                    let (bi, hi) = (pair / at.heads, pair % at.heads);
                    matmul_into(p, qm, false, km, true, scale);
                    for i in 0..lq {
                        let row = bias.map(|bs| bs.row(bi, hi, i));
                        softmax_row(&mut p[i * lk..(i + 1) * lk], row, BiasMode::Add);
                    }
                    let w: &[f32] = match drop {
                        Some(m) => {
                            fill_keep_mask(m, pair * lq * lk, dropped);
                            for (d, &x) in dropped.iter_mut().zip(p.iter()) {
                                *d *= x;
                            }
                            dropped
                        }
                        None => p,
                    };
                    matmul_into(o, Mat::dense(w, lq, lk), false, vm, false, 1.0);
                },
            );
    }
    (merge_heads(&per_head, sh.b, at.heads, lq, dh), weights)
}

/// The gradients of one pair: dq `[lq, dh]`, dk and dv `[lk, dh]`.
type PairGrads = (Vec<f32>, Vec<f32>, Vec<f32>);

/// Training backward: the gradients of q `[b, lq, cq]` and kv `[b, lk, ckv]` (zero in the
/// columns no head reads), given the forward's weights and the output gradient
/// `[b, lq, heads·dh]`. With `same` (self-attention: kv is q) both land in the first result
/// and the second is empty.
#[allow(clippy::too_many_arguments)]
pub(crate) fn backward(
    q: &[f32],
    kv: &[f32],
    weights: &[f32],
    grad: &[f32],
    sh: PackedShapes,
    at: PackedHeads,
    drop: Option<DropMask>,
    same: bool,
) -> (Vec<f32>, Vec<f32>) {
    sh.check(&at);
    let (lq, lk, dh) = (sh.lq, sh.lk, at.dh);
    let width = at.heads * dh;
    let pairs = sh.b * at.heads;
    assert_eq!(weights.len(), pairs * lq * lk, "attention weights");
    assert_eq!(grad.len(), sh.b * lq * width, "output gradient");
    let scale = 1.0 / (dh as f32).sqrt();
    let per_pair: Vec<PairGrads> = (0..pairs)
        .into_par_iter()
        .map_init(
            || (vec![0f32; lq * lk], vec![0f32; lq * lk]),
            |(mask, ds), pair| {
                let (qm, km, vm) = pair_views(q, kv, &sh, &at, pair);
                let (bi, hi) = (pair / at.heads, pair % at.heads);
                let p = &weights[pair * lq * lk..(pair + 1) * lq * lk];
                let go = Mat::strided(grad, bi * lq * width + hi * dh, width, lq, dh);
                let (mut dq, mut dk, mut dv) = (
                    vec![0f32; lq * dh],
                    vec![0f32; lk * dh],
                    vec![0f32; lk * dh],
                );
                if lq * lk * dh == 0 {
                    return (dq, dk, dv);
                }
                // dV = Pdᵀ dO, with Pd = P ⊙ M built in `ds` (free until dP).
                let pd: &[f32] = match drop {
                    Some(m) => {
                        fill_keep_mask(m, pair * lq * lk, mask);
                        for ((d, &x), &k) in ds.iter_mut().zip(p).zip(mask.iter()) {
                            *d = x * k;
                        }
                        ds
                    }
                    None => p,
                };
                matmul_into(&mut dv, Mat::dense(pd, lq, lk), true, go, false, 1.0);
                // dP = (dO Vᵀ) ⊙ M, then dS = P ⊙ (dP − rowsum(dP ⊙ P)) in place.
                matmul_into(ds, go, false, vm, true, 1.0);
                if drop.is_some() {
                    for (d, &k) in ds.iter_mut().zip(mask.iter()) {
                        *d *= k;
                    }
                }
                for (drow, prow) in ds.chunks_exact_mut(lk).zip(p.chunks_exact(lk)) {
                    let delta: f32 = drow.iter().zip(prow).map(|(&d, &x)| d * x).sum();
                    for (d, &x) in drow.iter_mut().zip(prow) {
                        *d = x * (*d - delta);
                    }
                }
                let dsm = Mat::dense(ds, lq, lk);
                matmul_into(&mut dq, dsm, false, km, false, scale);
                matmul_into(&mut dk, dsm, true, qm, false, scale);
                (dq, dk, dv)
            },
        )
        .collect();
    let mut gq = vec![0f32; sh.b * lq * sh.cq];
    let mut gkv = if same {
        Vec::new()
    } else {
        vec![0f32; sh.b * lk * sh.ckv]
    };
    for (pair, (dq, dk, dv)) in per_pair.iter().enumerate() {
        let (bi, hi) = (pair / at.heads, pair % at.heads);
        let col = hi * dh;
        for i in 0..lq {
            let dst = (bi * lq + i) * sh.cq + at.q_col + col;
            add_into(&mut gq[dst..dst + dh], &dq[i * dh..(i + 1) * dh]);
        }
        let (target, stride) = if same {
            (&mut gq, sh.cq)
        } else {
            (&mut gkv, sh.ckv)
        };
        for j in 0..lk {
            let row = (bi * lk + j) * stride;
            // Added, not copied: with self-attention, blocks that share columns sum their
            // gradients.
            let (k_at, v_at) = (row + at.k_col + col, row + at.v_col + col);
            add_into(&mut target[k_at..k_at + dh], &dk[j * dh..(j + 1) * dh]);
            add_into(&mut target[v_at..v_at + dh], &dv[j * dh..(j + 1) * dh]);
        }
    }
    (gq, gkv)
}

/// dst += src, elementwise.
fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}
