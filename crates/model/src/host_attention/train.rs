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
//! Model A's block-local attention ([`block_local_forward`], [`block_local_backward`]) is the
//! same per window, over the `3s` look-around keys, with the `masked_fill`-form mask: a blocked
//! logit is replaced by a constant, so it passes no gradient (dS is zeroed there).
//!
//! Model B's `LocalMHA` ([`local_mha_forward`], [`local_mha_backward`]) adds the rotary
//! embedding: the backward rotates dQ and dK back with the transposed rotation.
//!
//! The dropout mask is not stored: both passes regenerate it from its seed
//! ([`crate::dropout_mask::fill_keep_mask`]). Rows without a finite logit have P = 0 (as in the inference
//! kernels), so they give 0 and pass no gradient, where PyTorch gives NaN.

#[cfg(target_arch = "x86_64")]
use super::local_window16;
use super::{
    Bias, BiasMode, LocalMhaDims, Mat, RopeTables, local_mha_in_registers, local_mha_rows,
    local_mha_windows, look_around_rows, merge_heads, softmax_row,
};
use crate::dropout_mask::{DropMask, fill_keep_mask};
use crate::parallel::zeros;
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

impl PackedHeads {
    /// Self-attention from one packed qkv projection `[.., 3d]` (q | k | v).
    pub(crate) fn self_attention(d: usize, heads: usize) -> Self {
        Self {
            q_col: 0,
            k_col: d,
            v_col: 2 * d,
            heads,
            dh: d / heads,
        }
    }

    /// Cross-attention: queries `[.., d]`, packed keys and values `[.., 2d]` (k | v).
    pub(crate) fn cross_attention(d: usize, heads: usize) -> Self {
        Self {
            q_col: 0,
            k_col: 0,
            v_col: d,
            heads,
            dh: d / heads,
        }
    }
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
    let n = if tb { b.rows } else { b.cols };
    matmul_rows_into((dst, n), a, ta, b, tb, beta);
}

/// [`matmul_into`] into rows `dst_rs` apart (a column block of a wider matrix).
fn matmul_rows_into(
    (dst, dst_rs): (&mut [f32], usize),
    a: Mat,
    ta: bool,
    b: Mat,
    tb: bool,
    beta: f32,
) {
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
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        dst_rs >= n && dst.len() >= (m - 1) * dst_rs + n,
        "destination too small"
    );
    if ka == 0 {
        for row in 0..m {
            dst[row * dst_rs..row * dst_rs + n].fill(0.0);
        }
        return;
    }
    // SAFETY: `Mat::strided` checked that a and b lie inside their slices (a transposed view
    // reads the same elements), dst holds m rows of n values dst_rs apart (checked above), and
    // the strides passed are exactly those layouts.
    unsafe {
        gemm::gemm(
            m,
            n,
            ka,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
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
    // (the weights run to ~70 MB in model B's decoders: filled on every core)
    let mut per_head = zeros(pairs * lq * dh);
    let mut weights = zeros(pairs * lq * lk);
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
                        softmax_row::<true>(&mut p[i * lk..(i + 1) * lk], row, BiasMode::Add);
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
                softmax_backward(ds, p, lk, |_| None);
                let dsm = Mat::dense(ds, lq, lk);
                matmul_into(&mut dq, dsm, false, km, false, scale);
                matmul_into(&mut dk, dsm, true, qm, false, scale);
                (dq, dk, dv)
            },
        )
        .collect();
    // Each batch row's gradients sum its own heads' pairs: one task per batch row (with the
    // zero fill), so this assembly runs on every core.
    let mut gq = zeros(sh.b * lq * sh.cq);
    let mut gkv = if same {
        Vec::new()
    } else {
        zeros(sh.b * lk * sh.ckv)
    };
    let assemble = |bi: usize, gq: &mut [f32], mut gkv: Option<&mut [f32]>| {
        for hi in 0..at.heads {
            let (dq, dk, dv) = &per_pair[bi * at.heads + hi];
            let col = hi * dh;
            for i in 0..lq {
                let dst = i * sh.cq + at.q_col + col;
                add_into(&mut gq[dst..dst + dh], &dq[i * dh..(i + 1) * dh]);
            }
            let (target, stride) = match gkv.as_deref_mut() {
                Some(t) => (t, sh.ckv),
                None => (&mut gq[..], sh.cq),
            };
            for j in 0..lk {
                let row = j * stride;
                // Added, not copied: with self-attention, blocks that share columns sum their
                // gradients.
                let (k_at, v_at) = (row + at.k_col + col, row + at.v_col + col);
                add_into(&mut target[k_at..k_at + dh], &dk[j * dh..(j + 1) * dh]);
                add_into(&mut target[v_at..v_at + dh], &dv[j * dh..(j + 1) * dh]);
            }
        }
    };
    if lq * sh.cq > 0 {
        if same {
            gq.par_chunks_mut(lq * sh.cq)
                .enumerate()
                .for_each(|(bi, g)| assemble(bi, g, None));
        } else if lk * sh.ckv > 0 {
            // (without keys every gradient is 0)
            gq.par_chunks_mut(lq * sh.cq)
                .zip(gkv.par_chunks_mut(lk * sh.ckv))
                .enumerate()
                .for_each(|(bi, (g, kv))| assemble(bi, g, Some(kv)));
        }
    }
    (gq, gkv)
}

/// In place, row by row: dS = P ⊙ (dP − rowsum(dP ⊙ P)), the softmax backward, with dP in
/// `ds` and the weights P in `p`, rows of `cols`. `replaced(i)`: the `masked_fill`-form mask
/// row of row i (a non-zero entry replaced its logit by a constant, which passes no gradient).
///
/// The row sum and the difference are taken in f64: where a row's weights are nearly one-hot,
/// dP − rowsum cancels almost completely and its f32 rounding was the float32 noise of the
/// whole step. Measured on `b-grads` under 12 one-ulp perturbations of the weights, the worst
/// gradient-norm error fell from 3.0e-5 – 3.8e-4 (f32 sums) to 1.2e-5 – 7.2e-5.
fn softmax_backward<'a>(
    ds: &mut [f32],
    p: &[f32],
    cols: usize,
    replaced: impl Fn(usize) -> Option<&'a [f32]>,
) {
    for (i, (drow, prow)) in ds
        .chunks_exact_mut(cols)
        .zip(p.chunks_exact(cols))
        .enumerate()
    {
        softmax_backward_row(drow, prow, replaced(i));
    }
}

/// f64 accumulators of [`softmax_backward_row`]'s sum (one AVX-512 register of f64).
const SUM_LANES: usize = 8;

crate::host_math::vectorised! {
    /// One row of [`softmax_backward`]. The f64 sum runs over [`SUM_LANES`] accumulators
    /// (then the rest in order): a strict sequential f64 fold does not vectorise, and f64's
    /// rounding in any order stays far below the f32 results'.
    fn softmax_backward_row(drow: &mut [f32], prow: &[f32], mask: Option<&[f32]>) {
        let mut lanes = [0f64; SUM_LANES];
        let mut chunks = drow.chunks_exact(SUM_LANES).zip(prow.chunks_exact(SUM_LANES));
        for (g, x) in &mut chunks {
            for ((a, &g), &x) in lanes.iter_mut().zip(g).zip(x) {
                *a += g as f64 * x as f64;
            }
        }
        let whole = drow.len() / SUM_LANES * SUM_LANES;
        let rest: f64 = drow[whole..]
            .iter()
            .zip(&prow[whole..])
            .map(|(&g, &x)| g as f64 * x as f64)
            .sum();
        let delta = lanes.iter().sum::<f64>() + rest;
        let ds = |g: f32, x: f32| (x as f64 * (g as f64 - delta)) as f32;
        match mask {
            Some(mask) => {
                for ((g, &x), &m) in drow.iter_mut().zip(prow).zip(mask) {
                    *g = if m == 0.0 { ds(*g, x) } else { 0.0 };
                }
            }
            None => {
                for (g, &x) in drow.iter_mut().zip(prow) {
                    *g = ds(*g, x);
                }
            }
        }
    }
}

/// The windows whose look-around holds window `src` (of `w`), as (part, window): part `p` of
/// window `src + 1 - p`. Their look-around gradients sum into `src`'s.
fn look_around_holders(src: usize, w: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..3).filter_map(move |part| {
        (src + 1)
            .checked_sub(part)
            .filter(|&wi| wi < w)
            .map(|wi| (part, wi))
    })
}

/// dst += src, elementwise.
fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

/// Model A's block-local attention, training forward: the output `[b, w·s, d]` and the
/// softmax weights `[b·w, s, 3s]`. Windows of `s` queries attend to the `3s` keys of their
/// own and both neighbouring windows (`pad` outside the sequence); `mask` `[b, w, 3s]` replaces
/// a logit wherever it is non-zero.
/// q, k, v: [b, w·s, d]
pub(crate) fn block_local_forward(
    [q, k, v]: [&[f32]; 3],
    mask: &[f32],
    [b, w, s, d]: [usize; 4],
    pad: f32,
) -> (Vec<f32>, Vec<f32>) {
    let windows = b * w;
    assert!(q.len() == windows * s * d && k.len() == q.len() && v.len() == q.len());
    assert_eq!(mask.len(), windows * 3 * s, "mask");
    let mut out = zeros(windows * s * d);
    let mut weights = zeros(windows * s * 3 * s);
    let scale = 1.0 / (d as f32).sqrt();
    if s * d > 0 {
        out.par_chunks_mut(s * d)
            .zip(weights.par_chunks_mut(s * 3 * s))
            .enumerate()
            .for_each_init(
                || (vec![0f32; 3 * s * d], vec![0f32; 3 * s * d]),
                |(ks, vs), (win, (o, p))| {
                    let (bi, wi) = (win / w, win % w);
                    look_around_rows(k, [bi, wi, w, s, d], pad, ks);
                    look_around_rows(v, [bi, wi, w, s, d], pad, vs);
                    let qm = Mat::dense(&q[win * s * d..(win + 1) * s * d], s, d);
                    matmul_into(p, qm, false, Mat::dense(ks, 3 * s, d), true, scale);
                    let row = &mask[win * 3 * s..(win + 1) * 3 * s];
                    for i in 0..s {
                        softmax_row::<true>(
                            &mut p[i * 3 * s..(i + 1) * 3 * s],
                            Some(row),
                            BiasMode::Replace,
                        );
                    }
                    matmul_into(
                        o,
                        Mat::dense(p, s, 3 * s),
                        false,
                        Mat::dense(vs, 3 * s, d),
                        false,
                        1.0,
                    );
                },
            );
    }
    (out, weights)
}

/// Model A's block-local attention, training backward: the gradients of q, k and v
/// `[b, w·s, d]` given the forward's weights and the output gradient `[b, w·s, d]`. The
/// look-around gradients of each window are summed back into the three windows they came
/// from (the `pad` rows are constants).
pub(crate) fn block_local_backward(
    [q, k, v]: [&[f32]; 3],
    mask: &[f32],
    weights: &[f32],
    grad: &[f32],
    [b, w, s, d]: [usize; 4],
    pad: f32,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let windows = b * w;
    let (rows, la) = (s * d, 3 * s * d);
    assert!(grad.len() == windows * rows && weights.len() == windows * s * 3 * s);
    let scale = 1.0 / (d as f32).sqrt();
    let mut gq = zeros(windows * rows);
    // Per window: the gradients of its look-around keys and values, [3s, d] each.
    let mut gk_la = zeros(windows * la);
    let mut gv_la = zeros(windows * la);
    if rows > 0 {
        gq.par_chunks_mut(rows)
            .zip(gk_la.par_chunks_mut(la))
            .zip(gv_la.par_chunks_mut(la))
            .enumerate()
            .for_each_init(
                || (vec![0f32; la], vec![0f32; la], vec![0f32; s * 3 * s]),
                |(ks, vs, ds), (win, ((dq, dk), dv))| {
                    let (bi, wi) = (win / w, win % w);
                    look_around_rows(k, [bi, wi, w, s, d], pad, ks);
                    look_around_rows(v, [bi, wi, w, s, d], pad, vs);
                    let p = &weights[win * s * 3 * s..(win + 1) * s * 3 * s];
                    let go = Mat::dense(&grad[win * rows..(win + 1) * rows], s, d);
                    let (km, vm) = (Mat::dense(ks, 3 * s, d), Mat::dense(vs, 3 * s, d));
                    matmul_into(dv, Mat::dense(p, s, 3 * s), true, go, false, 1.0);
                    matmul_into(ds, go, false, vm, true, 1.0);
                    let row = &mask[win * 3 * s..(win + 1) * 3 * s];
                    softmax_backward(ds, p, 3 * s, |_| Some(row));
                    let dsm = Mat::dense(ds, s, 3 * s);
                    let qm = Mat::dense(&q[win * rows..(win + 1) * rows], s, d);
                    matmul_into(dq, dsm, false, km, false, scale);
                    matmul_into(dk, dsm, true, qm, false, scale);
                },
            );
    }
    // Each window sums the look-around gradients of the windows that hold it.
    let gather = |la_grads: &[f32]| {
        let mut g = zeros(windows * rows);
        if rows > 0 {
            g.par_chunks_mut(rows).enumerate().for_each(|(win, dst)| {
                let (bi, src) = (win / w, win % w);
                for (part, wi) in look_around_holders(src, w) {
                    let from = (bi * w + wi) * la + part * rows;
                    add_into(dst, &la_grads[from..from + rows]);
                }
            });
        }
        g
    };
    let (gk, gv) = (gather(&gk_la), gather(&gv_la));
    (gq, gk, gv)
}

/// Model B's `LocalMHA` (see [`super::local_mha_attention`]), training forward: the output
/// `[b, w·s, d]` and the softmax weights `[b·w·heads, s·3s]` (window-major, in the layout of
/// `super::local_mha_windows`, which both passes share).
/// qkv: [b, w·s, 3d], mask: [b, 1, w, s, 3s] (replaces a logit wherever non-zero),
/// inv_freq: [dh/2]
pub(crate) fn local_mha_forward(
    qkv: &[f32],
    mask: &[f32],
    dims: [usize; 4],
    heads: usize,
    inv_freq: &[f32],
    pad: f32,
) -> (Vec<f32>, Vec<f32>) {
    let in_registers = local_mha_in_registers(dims[3] / heads, dims[2]);
    local_mha_forward_in(in_registers, qkv, mask, dims, heads, inv_freq, pad)
}

/// [`local_mha_forward`] in the register kernels or not (they must take the sizes).
pub(super) fn local_mha_forward_in(
    in_registers: bool,
    qkv: &[f32],
    mask: &[f32],
    [b, w, s, d]: [usize; 4],
    heads: usize,
    inv_freq: &[f32],
    pad: f32,
) -> (Vec<f32>, Vec<f32>) {
    let dh = d / heads;
    assert!(
        dh <= super::MAX_LOCAL_HEAD_WIDTH && 2 * inv_freq.len() == dh,
        "head width {dh}"
    );
    assert!(
        qkv.len() == b * w * s * 3 * d && mask.len() == b * w * s * 3 * s,
        "LocalMHA shapes"
    );
    let rope = RopeTables::new(inv_freq, dh, 3 * s);
    let mut weights = zeros(b * w * heads * s * 3 * s);
    let out = local_mha_windows::<true>(
        qkv,
        mask,
        [b, w, s, d],
        heads,
        (&rope, pad),
        in_registers,
        Some(&mut weights),
    );
    (out, weights)
}

/// Model B's `LocalMHA`, training backward: the gradient of the packed qkv `[b, w·s, 3d]`
/// given the forward's weights and the output gradient `[b, w·s, d]`. One task per (batch,
/// window) for all heads, as the forward.
#[allow(clippy::too_many_arguments)]
pub(crate) fn local_mha_backward(
    qkv: &[f32],
    mask: &[f32],
    weights: &[f32],
    grad: &[f32],
    dims: [usize; 4],
    heads: usize,
    inv_freq: &[f32],
    pad: f32,
) -> Vec<f32> {
    let in_registers = local_mha_in_registers(dims[3] / heads, dims[2]);
    local_mha_backward_in(
        in_registers,
        [qkv, mask, weights, grad],
        dims,
        heads,
        inv_freq,
        pad,
    )
}

/// [`local_mha_backward`] in the register kernels or not (as the forward ran).
fn local_mha_backward_in(
    in_registers: bool,
    [qkv, mask, weights, grad]: [&[f32]; 4],
    [b, w, s, d]: [usize; 4],
    heads: usize,
    inv_freq: &[f32],
    pad: f32,
) -> Vec<f32> {
    let dh = d / heads;
    let n = w * s;
    let windows = b * w;
    let block = s * 3 * s;
    assert!(
        dh <= super::MAX_LOCAL_HEAD_WIDTH && 2 * inv_freq.len() == dh,
        "head width {dh}"
    );
    assert!(
        weights.len() == windows * heads * block
            && grad.len() == b * n * d
            && qkv.len() == b * n * 3 * d
            && mask.len() == windows * block,
        "LocalMHA shapes"
    );
    let rope = RopeTables::new(inv_freq, dh, 3 * s);
    let dims = LocalMhaDims { w, s, d };
    let scale = 1.0 / (dh as f32).sqrt();
    assert!(
        !in_registers || local_mha_in_registers(dh, s),
        "the register kernels do not take heads of {dh} and windows of {s} here"
    );
    let (rows, la) = (s * d, 3 * s * d);
    // Per window, all heads side by side: dq [s, d] and the look-around dk, dv [3s, d].
    let mut gq = zeros(windows * rows);
    let mut gk_la = zeros(windows * la);
    let mut gv_la = zeros(windows * la);
    if rows > 0 {
        gq.par_chunks_mut(rows)
            .zip(gk_la.par_chunks_mut(la))
            .zip(gv_la.par_chunks_mut(la))
            .enumerate()
            .for_each_init(
                || {
                    (
                        vec![0f32; rows],
                        vec![0f32; la],
                        vec![0f32; la],
                        vec![0f32; 2 * block],
                    )
                },
                |(qs, ks, vs, scratch), (win, ((dq, dk), dv))| {
                    let (bi, wi) = (win / w, win % w);
                    let consts = [scale, pad];
                    local_mha_rows(qkv, [bi, wi], dims, consts, (&rope, heads), [qs, ks, vs]);
                    let p = &weights[win * heads * block..(win + 1) * heads * block];
                    let go = &grad[(bi * n + wi * s) * d..(bi * n + wi * s + s) * d];
                    let masks = &mask[win * block..(win + 1) * block];
                    let grads = [&mut dq[..], &mut dk[..], &mut dv[..]];
                    if in_registers {
                        // SAFETY: `local_mha_in_registers` (asserted above) checked that the CPU
                        // supports AVX-512F (it is false on other architectures).
                        #[cfg(target_arch = "x86_64")]
                        unsafe {
                            local_window16::attend_backward(
                                [qs, ks, vs],
                                go,
                                p,
                                masks,
                                d,
                                scratch,
                                grads,
                            );
                        }
                    } else {
                        let sizes = [s, d, dh];
                        local_mha_window_backward(
                            [qs, ks, vs],
                            go,
                            p,
                            masks,
                            sizes,
                            scratch,
                            grads,
                        );
                    }
                    // Back through the rotations; the queries were scaled before theirs.
                    rope.rotate_heads_transposed(dq, 2 * s, heads);
                    for x in dq.iter_mut() {
                        *x *= scale;
                    }
                    rope.rotate_heads_transposed(dk, 0, heads);
                },
            );
    }
    // Assemble [b, n, 3d] by windows of tokens: queries from their own window, keys and values
    // summed over the three windows whose look-around holds them (part p of window src + 1 - p).
    let c3 = 3 * d;
    let mut out = zeros(b * n * c3);
    if s * c3 > 0 {
        out.par_chunks_mut(s * c3)
            .enumerate()
            .for_each(|(win, dst)| {
                let (bi, src) = (win / w, win % w);
                for (i, row) in dst.chunks_exact_mut(c3).enumerate() {
                    row[..d].copy_from_slice(&gq[win * rows + i * d..][..d]);
                }
                for (part, wi) in look_around_holders(src, w) {
                    let from = (bi * w + wi) * la + part * rows;
                    for (i, row) in dst.chunks_exact_mut(c3).enumerate() {
                        let r = from + i * d..from + (i + 1) * d;
                        add_into(&mut row[d..2 * d], &gk_la[r.clone()]);
                        add_into(&mut row[2 * d..], &gv_la[r]);
                    }
                }
            });
    }
    out
}

/// The `gemm` form of [`local_window16::attend_backward`] for other sizes: one window, all
/// heads, the weights `[heads, s, 3s]` row-major; `scratch` holds `s·3s` values.
/// q, go, dq: [s, d]; k, v, dk, dv: [3s, d]; mask: [s, 3s]
fn local_mha_window_backward(
    [q, k, v]: [&[f32]; 3],
    go: &[f32],
    weights: &[f32],
    mask: &[f32],
    [s, d, dh]: [usize; 3],
    ds: &mut [f32],
    [dq, dk, dv]: [&mut [f32]; 3],
) {
    let block = s * 3 * s;
    let ds = &mut ds[..block];
    for h in 0..d / dh {
        let col = h * dh;
        let (qm, km, vm) = (
            Mat::strided(q, col, d, s, dh),
            Mat::strided(k, col, d, 3 * s, dh),
            Mat::strided(v, col, d, 3 * s, dh),
        );
        let gom = Mat::strided(go, col, d, s, dh);
        let p = &weights[h * block..(h + 1) * block];
        let pm = Mat::dense(p, s, 3 * s);
        matmul_rows_into((&mut dv[col..], d), pm, true, gom, false, 1.0);
        matmul_into(ds, gom, false, vm, true, 1.0);
        softmax_backward(ds, p, 3 * s, |i| Some(&mask[i * 3 * s..(i + 1) * 3 * s]));
        let dsm = Mat::dense(ds, s, 3 * s);
        matmul_rows_into((&mut dq[col..], d), dsm, false, km, false, 1.0);
        matmul_rows_into((&mut dk[col..], d), dsm, true, qm, false, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{max_diff, wave};
    use super::*;

    /// The training `LocalMHA` in the register kernels (forward with its transposed weights,
    /// and backward) against the `gemm` form, at the paper's head width and window, with 1, 2
    /// and 8 heads, padded tokens, a fully padded window and the pad slots at both ends.
    #[test]
    fn local_mha_register_kernels_match_the_gemm_form() {
        let (s, dh) = (16, 16);
        if !local_mha_in_registers(dh, s) {
            eprintln!("skipped: this CPU has no AVX-512F, so the register kernels do not run");
            return;
        }
        let device = crate::cpu();
        for (b, w, heads) in [(2, 4, 2), (1, 3, 8), (2, 2, 1)] {
            let (n, d) = (w * s, heads * dh);
            // the second row: its last window and three more tokens are padding
            let valid: Vec<bool> = (0..b * n).map(|i| i < n || i % n < n - s - 3).collect();
            let mask = crate::to_vec(crate::masks::exact_local_mask(&valid, b, n, s, &device).bias);
            let qkv = wave(b * n * 3 * d, 0.3);
            let grad = wave(b * n * d, 0.9);
            let inv_freq: Vec<f32> = (0..dh / 2)
                .map(|i| 10000f32.powf(-(2.0 * i as f32) / dh as f32))
                .collect();
            let dims = [b, w, s, d];
            let run = |in_registers: bool| {
                let (out, weights) =
                    local_mha_forward_in(in_registers, &qkv, &mask, dims, heads, &inv_freq, -1.0);
                let g = local_mha_backward_in(
                    in_registers,
                    [&qkv, &mask, &weights, &grad],
                    dims,
                    heads,
                    &inv_freq,
                    -1.0,
                );
                (out, weights, g)
            };
            let ((out_r, w_r, g_r), (out_g, w_g, g_g)) = (run(true), run(false));
            let case = format!("[{b}, {n}, {d}] {heads} heads");
            assert!(max_diff(out_r, out_g) < 1e-5, "{case}: output");
            // the register kernels keep [3s, s] per head, the gemm form [s, 3s]
            let block = 3 * s * s;
            let untransposed: Vec<f32> = (0..w_r.len())
                .map(|at| {
                    let (base, i, j) = (at / block * block, at % block / (3 * s), at % (3 * s));
                    w_r[base + j * s + i]
                })
                .collect();
            assert!(max_diff(untransposed, w_g) < 1e-6, "{case}: weights");
            let scale = g_g.iter().fold(0f32, |m, x| m.max(x.abs()));
            assert!(scale > 0.1, "{case}: the gradients are {scale} at most");
            let worst = max_diff(g_r, g_g);
            assert!(
                worst < 1e-5 * scale,
                "{case}: gradient off by {worst} (of {scale})"
            );
        }
    }
}
