//! Scaled dot-product attention for inference on the CPU, computed on host arrays.
//!
//! Why: in burn 0.22's CPU backend the fused attention kernel (`attention_naive`) applies the
//! scale, mask and bias element by element with branches and calls the scalar libm `expf`;
//! in a profile of model A at 8 agents that loop and `expf` took ~25 % of the forward, and the
//! head split/merge (`reshape + swap_dims`), look-around `cat`s and rotary `cat`s of the local
//! attentions most of the rest of the non-matmul time. Here each (batch, head[, window]) task
//! reads its rows in place from the packed projections, runs two `gemm` calls around a row
//! softmax whose loops the compiler vectorises (AVX-512 or AVX2 chosen at run time) with a
//! polynomial `exp` accurate to ~2 ulp, and tasks run in parallel on the rayon pool.
//!
//! - [`attention`]: `[B, H, L, dh]` tensors (model B's dense attentions, tests);
//! - [`packed_attention`]: heads straight from packed q/kv or qkv projections (`PackedAttn`);
//! - [`block_local_attention`]: model A's block-local attention (`BlockLocalAttn`);
//! - [`local_mha_attention`]: model B's rotary exact-window `LocalMHA`;
//! - [`train`]: packed attention's training forward and backward.
//!
//! Semantics are those of burn's fused kernel (and PyTorch's where they agree): softmax over
//! the keys of `scale·q·kᵀ + bias`; a NaN logit makes its whole row NaN, as in PyTorch; a row
//! whose logits are all `-inf` gives 0 (PyTorch gives NaN; callers that need NaN use the
//! decomposed path).
//!
//! The one module of the workspace that allows `unsafe` (denied elsewhere): the `gemm` crate's
//! entry point takes raw pointers and strides, and the vectorised softmax is selected with
//! `#[target_feature]` after a run-time CPU check. Each use states why it is sound.
#![allow(unsafe_code)]

use burn::tensor::{DType, Tensor, TensorData};
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod keys16;
#[cfg(target_arch = "x86_64")]
mod local_window16;
pub(crate) mod train;

/// `true` when the kernels here can run tensors like `q`: f32 on the CPU backend, no autodiff
/// (training keeps burn's differentiable ops; GPUs keep their fused kernels).
pub(crate) fn applies<const D: usize>(q: &Tensor<D>) -> bool {
    !q.is_autodiff() && q.dtype() == DType::F32 && q.device() == crate::cpu()
}

/// A broadcastable bias `[bb, bh, bq, Lk]` (each of bb, bh, bq is 1 or the full size).
pub(crate) struct Bias {
    pub(crate) data: Vec<f32>,
    pub(crate) dims: [usize; 4],
}

impl Bias {
    /// The bias row of (batch b, head h, query i).
    fn row(&self, b: usize, h: usize, i: usize) -> &[f32] {
        let [bb, bh, bq, lk] = self.dims;
        let pick = |x: usize, n: usize| if n == 1 { 0 } else { x };
        let r = (pick(b, bb) * bh + pick(h, bh)) * bq + pick(i, bq);
        &self.data[r * lk..(r + 1) * lk]
    }
}

/// Host values of an f32 tensor (`crate::to_vec` would turn a wrong dtype into an empty vector;
/// here it is a bug, excluded by `applies`).
fn host_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("attention inputs are f32 (checked by `applies`)")
}

/// Per-head results merged into token rows.
/// per_head: [B, H, L, dh] -> [B, L, H·dh]
fn merge_heads(per_head: &[f32], b: usize, heads: usize, l: usize, dh: usize) -> Vec<f32> {
    let d = heads * dh;
    let mut out = vec![0f32; b * l * d];
    if l * dh == 0 {
        return out;
    }
    for (pair, o) in per_head.chunks_exact(l * dh).enumerate() {
        let (bi, hi) = (pair / heads, pair % heads);
        for t in 0..l {
            let dst = (bi * l + t) * d + hi * dh;
            out[dst..dst + dh].copy_from_slice(&o[t * dh..(t + 1) * dh]);
        }
    }
    out
}

/// Scaled dot-product attention of f32 CPU tensors (check [`applies`] first).
/// q: [B, H, Lq, dh], k: [B, H, Lk, dh], v: [B, H, Lk, dv],
/// bias: broadcastable to [B, H, Lq, Lk] -> [B, H, Lq, dv]
pub(crate) fn attention(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    bias: Option<Tensor<4>>,
) -> Tensor<4> {
    let device = q.device();
    let [b, h, lq, dh] = q.dims();
    let lk = k.dims()[2];
    let dv = v.dims()[3];
    let bias = bias.map(|t| {
        let dims = t.dims();
        let bias = Bias {
            data: host_values(t),
            dims,
        };
        assert_eq!(dims[3], lk, "bias key length");
        bias
    });
    let (q, k, v) = (host_values(q), host_values(k), host_values(v));
    let scale = 1.0 / (dh as f32).sqrt();
    let mut out = vec![0f32; b * h * lq * dv];
    if lq * dv > 0 {
        out.par_chunks_mut(lq * dv).enumerate().for_each_init(
            || vec![0f32; lq * lk],
            |scores, (pair, o)| {
                let (bi, hi) = (pair / h, pair % h);
                let qs = &q[pair * lq * dh..(pair + 1) * lq * dh];
                let ks = &k[pair * lk * dh..(pair + 1) * lk * dh];
                let vs = &v[pair * lk * dv..(pair + 1) * lk * dv];
                let bias_row = |i| bias.as_ref().map(|bs| bs.row(bi, hi, i));
                let (qm, km, vm) = (
                    Mat::dense(qs, lq, dh),
                    Mat::dense(ks, lk, dh),
                    Mat::dense(vs, lk, dv),
                );
                head::<false>(qm, km, vm, (o, dv), scores, scale, bias_row, BiasMode::Add);
            },
        );
    }
    Tensor::<4>::from_data(TensorData::new(out, [b, h, lq, dv]), &device)
}

/// Model A's block-local attention for inference (see [`crate::nn::BlockLocalAttn`]): windows of
/// `s` queries attend to the `3s` keys of their own and both neighbouring windows, keys and
/// values outside the sequence are `pad`, logits are `scale·q·kᵀ * keep + bias` with the
/// `masked_fill`-form mask. The look-around keys are gathered per window instead of
/// materialising the `[B, W, 3s, D]` copies.
/// q, k, v: [B, N, D] (N a multiple of `s`), mask_bias: [B, N/s, 1, 3s] -> [B, N, D]
pub(crate) fn block_local_attention(
    q: Tensor<3>,
    k: Tensor<3>,
    v: Tensor<3>,
    mask_bias: Tensor<4>,
    s: usize,
    pad: f32,
) -> Tensor<3> {
    let device = q.device();
    let [b, n, d] = q.dims();
    let w = n / s;
    // Checked in release builds too: a mis-shaped mask would be half-applied silently.
    assert_eq!(w * s, n, "tokens {n} not a multiple of the window {s}");
    assert_eq!(mask_bias.dims(), [b, w, 1, 3 * s], "mask_bias shape");
    let mask = host_values(mask_bias);
    let (q, k, v) = (host_values(q), host_values(k), host_values(v));
    let scale = 1.0 / (d as f32).sqrt();
    let mut out = vec![0f32; b * n * d];
    out.par_chunks_mut(s * d).enumerate().for_each_init(
        || {
            (
                vec![0f32; 3 * s * d],
                vec![0f32; 3 * s * d],
                vec![0f32; s * 3 * s],
            )
        },
        |(ks, vs, scores), (win, o)| {
            let (bi, wi) = (win / w, win % w);
            look_around_rows(&k, [bi, wi, w, s, d], pad, ks);
            look_around_rows(&v, [bi, wi, w, s, d], pad, vs);
            let qs = &q[win * s * d..(win + 1) * s * d];
            let row = &mask[win * 3 * s..(win + 1) * 3 * s];
            let (qm, km, vm) = (
                Mat::dense(qs, s, d),
                Mat::dense(ks, 3 * s, d),
                Mat::dense(vs, 3 * s, d),
            );
            head::<false>(
                qm,
                km,
                vm,
                (o, d),
                scores,
                scale,
                |_| Some(row),
                BiasMode::Replace,
            );
        },
    );
    Tensor::<3>::from_data(TensorData::new(out, [b, n, d]), &device)
}

/// The `3s` look-around rows of window `wi` of batch `bi` (its own and both neighbouring
/// windows; rows outside the sequence are `pad`) into `dst`.
/// x: [B, W·s, d] -> dst: [3s, d]
fn look_around_rows(x: &[f32], [bi, wi, w, s, d]: [usize; 5], pad: f32, dst: &mut [f32]) {
    for (part, rows) in dst[..3 * s * d].chunks_exact_mut(s * d).enumerate() {
        match (wi + part).checked_sub(1).filter(|&src| src < w) {
            Some(src) => {
                let from = (bi * w + src) * s * d;
                rows.copy_from_slice(&x[from..from + s * d]);
            }
            None => rows.fill(pad),
        }
    }
}

/// Multi-head attention straight from packed projections, for inference: head `h` of the
/// queries is columns `q_col + h·dh ..` of `q`, its keys and values columns `k_col + h·dh ..`
/// and `v_col + h·dh ..` of `kv` (`kv = None`: the same tensor as `q`, self-attention with a
/// packed qkv). Reading the heads in place avoids the split/merge copies of
/// `reshape + swap_dims`.
/// q: [B, Lq, Cq], kv: [B, Lk, Ckv], bias: broadcastable to [B, H, Lq, Lk] -> [B, Lq, H·dh]
pub(crate) fn packed_attention(
    q: Tensor<3>,
    kv: Option<Tensor<3>>,
    [q_col, k_col, v_col]: [usize; 3],
    heads: usize,
    dh: usize,
    bias: Option<Tensor<4>>,
) -> Tensor<3> {
    let device = q.device();
    let [b, lq, cq] = q.dims();
    let qh = host_values(q);
    let (kvh, lk, ckv) = match kv {
        Some(t) => {
            let [_, lk, c] = t.dims();
            (Some(host_values(t)), lk, c)
        }
        None => (None, lq, cq),
    };
    let kv_data: &[f32] = kvh.as_deref().unwrap_or(&qh);
    let bias = bias.map(|t| {
        let dims = t.dims();
        Bias {
            data: host_values(t),
            dims,
        }
    });
    let scale = 1.0 / (dh as f32).sqrt();
    // the register kernel takes 16- and 32-wide heads and biases of one value per key (masks)
    #[cfg(target_arch = "x86_64")]
    let in_registers = keys16::takes(dh) && bias.as_ref().is_none_or(|bs| bs.dims[2] == 1);
    #[cfg(not(target_arch = "x86_64"))]
    let in_registers = false;
    // [B, H, Lq, dh] per pair in parallel, then merged into [B, Lq, H·dh].
    let mut per_head = vec![0f32; b * heads * lq * dh];
    if lq * dh > 0 {
        let scratch = if in_registers { 16 * lk } else { lq * lk };
        per_head.par_chunks_mut(lq * dh).enumerate().for_each_init(
            || vec![0f32; scratch],
            |scores, (pair, o)| {
                let (bi, hi) = (pair / heads, pair % heads);
                let qm = Mat::strided(&qh, bi * lq * cq + q_col + hi * dh, cq, lq, dh);
                let base = bi * lk * ckv + hi * dh;
                let km = Mat::strided(kv_data, base + k_col, ckv, lk, dh);
                let vm = Mat::strided(kv_data, base + v_col, ckv, lk, dh);
                let bias_row = |i| bias.as_ref().map(|bs| bs.row(bi, hi, i));
                #[cfg(target_arch = "x86_64")]
                if in_registers {
                    let kv = [qm, km, vm];
                    // SAFETY: `keys16::takes` checked that the CPU supports AVX-512F.
                    unsafe { keys16::attend(kv, bias_row(0), scale, scores, (o, dh)) };
                    return;
                }
                head::<false>(qm, km, vm, (o, dh), scores, scale, bias_row, BiasMode::Add);
            },
        );
    }
    let out = merge_heads(&per_head, b, heads, lq, dh);
    Tensor::<3>::from_data(TensorData::new(out, [b, lq, heads * dh]), &device)
}

/// Model B's `LocalMHA` attention for inference (see [`crate::nn::LocalMha`]): `heads` heads of
/// width dh, windows of `s` queries over the `3s` look-around keys, rotary embedding with
/// window-local positions (keys 0..3s, queries 2s..3s: the library's offset) applied after the
/// look-around (so the `pad` rows outside the sequence are rotated too), queries scaled by
/// 1/√dh before the rotation, `masked_fill`-form exact-window mask.
/// The widest LocalMHA head the host kernel takes: its rotary scratch row lives on the stack.
pub(crate) const MAX_LOCAL_HEAD_WIDTH: usize = 256;

/// qkv: [B, N, 3·H·dh] (N a multiple of `s`), mask_bias: [B, 1, N/s, s, 3s],
/// inv_freq: [dh/2] -> [B, N, H·dh]
pub(crate) fn local_mha_attention(
    qkv: Tensor<3>,
    mask_bias: Tensor<5>,
    heads: usize,
    s: usize,
    inv_freq: &[f32],
    pad: f32,
) -> Tensor<3> {
    let device = qkv.device();
    let [b, n, c3] = qkv.dims();
    let d = c3 / 3;
    let dh = d / heads;
    let half = dh / 2;
    let w = n / s;
    // Checked in release builds too: a mis-shaped mask would be half-applied silently.
    assert_eq!(w * s, n, "tokens {n} not a multiple of the window {s}");
    assert_eq!(inv_freq.len(), half, "rotary frequencies");
    assert_eq!(mask_bias.dims(), [b, 1, w, s, 3 * s], "mask_bias shape");
    let mask = host_values(mask_bias);
    let x = host_values(qkv);
    let rope = RopeTables::new(inv_freq, dh, 3 * s);
    // `ModelBConfig::validate` refuses wider heads, so a user's config cannot reach this.
    assert!(
        dh <= MAX_LOCAL_HEAD_WIDTH,
        "head width {dh} > {MAX_LOCAL_HEAD_WIDTH}"
    );
    let in_registers = local_mha_in_registers(dh, s);
    let dims = [b, w, s, d];
    let out = local_mha_windows::<false>(&x, &mask, dims, heads, (&rope, pad), in_registers, None);
    Tensor::<3>::from_data(TensorData::new(out, [b, n, d]), &device)
}

/// Whether `LocalMHA` windows of `s` tokens and heads `dh` wide run in the register kernels
/// ([`local_window16`]); they keep the softmax weights transposed (see
/// [`local_mha_windows`]).
fn local_mha_in_registers(dh: usize, s: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    return dh == local_window16::WIDTH
        && s == local_window16::WIDTH
        && local_window16::available();
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `LocalMHA`'s attention, one task per (batch, window) for all heads: the window's rows are
/// gathered once (whole rows), each head reads its column block of them and writes its column
/// block of the output `[B, N, d]`. With `weights` (`[B·W·H, s·3s]`: window-major, then head)
/// the softmax weights are kept for the training backward — `[s, 3s]` per head, or `[3s, s]`
/// (transposed) `in_registers` (which needs [`local_mha_in_registers`]). `EXACT`: the training
/// kernels' exp (see [`softmax_row`]).
/// x: [B, N, 3d] (packed q | k | v), mask: [B, 1, W, s, 3s]
#[allow(clippy::too_many_arguments)]
fn local_mha_windows<const EXACT: bool>(
    x: &[f32],
    mask: &[f32],
    [b, w, s, d]: [usize; 4],
    heads: usize,
    (rope, pad): (&RopeTables, f32),
    in_registers: bool,
    weights: Option<&mut [f32]>,
) -> Vec<f32> {
    let dh = d / heads;
    let scale = 1.0 / (dh as f32).sqrt();
    let dims = LocalMhaDims { w, s, d };
    assert!(
        !in_registers || local_mha_in_registers(dh, s),
        "the register kernels do not take heads of {dh} and windows of {s} here"
    );
    let block = s * 3 * s;
    let mut out = crate::parallel::zeros(b * w * s * d);
    let window = |(qs, ks, vs, scratch): &mut (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>),
                  win: usize,
                  o: &mut [f32],
                  kept: Option<&mut [f32]>| {
        let (bi, wi) = (win / w, win % w);
        local_mha_rows(x, [bi, wi], dims, [scale, pad], (rope, heads), [qs, ks, vs]);
        let rows = &mask[win * block..(win + 1) * block];
        // the scratch: the register kernel's transposed mask, then one head's weights unless
        // they are kept
        let (mask_t, own) = scratch.split_at_mut(block);
        let weights = kept.unwrap_or(own);
        #[cfg(target_arch = "x86_64")]
        if in_registers {
            // SAFETY: `local_mha_in_registers` (asserted above) checked that the CPU supports
            // AVX-512F.
            unsafe { local_window16::attend::<EXACT>([qs, ks, vs], rows, d, (mask_t, weights), o) };
            return;
        }
        let per_head = weights.len() >= heads * block;
        let bias_row = |i: usize| Some(&rows[i * 3 * s..(i + 1) * 3 * s]);
        for h in 0..heads {
            let (qm, km, vm) = (
                Mat::strided(qs, h * dh, d, s, dh),
                Mat::strided(ks, h * dh, d, 3 * s, dh),
                Mat::strided(vs, h * dh, d, 3 * s, dh),
            );
            let p = &mut weights[if per_head { h * block } else { 0 }..][..block];
            let o = &mut o[h * dh..];
            head::<EXACT>(qm, km, vm, (o, d), p, 1.0, bias_row, BiasMode::Replace);
        }
    };
    let bufs = || {
        (
            vec![0f32; s * d],
            vec![0f32; 3 * s * d],
            vec![0f32; 3 * s * d],
            vec![0f32; 2 * block],
        )
    };
    match weights {
        Some(kept) => {
            assert_eq!(kept.len(), b * w * heads * block, "LocalMHA weights");
            out.par_chunks_mut(s * d)
                .zip(kept.par_chunks_mut(heads * block))
                .enumerate()
                .for_each_init(bufs, |bufs, (win, (o, p))| window(bufs, win, o, Some(p)));
        }
        None => out
            .par_chunks_mut(s * d)
            .enumerate()
            .for_each_init(bufs, |bufs, (win, o)| window(bufs, win, o, None)),
    }
    out
}

/// `LocalMHA`'s sizes: windows per sequence, window, model width.
#[derive(Clone, Copy)]
struct LocalMhaDims {
    w: usize,
    s: usize,
    d: usize,
}

/// The rows the `LocalMHA` task of window `wi` of batch `bi` reads from the packed qkv
/// `[B, W·s, 3d]`, all heads (head h is column block h): its `s` queries times `scale` into
/// `qs` `[s, d]`, and the keys and values of its `3s` look-around tokens (`pad` outside the
/// sequence) into `ks`, `vs` `[3s, d]`; the queries and keys then rotated (window-local
/// positions: keys 0..3s, queries 2s..3s).
fn local_mha_rows(
    x: &[f32],
    [bi, wi]: [usize; 2],
    dims: LocalMhaDims,
    [scale, pad]: [f32; 2],
    (rope, heads): (&RopeTables, usize),
    [qs, ks, vs]: [&mut [f32]; 3],
) {
    let LocalMhaDims { w, s, d } = dims;
    let (n, c3) = (w * s, 3 * d);
    let token = |t: usize| (bi * n + t) * c3;
    for (i, q) in qs.chunks_exact_mut(d).enumerate() {
        let src = &x[token(wi * s + i)..][..d];
        for (q, &v) in q.iter_mut().zip(src) {
            *q = v * scale;
        }
    }
    for part in 0..3 {
        let src_win = (wi + part).checked_sub(1).filter(|&sw| sw < w);
        for i in 0..s {
            let dst = (part * s + i) * d..(part * s + i + 1) * d;
            match src_win {
                Some(sw) => {
                    let t = token(sw * s + i);
                    ks[dst.clone()].copy_from_slice(&x[t + d..t + 2 * d]);
                    vs[dst].copy_from_slice(&x[t + 2 * d..t + 3 * d]);
                }
                None => {
                    ks[dst.clone()].fill(pad);
                    vs[dst].fill(pad);
                }
            }
        }
    }
    rope.rotate_heads(qs, 2 * s, heads);
    rope.rotate_heads(ks, 0, heads);
}

/// Rotary tables of window positions `0..positions`, `[positions, dh]` each: cos (both halves
/// of a row use the same frequencies), and sin with the signs of each direction folded in, so
/// that a rotation is `x·cos + swap(x)·sin` with `swap([a | b]) = [b | a]`:
/// `[−sin | sin]` for the rotation, `[sin | −sin]` for its transpose.
struct RopeTables {
    cos: Vec<f32>,
    sin_rotate: Vec<f32>,
    sin_transposed: Vec<f32>,
    dh: usize,
}

impl RopeTables {
    fn new(inv_freq: &[f32], dh: usize, positions: usize) -> Self {
        let half = dh / 2;
        let mut cos = vec![0f32; positions * dh];
        let mut sin_rotate = vec![0f32; positions * dh];
        let mut sin_transposed = vec![0f32; positions * dh];
        for t in 0..positions {
            for c in 0..dh {
                let a = t as f32 * inv_freq[c % half.max(1)];
                let sin = a.sin();
                let at = t * dh + c;
                cos[at] = a.cos();
                (sin_rotate[at], sin_transposed[at]) =
                    if c < half { (-sin, sin) } else { (sin, -sin) };
            }
        }
        Self {
            cos,
            sin_rotate,
            sin_transposed,
            dh,
        }
    }

    /// In place, row r (all its `heads` heads, side by side) at position `first_pos + r`:
    /// x·cos + rotate_half(x)·sin per head, where rotate_half([a | b]) = [−b | a].
    /// rows: [R, heads·dh]
    fn rotate_heads(&self, rows: &mut [f32], first_pos: usize, heads: usize) {
        self.rotate(rows, (&self.cos, &self.sin_rotate), [first_pos, heads]);
    }

    /// The transpose of [`Self::rotate_heads`] (its backward): dy·cos + rotate_halfᵀ(dy·sin),
    /// where rotate_halfᵀ([c | e]) = [e | −c]. rows: [R, heads·dh]
    fn rotate_heads_transposed(&self, rows: &mut [f32], first_pos: usize, heads: usize) {
        self.rotate(rows, (&self.cos, &self.sin_transposed), [first_pos, heads]);
    }

    /// [`rotate_pieces`] with one direction's tables; 16-wide heads in registers where the
    /// CPU has AVX-512F.
    fn rotate(&self, rows: &mut [f32], tables: (&[f32], &[f32]), position: [usize; 2]) {
        #[cfg(target_arch = "x86_64")]
        if self.dh == local_window16::WIDTH && local_window16::available() {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            unsafe { local_window16::rotate_pieces(rows, tables, position) };
            return;
        }
        rotate_pieces(rows, tables, self.dh, position);
    }
}

crate::host_math::vectorised! {
    /// [`RopeTables::rotate_heads`] and its transpose: rows of `per_position` consecutive
    /// `dh`-wide pieces, row r at position `first_pos + r`, each piece `x` becoming
    /// `x·cos + swap(x)·sin` (`swap` exchanges its halves) with the tables `(cos, sin)`
    /// `[positions, dh]` of one direction: two products and one sum per element, the
    /// arithmetic of the two-term rotation formulas bit for bit (16-wide pieces on AVX-512 CPUs
    /// take `local_window16::rotate_pieces`, the same arithmetic in registers).
    fn rotate_pieces(
        rows: &mut [f32],
        tables: (&[f32], &[f32]),
        dh: usize,
        position: [usize; 2],
    ) {
        let [first_pos, per_position] = position;
        let (cos, sin) = tables;
        let width = dh * per_position;
        if width == 0 {
            return;
        }
        assert_eq!(rows.len() % width, 0, "rows of {per_position} pieces of {dh}");
        let half = dh / 2;
        for (r, row) in rows.chunks_exact_mut(width).enumerate() {
            let t = first_pos + r;
            let (cs, sn) = (&cos[t * dh..(t + 1) * dh], &sin[t * dh..(t + 1) * dh]);
            for piece in row.chunks_exact_mut(dh) {
                let (lo, hi) = piece.split_at_mut(half);
                for (k, (a, b)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
                    let (x, y) = (*a, *b);
                    *a = x * cs[k] + y * sn[k];
                    *b = y * cs[half + k] + x * sn[half + k];
                }
            }
        }
    }
}

/// A row-major matrix inside a slice: `rows` rows of `cols` values, row `i` starting at
/// `data[off + i·rs]` (`rs >= cols`; heads of a packed projection are column blocks of it).
#[derive(Clone, Copy)]
struct Mat<'a> {
    data: &'a [f32],
    off: usize,
    rs: usize,
    rows: usize,
    cols: usize,
}

impl<'a> Mat<'a> {
    /// A contiguous `[rows, cols]` matrix.
    fn dense(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, 0, cols, rows, cols)
    }

    /// Panics (a bug, not bad input) unless every element lies inside `data`: this is what
    /// makes the raw-pointer `gemm` calls sound.
    fn strided(data: &'a [f32], off: usize, rs: usize, rows: usize, cols: usize) -> Self {
        assert!(cols <= rs || rows <= 1, "row stride {rs} < {cols} columns");
        assert!(
            rows == 0 || cols == 0 || off + (rows - 1) * rs + cols <= data.len(),
            "matrix [{rows}, {cols}] at {off} (row stride {rs}) exceeds {} values",
            data.len()
        );
        Self {
            data,
            off,
            rs,
            rows,
            cols,
        }
    }

    fn ptr(&self) -> *const f32 {
        self.data[self.off..].as_ptr()
    }
}

/// One (batch, head) pair: o = softmax(scale·q·kᵀ ⊕ bias)·v.
/// q: [Lq, dh], k: [Lk, dh], v: [Lk, dv], o: [Lq, dv] (dense), scores: scratch >= [Lq, Lk]
#[allow(clippy::too_many_arguments)]
fn head<'a, const EXACT: bool>(
    q: Mat,
    k: Mat,
    v: Mat,
    (o, o_rs): (&mut [f32], usize),
    scores: &mut [f32],
    scale: f32,
    bias_row: impl Fn(usize) -> Option<&'a [f32]>,
    mode: BiasMode,
) {
    let (lq, dh, lk, dv) = (q.rows, q.cols, k.rows, v.cols);
    assert!(k.cols == dh && v.rows == lk, "q/k/v shapes disagree");
    if lq == 0 || dv == 0 {
        return;
    }
    assert!(
        scores.len() >= lq * lk && o_rs >= dv && o.len() >= (lq - 1) * o_rs + dv,
        "scratch too small"
    );
    // SAFETY: `Mat::strided` checked that q, k, v lie inside their slices; scores and o were
    // checked just above; the strides below are exactly those matrices' layouts.
    unsafe {
        // scores = scale · q kᵀ
        gemm::gemm(
            lq,
            lk,
            dh,
            scores.as_mut_ptr(),
            1,
            lk as isize,
            false,
            q.ptr(),
            1,
            q.rs as isize,
            k.ptr(),
            k.rs as isize,
            1,
            0.0,
            scale,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
    for i in 0..lq {
        softmax_row::<EXACT>(&mut scores[i * lk..(i + 1) * lk], bias_row(i), mode);
    }
    // SAFETY: as above.
    unsafe {
        // o = p v
        gemm::gemm(
            lq,
            dv,
            lk,
            o.as_mut_ptr(),
            1,
            o_rs as isize,
            false,
            scores.as_ptr(),
            1,
            lk as isize,
            v.ptr(),
            1,
            v.rs as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// How a bias row enters the logits.
#[derive(Clone, Copy, PartialEq)]
enum BiasMode {
    /// logit + bias (attention masks and relative biases).
    Add,
    /// bias where it is non-zero, else the logit: `logit * keep + bias` with keep = (bias == 0),
    /// the `masked_fill` form of model A's block-local mask ([`crate::masks::LocalMask`]).
    Replace,
}

/// In place: row = softmax(row ⊕ bias). A row without a finite logit becomes 0; a NaN logit
/// (skipped by the max reduction) turns into NaN in `exp` and so makes the whole row NaN.
/// `EXACT`: e^x correctly rounded ([`crate::host_math::exp_f32_via_f64`], vectorised)
/// instead of the f32 polynomial (the training kernels). The polynomial is as unbiased (mean
/// −0.006 ulp, rms 0.32 against libm's 0.31), but the `b-grads` LayerNorm weight norms are at
/// the edge of float32: over 12 one-ulp perturbations of the fixture weights their worst error
/// reached 1.3e-4 with it (tolerance 1e-4), at most 7.2e-5 with libm's `expf` and 5.9e-5 with
/// the correctly rounded exp (which replaced `expf` here: the scalar calls were ~9 % of a
/// `tra-dec-b` training step).
fn softmax_row<const EXACT: bool>(row: &mut [f32], bias: Option<&[f32]>, mode: BiasMode) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports the enabled features (checked just above).
            return unsafe { softmax_row_avx512::<EXACT>(row, bias, mode) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: as above.
            return unsafe { softmax_row_avx2::<EXACT>(row, bias, mode) };
        }
    }
    softmax_row_portable::<EXACT>(row, bias, mode);
}

/// # Safety
/// The CPU must support AVX-512F, AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn softmax_row_avx512<const EXACT: bool>(
    row: &mut [f32],
    bias: Option<&[f32]>,
    mode: BiasMode,
) {
    softmax_row_portable::<EXACT>(row, bias, mode)
}

/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn softmax_row_avx2<const EXACT: bool>(
    row: &mut [f32],
    bias: Option<&[f32]>,
    mode: BiasMode,
) {
    softmax_row_portable::<EXACT>(row, bias, mode)
}

/// The softmax body, inlined into each target-feature wrapper so it is vectorised for it.
/// Reductions run over [`LANES`] independent accumulators: float max/sum folds are not
/// reassociated by the compiler, so a plain fold would stay scalar.
#[inline(always)]
fn softmax_row_portable<const EXACT: bool>(row: &mut [f32], bias: Option<&[f32]>, mode: BiasMode) {
    match (bias, mode) {
        (Some(b), BiasMode::Add) => {
            for (s, &x) in row.iter_mut().zip(b) {
                *s += x;
            }
        }
        (Some(b), BiasMode::Replace) => {
            for (s, &x) in row.iter_mut().zip(b) {
                *s = if x == 0.0 { *s } else { x };
            }
        }
        (None, _) => {}
    }
    let mut lanes = [f32::NEG_INFINITY; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for c in &mut chunks {
        for (m, &x) in lanes.iter_mut().zip(c) {
            *m = if x > *m { x } else { *m };
        }
    }
    let max = chunks
        .remainder()
        .iter()
        .chain(&lanes)
        .fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m });
    if max == f32::NEG_INFINITY {
        row.fill(0.0);
        return;
    }
    for s in row.iter_mut() {
        *s = if EXACT {
            crate::host_math::exp_f32_via_f64(*s - max)
        } else {
            crate::host_math::exp(*s - max)
        };
    }
    let mut sums = [0f32; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &x) in sums.iter_mut().zip(c) {
            *a += x;
        }
    }
    let sum: f32 = chunks.remainder().iter().sum::<f32>() + sums.iter().sum::<f32>();
    let inv = 1.0 / sum;
    for s in row.iter_mut() {
        *s *= inv;
    }
}

/// Accumulators of the row reductions (one AVX-512 register of f32).
const LANES: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_decomposed_attention_with_broadcast_bias_and_dead_rows() {
        let device = crate::cpu();
        let (b, h, lq, lk, dh, dv) = (2, 3, 5, 7, 4, 6);
        let data = |n: usize, seed: f32| -> Vec<f32> {
            (0..n)
                .map(|i| (i as f32 * 0.37 + seed).sin() * 2.0)
                .collect()
        };
        let t = |v: Vec<f32>, s: [usize; 4]| Tensor::<4>::from_data(TensorData::new(v, s), &device);
        let q = t(data(b * h * lq * dh, 0.1), [b, h, lq, dh]);
        let k = t(data(b * h * lk * dh, 0.2), [b, h, lk, dh]);
        let v = t(data(b * h * lk * dv, 0.3), [b, h, lk, dv]);
        // [B, 1, 1, Lk] key padding (the models' masks), with -inf on the last batch's keys
        // except one, and [1, H, Lq, Lk] relative bias.
        let mut pad = vec![0f32; b * lk];
        for j in 3..lk {
            pad[lk + j] = -65504.0;
        }
        for shape_bias in [
            t(pad.clone(), [b, 1, 1, lk]),
            t(data(h * lq * lk, 0.4), [1, h, lq, lk]),
        ] {
            assert!(applies(&q));
            let got = attention(q.clone(), k.clone(), v.clone(), Some(shape_bias.clone()));
            let want = crate::nn::sdpa_decomposed(
                q.clone(),
                k.clone(),
                v.clone(),
                Some(shape_bias),
                Default::default(),
            );
            let (g, w) = (crate::to_vec(got), crate::to_vec(want));
            let worst = g
                .iter()
                .zip(&w)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(worst < 1e-5, "max |diff| {worst}");
        }
        // a NaN logit: its rows are NaN (PyTorch propagates it), the other batch's are not
        let mut poisoned = vec![0.0f32; b * lk];
        poisoned[1] = f32::NAN;
        let poisoned = t(poisoned, [b, 1, 1, lk]);
        let out = crate::to_vec(attention(q.clone(), k.clone(), v.clone(), Some(poisoned)));
        let per_batch = out.len() / b;
        assert!(out[..per_batch].iter().all(|x| x.is_nan()));
        if b > 1 {
            assert!(out[per_batch..].iter().all(|x| x.is_finite()));
        }
        // all keys -inf: 0, like burn's fused kernel
        let dead = t(vec![f32::NEG_INFINITY; b * lk], [b, 1, 1, lk]);
        let out = crate::to_vec(attention(q, k, v, Some(dead)));
        assert!(out.iter().all(|&x| x == 0.0));
    }

    pub(super) fn max_diff(a: Vec<f32>, b: Vec<f32>) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    }

    pub(super) fn wave(n: usize, seed: f32) -> Vec<f32> {
        (0..n)
            .map(|i| (i as f32 * 0.37 + seed).sin() * 2.0)
            .collect()
    }

    #[test]
    fn packed_heads_match_split_heads_for_self_and_cross_attention() {
        let device = crate::cpu();
        let (b, lq, lk, h, dh) = (2, 5, 9, 4, 3);
        let d = h * dh;
        let t3 =
            |v: Vec<f32>, s: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, s), &device);
        let split = |x: Tensor<3>| {
            let [b, l, d] = x.dims();
            x.reshape([b, l, h, d / h]).swap_dims(1, 2)
        };
        let merge = |x: Tensor<4>| x.swap_dims(1, 2).reshape([b, lq, d]);
        let mut pad = vec![0f32; b * lk];
        pad[lk + 7] = -65504.0;
        let bias = Tensor::<4>::from_data(TensorData::new(pad, [b, 1, 1, lk]), &device);
        // cross: q [B, Lq, D], kv [B, Lk, 2D]
        let q = t3(wave(b * lq * d, 0.1), [b, lq, d]);
        let kv = t3(wave(b * lk * 2 * d, 0.2), [b, lk, 2 * d]);
        let got = packed_attention(
            q.clone(),
            Some(kv.clone()),
            [0, 0, d],
            h,
            dh,
            Some(bias.clone()),
        );
        let parts = kv.chunk(2, 2);
        let want = crate::nn::sdpa_decomposed(
            split(q),
            split(parts[0].clone()),
            split(parts[1].clone()),
            Some(bias),
            Default::default(),
        );
        assert!(max_diff(crate::to_vec(got), crate::to_vec(merge(want))) < 1e-5);
        // self: packed qkv [B, L, 3D]
        let qkv = t3(wave(b * lq * 3 * d, 0.3), [b, lq, 3 * d]);
        let got = packed_attention(qkv.clone(), None, [0, d, 2 * d], h, dh, None);
        let p = qkv.chunk(3, 2);
        let want = crate::nn::sdpa_decomposed(
            split(p[0].clone()),
            split(p[1].clone()),
            split(p[2].clone()),
            None,
            Default::default(),
        );
        assert!(max_diff(crate::to_vec(got), crate::to_vec(merge(want))) < 1e-5);
    }

    /// The rotary rotation (16-wide pieces and others, one or several heads per position) and
    /// its transpose against the two-term formulas, bit for bit, and the transpose undoing it.
    #[test]
    fn rotary_pieces_match_the_rotation_formulas() {
        for (dh, heads) in [(16, 1), (16, 3), (6, 2), (32, 2)] {
            let half = dh / 2;
            let positions = 5;
            let inv_freq: Vec<f32> = (0..half)
                .map(|i| 10000f32.powf(-(2.0 * i as f32) / dh as f32))
                .collect();
            let rope = RopeTables::new(&inv_freq, dh, positions + 2);
            let x = wave(positions * heads * dh, 0.4);
            let (mut fwd, mut back) = (x.clone(), x.clone());
            rope.rotate_heads(&mut fwd, 2, heads);
            rope.rotate_heads_transposed(&mut back, 2, heads);
            for (i, (&f, &b)) in fwd.iter().zip(&back).enumerate() {
                let (t, c) = (2 + i / (heads * dh), i % dh);
                let piece = &x[i - c..i - c + dh];
                let a = t as f32 * inv_freq[c % half];
                let (cos, sin) = (a.cos(), a.sin());
                let (want_f, want_b) = if c < half {
                    let (p, q) = (piece[c], piece[c + half]);
                    (p * cos - q * sin, p * cos + q * sin)
                } else {
                    let (p, q) = (piece[c], piece[c - half]);
                    (p * cos + q * sin, p * cos - q * sin)
                };
                assert_eq!(f.to_bits(), want_f.to_bits(), "dh {dh}, value {i}");
                assert_eq!(b.to_bits(), want_b.to_bits(), "dh {dh}, value {i}");
            }
            rope.rotate_heads_transposed(&mut fwd, 2, heads);
            assert!(
                max_diff(fwd, x) < 1e-5,
                "dh {dh}: the transpose is the inverse"
            );
        }
    }

    /// The register kernel of 16- and 32-wide packed heads against the `gemm` form of one pair: query
    /// blocks with and without a partial block, key counts with and without a remainder of
    /// four, no bias, a per-key mask (finite and infinite), keys all blocked (0) and a NaN
    /// logit (its query's row NaN); the heads read as column blocks of packed rows.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn packed_heads_in_registers_match_the_gemm_form() {
        for dh in [16, 32] {
            if !keys16::takes(dh) {
                eprintln!("skipped: this CPU has no AVX-512F, so the register kernel does not run");
                return;
            }
            packed_heads_case(dh);
        }
    }

    #[cfg(target_arch = "x86_64")]
    fn packed_heads_case(dh: usize) {
        for (lq, lk) in [(1, 1), (7, 3), (16, 48), (37, 203)] {
            // packed rows of three heads, the pair's head in the middle
            let (q, kv) = (wave(lq * 3 * dh, 0.1), wave(lk * 3 * dh, 0.2));
            let qm = Mat::strided(&q, dh, 3 * dh, lq, dh);
            let km = Mat::strided(&kv, dh, 3 * dh, lk, dh);
            let vm = Mat::strided(&kv, 2 * dh, 3 * dh, lk, dh);
            let mut masked = vec![0f32; lk];
            for (j, m) in masked.iter_mut().enumerate() {
                *m = match j % 5 {
                    1 => -65504.0,
                    3 => f32::NEG_INFINITY,
                    _ => 0.0,
                };
            }
            let mut poisoned = masked.clone();
            poisoned[lk / 2] = f32::NAN;
            let biases = [
                None,
                Some(masked),
                Some(vec![f32::NEG_INFINITY; lk]),
                Some(poisoned),
            ];
            for (case, bias) in biases.iter().enumerate() {
                let scale = 0.25;
                let mut got = vec![0f32; lq * dh];
                let mut scores = vec![0f32; dh * lk];
                // SAFETY: `takes` checked that the CPU supports AVX-512F.
                unsafe {
                    keys16::attend(
                        [qm, km, vm],
                        bias.as_deref(),
                        scale,
                        &mut scores,
                        (&mut got, dh),
                    )
                };
                let mut want = vec![0f32; lq * dh];
                let mut scores = vec![0f32; lq * lk];
                let row = |_| bias.as_deref();
                head::<false>(
                    qm,
                    km,
                    vm,
                    (&mut want, dh),
                    &mut scores,
                    scale,
                    row,
                    BiasMode::Add,
                );
                let what = format!("[{lq}, {lk}] heads {dh} wide, bias case {case}");
                if case == 3 && lk > 1 {
                    // (with one key, the NaN is the only logit: no finite logit, 0)
                    assert!(got.iter().chain(&want).all(|x| x.is_nan()), "{what}");
                    continue;
                }
                if case == 2 {
                    assert!(got.iter().all(|&x| x == 0.0), "{what}");
                }
                let worst = max_diff(got, want);
                assert!(worst < 1e-5, "{what}: {worst}");
            }
        }
    }

    /// The inference `LocalMHA` kernels (the register kernel at the paper's sizes where the CPU
    /// has it) against the training forward in its `gemm` form (checked against the
    /// decomposed form in `nn::attention_grad`), with padded tokens, a fully padded window (its
    /// queries average all look-around values, pads included) and the pad slots at both ends.
    #[test]
    fn local_mha_inference_matches_the_training_forward() {
        let device = crate::cpu();
        // (the paper's sizes; blocks with remainders in queries, keys and channels; tiny ones)
        for (b, w, s, heads, dh) in [
            (1, 3, 16, 8, 16),
            (2, 4, 6, 2, 20),
            (2, 5, 4, 3, 4),
            (1, 1, 2, 1, 2),
        ] {
            let (n, d) = (w * s, heads * dh);
            // the second row: its last window and one more token are padding
            let valid: Vec<bool> = (0..b * n).map(|i| i < n || i % n < n - s - 1).collect();
            let mask = crate::masks::exact_local_mask(&valid, b, n, s, &device);
            let mask_vals = crate::to_vec(mask.bias.clone());
            let qkv = wave(b * n * 3 * d, 0.3);
            let inv_freq: Vec<f32> = (0..dh / 2)
                .map(|i| 10000f32.powf(-(2.0 * i as f32) / dh as f32))
                .collect();
            let qkv_t =
                Tensor::<3>::from_data(TensorData::new(qkv.clone(), [b, n, 3 * d]), &device);
            let got = local_mha_attention(qkv_t, mask.bias, heads, s, &inv_freq, -1.0);
            let (want, _) = train::local_mha_forward_in(
                false,
                &qkv,
                &mask_vals,
                [b, w, s, d],
                heads,
                &inv_freq,
                -1.0,
            );
            let worst = max_diff(crate::to_vec(got), want);
            assert!(
                worst < 1e-5,
                "[{b}, {n}, {d}] {heads} heads, window {s}: {worst}"
            );
        }
    }

    #[test]
    fn block_local_windows_match_the_look_around_form() {
        let device = crate::cpu();
        let (b, n, s, d) = (2, 5 * 4, 4, 6);
        let mut valid = vec![true; b * n];
        // padding at the end of the second row, and a whole window of padding
        for v in &mut valid[b * n - 9..] {
            *v = false;
        }
        let t3 = |v: Vec<f32>| Tensor::<3>::from_data(TensorData::new(v, [b, n, d]), &device);
        let (q, k, v) = (
            t3(wave(b * n * d, 0.5)),
            t3(wave(b * n * d, 0.6)),
            t3(wave(b * n * d, 0.7)),
        );
        let mask = crate::masks::block_local_mask(&valid, b, n, s, &device);
        let got =
            block_local_attention(q.clone(), k.clone(), v.clone(), mask.bias.clone(), s, -1.0);
        // the tensor form of crate::nn::BlockLocalAttn
        let w = n / s;
        let q4 = q.reshape([b, w, s, d]);
        let k4 = crate::nn::look_around(k.reshape([b, w, s, d]), -1.0);
        let v4 = crate::nn::look_around(v.reshape([b, w, s, d]), -1.0);
        let scale = 1.0 / (d as f32).sqrt();
        let sim = q4.mul_scalar(scale).matmul(k4.swap_dims(2, 3)) * mask.keep + mask.bias;
        let want = burn::tensor::activation::softmax(sim, 3)
            .matmul(v4)
            .reshape([b, n, d]);
        assert!(max_diff(crate::to_vec(got), crate::to_vec(want)) < 1e-5);
    }
}
