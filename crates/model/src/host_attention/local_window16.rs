//! Model B's `LocalMHA` attention for one window, all heads, when heads are 16 wide and windows
//! 16 tokens long (the paper's model), with AVX-512: the products and the softmax of a head in
//! registers instead of two `gemm` calls ([`attend`]), and the same for the training backward
//! ([`attend_backward`]: four products and the softmax backward instead of four `gemm` calls).
//!
//! Why: a window's per-head products are 16×16·16×48 and 16×48·48×16, so `gemm`'s packing and
//! dispatch cost more than the arithmetic (the `LocalMHA` kernel ran at ~30 GFLOP/s against
//! ~100 for the projections around it; in training, at ~18 GFLOP/s). Here one head's 16
//! queries sit in the 16 lanes of a register: the scores are computed transposed (`[48 keys,
//! 16 queries]`: each key channel is broadcast against the transposed queries, four keys at a
//! time), the softmax over the keys runs lane-wise (no horizontal reductions), and the weighted
//! sum of the values takes eight queries at a time, each broadcasting its weight against a
//! value row. The backward keeps the weights in that transposed layout: dV and dK broadcast a
//! weight against a gradient or query row, dPᵀ is computed like the scores, dQ like the output.
//!
//! Numerics: each score, output and gradient is a sequential sum of fused multiply-adds
//! (channel, key or query order); the softmax is [`super::softmax_row`]'s per query (maximum
//! that skips NaN, `exp` of `x - max` — [`crate::host_math::exp`], or the correctly rounded
//! [`crate::host_math::exp_f32_via_f64`] when `EXACT`, as the training kernels use —, sum in
//! key order, times the reciprocal, 0 for a row without a finite logit) — only the order of its
//! sum differs from the row kernel. The softmax backward is `train::softmax_backward`'s f64
//! arithmetic, its sum over the keys in order (the row kernel's in eight f64 lanes).

use std::arch::x86_64::*;

/// Head width and window length this kernel takes.
pub(super) const WIDTH: usize = 16;
/// Look-around keys of a window.
const KEYS: usize = 3 * WIDTH;
/// Values of one head's weights (or of the transposed mask): `[48, 16]`.
pub(super) const BLOCK: usize = KEYS * WIDTH;

/// Whether the CPU runs [`attend`].
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// One window: `q` `[16, d]` (scaled and rotated), `k` `[48, d]` (rotated) and `v` `[48, d]`,
/// head h in columns `16h..16h + 16`; `mask` `[16, 48]` (replaces a logit wherever non-zero);
/// output rows `o` `[16, d]`. `mask_t` is scratch of [`BLOCK`] values; `weights` receives the
/// softmax weights transposed, `[48 keys, 16 queries]` per head: head h's at `h·BLOCK` when it
/// holds every head's (what the training backward reads), else each head's in turn at 0.
///
/// # Safety
/// The CPU must support AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn attend<const EXACT: bool>(
    [q, k, v]: [&[f32]; 3],
    mask: &[f32],
    d: usize,
    (mask_t, weights): (&mut [f32], &mut [f32]),
    o: &mut [f32],
) {
    let heads = d / WIDTH;
    assert!(
        heads * WIDTH == d
            && q.len() >= WIDTH * d
            && k.len() >= KEYS * d
            && v.len() >= KEYS * d
            && mask.len() >= WIDTH * KEYS
            && o.len() >= WIDTH * d
            && mask_t.len() >= BLOCK
            && weights.len() >= BLOCK,
        "window shapes"
    );
    let keep_all = weights.len() >= heads * BLOCK;
    transpose_mask(mask, mask_t);
    let mut qt = [0f32; WIDTH * WIDTH];
    for h in 0..heads {
        let col = h * WIDTH;
        transpose_head(q, d, col, &mut qt);
        let pt = &mut weights[if keep_all { h * BLOCK } else { 0 }..][..BLOCK];
        // SAFETY: every load and store below addresses elements inside the slices, whose
        // lengths were checked above (rows of d values, head columns col..col+16 < d).
        unsafe {
            let qv: [__m512; WIDTH] =
                std::array::from_fn(|c| _mm512_loadu_ps(qt.as_ptr().add(c * WIDTH)));
            // scores, transposed: pt[j] = Σ_c q[·, c]·k[j, c]
            lanes_times_rows(&qv, k, (d, col), pt);
            softmax_columns::<EXACT>(pt, mask_t);
            // outputs: o[i] = Σ_j p[j, i]·v[j]
            weights_times_keys(pt, v, (d, col), o);
        }
    }
}

/// In place: each of the 16 columns of `pt` `[48, 16]` (one query's logits over the keys)
/// becomes its softmax, with `mask_t` `[48, 16]` replacing a logit wherever non-zero.
///
/// # Safety
/// The CPU must support AVX-512F; both slices hold at least 48·16 values.
#[target_feature(enable = "avx512f")]
unsafe fn softmax_columns<const EXACT: bool>(pt: &mut [f32], mask_t: &[f32]) {
    assert!(pt.len() >= KEYS * WIDTH && mask_t.len() >= KEYS * WIDTH);
    // SAFETY: rows j < 48 of 16 values, inside both slices (checked above).
    unsafe {
        let base = pt.as_mut_ptr();
        let row = |j: usize| base.add(j * WIDTH);
        let mut max = _mm512_set1_ps(f32::NEG_INFINITY);
        for j in 0..KEYS {
            let m = _mm512_loadu_ps(mask_t.as_ptr().add(j * WIDTH));
            let keep = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(m, _mm512_setzero_ps());
            let x = _mm512_mask_blend_ps(keep, m, _mm512_loadu_ps(row(j)));
            _mm512_storeu_ps(row(j), x);
            // max(x, max) returns its second operand when either is NaN: a NaN logit is
            // skipped, as by `x > max` in the row kernel.
            max = _mm512_max_ps(x, max);
        }
        let mut sum = _mm512_setzero_ps();
        for j in 0..KEYS {
            let e = exp_lanes::<EXACT>(_mm512_sub_ps(_mm512_loadu_ps(row(j)), max));
            _mm512_storeu_ps(row(j), e);
            sum = _mm512_add_ps(sum, e);
        }
        let inv = _mm512_div_ps(_mm512_set1_ps(1.0), sum);
        let dead = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(max, _mm512_set1_ps(f32::NEG_INFINITY));
        for j in 0..KEYS {
            let p = _mm512_mul_ps(_mm512_loadu_ps(row(j)), inv);
            _mm512_storeu_ps(row(j), _mm512_mask_mov_ps(p, dead, _mm512_setzero_ps()));
        }
    }
}

/// The gradients of one window's attention, all heads, from what [`attend`] read and kept:
/// `q`, `k`, `v` and `mask` as there, `weights` the transposed softmax weights of every head
/// (`[heads, 48, 16]`), `go` the output gradient `[16, d]`. Writes `dq` `[16, d]` (of the
/// scaled, rotated queries), `dk` and `dv` `[48, d]` (of the rotated look-around keys and the
/// values); a masked logit passes no gradient. `scratch` holds `2·BLOCK` values.
///
/// # Safety
/// The CPU must support AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn attend_backward(
    [q, k, v]: [&[f32]; 3],
    go: &[f32],
    weights: &[f32],
    mask: &[f32],
    d: usize,
    scratch: &mut [f32],
    [dq, dk, dv]: [&mut [f32]; 3],
) {
    let heads = d / WIDTH;
    assert!(
        heads * WIDTH == d
            && q.len() >= WIDTH * d
            && go.len() >= WIDTH * d
            && dq.len() >= WIDTH * d
            && [k.len(), v.len(), dk.len(), dv.len()]
                .iter()
                .all(|&n| n >= KEYS * d)
            && weights.len() >= heads * BLOCK
            && mask.len() >= WIDTH * KEYS
            && scratch.len() >= 2 * BLOCK,
        "window shapes"
    );
    let (mask_t, ds_t) = scratch.split_at_mut(BLOCK);
    transpose_mask(mask, mask_t);
    let mut go_t = [0f32; WIDTH * WIDTH];
    for h in 0..heads {
        let col = h * WIDTH;
        let pt = &weights[h * BLOCK..(h + 1) * BLOCK];
        transpose_head(go, d, col, &mut go_t);
        // SAFETY: every load and store below addresses elements inside the slices, whose
        // lengths were checked above (rows of d values, head columns col..col+16 <= d; blocks
        // of BLOCK values).
        unsafe {
            let row = |m: &[f32], i: usize| _mm512_loadu_ps(m.as_ptr().add(i * d + col));
            // dV[j] = Σ_i P[i, j]·dO[i]
            let go_rows: [__m512; WIDTH] = std::array::from_fn(|i| row(go, i));
            weights_times_rows(pt, &go_rows, (d, col), dv);
            // dPᵀ[j] = Σ_c dOᵀ[c]·v[j, c], as the scores in `attend`
            let go_cols: [__m512; WIDTH] =
                std::array::from_fn(|c| _mm512_loadu_ps(go_t.as_ptr().add(c * WIDTH)));
            lanes_times_rows(&go_cols, v, (d, col), ds_t);
            softmax_backward_columns(ds_t, pt, mask_t);
            // dQ[i] = Σ_j dS[i, j]·k[j]
            weights_times_keys(ds_t, k, (d, col), dq);
            // dK[j] = Σ_i dS[i, j]·q[i]
            let q_rows: [__m512; WIDTH] = std::array::from_fn(|i| row(q, i));
            weights_times_rows(ds_t, &q_rows, (d, col), dk);
        }
    }
}

/// `out[j·16 + i] = Σ_c lanes[c][i]·m[j·d + col + c]` for the 48 rows `j` of `m`, four at a
/// time: the scores (lanes: the transposed queries) or dPᵀ (the transposed output gradient),
/// each a sequential sum of fused multiply-adds over the channels.
///
/// # Safety
/// The CPU must support AVX-512F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn lanes_times_rows(
    lanes: &[__m512; WIDTH],
    m: &[f32],
    (d, col): (usize, usize),
    out: &mut [f32],
) {
    assert!(out.len() >= BLOCK, "[48, 16] output");
    for j0 in (0..KEYS).step_by(4) {
        let mut acc = [_mm512_setzero_ps(); 4];
        for (c, &lane) in lanes.iter().enumerate() {
            for (kk, a) in acc.iter_mut().enumerate() {
                let x = _mm512_set1_ps(m[(j0 + kk) * d + col + c]);
                *a = _mm512_fmadd_ps(lane, x, *a);
            }
        }
        for (kk, &a) in acc.iter().enumerate() {
            // SAFETY: row j0 + kk < 48 of 16 values, inside `out` (checked above).
            unsafe { _mm512_storeu_ps(out.as_mut_ptr().add((j0 + kk) * WIDTH), a) };
        }
    }
}

/// `out[j·d + col ..][..16] = Σ_i w[j·16 + i]·rows[i]` for the 48 keys `j`, four at a time:
/// dV (weights P, rows dO) and dK (weights dS, rows q), each a sequential sum over the queries.
///
/// # Safety
/// The CPU must support AVX-512F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn weights_times_rows(
    w: &[f32],
    rows: &[__m512; WIDTH],
    (d, col): (usize, usize),
    out: &mut [f32],
) {
    assert!(
        w.len() >= BLOCK && col + WIDTH <= d && out.len() >= KEYS * d,
        "[48, 16] weights, [48, d] output"
    );
    for j0 in (0..KEYS).step_by(4) {
        let mut acc = [_mm512_setzero_ps(); 4];
        for (i, &r) in rows.iter().enumerate() {
            for (kk, a) in acc.iter_mut().enumerate() {
                *a = _mm512_fmadd_ps(_mm512_set1_ps(w[(j0 + kk) * WIDTH + i]), r, *a);
            }
        }
        for (kk, &a) in acc.iter().enumerate() {
            // SAFETY: columns col..col + 16 <= d of row j0 + kk < 48 (checked above).
            unsafe { _mm512_storeu_ps(out.as_mut_ptr().add((j0 + kk) * d + col), a) };
        }
    }
}

/// `out[i·d + col ..][..16] = Σ_j w[j·16 + i]·m[j·d + col ..][..16]` for the 16 queries `i`,
/// eight at a time: the output (weights P, rows v) and dQ (weights dS, rows k), each a
/// sequential sum over the keys.
///
/// # Safety
/// The CPU must support AVX-512F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn weights_times_keys(w: &[f32], m: &[f32], (d, col): (usize, usize), out: &mut [f32]) {
    assert!(
        w.len() >= BLOCK && col + WIDTH <= d && m.len() >= KEYS * d && out.len() >= WIDTH * d,
        "[48, 16] weights, [48, d] rows, [16, d] output"
    );
    for i0 in (0..WIDTH).step_by(8) {
        let mut acc = [_mm512_setzero_ps(); 8];
        for j in 0..KEYS {
            // SAFETY: columns col..col + 16 <= d of row j < 48 (checked above).
            let mj = unsafe { _mm512_loadu_ps(m.as_ptr().add(j * d + col)) };
            for (qq, a) in acc.iter_mut().enumerate() {
                *a = _mm512_fmadd_ps(_mm512_set1_ps(w[j * WIDTH + i0 + qq]), mj, *a);
            }
        }
        for (qq, &a) in acc.iter().enumerate() {
            // SAFETY: as above, row i0 + qq < 16.
            unsafe { _mm512_storeu_ps(out.as_mut_ptr().add((i0 + qq) * d + col), a) };
        }
    }
}

/// In place, lane-wise (a lane is a query): dS = P ⊙ (dP − Σ_keys dP ⊙ P) with dPᵀ in `ds_t`
/// and Pᵀ in `pt` (`[48, 16]` each), 0 where `mask_t` is non-zero; the sum and the difference
/// in f64, keys in order (`train::softmax_backward`'s arithmetic).
///
/// # Safety
/// The CPU must support AVX-512F; the slices hold at least [`BLOCK`] values.
#[target_feature(enable = "avx512f")]
unsafe fn softmax_backward_columns(ds_t: &mut [f32], pt: &[f32], mask_t: &[f32]) {
    assert!(ds_t.len() >= BLOCK && pt.len() >= BLOCK && mask_t.len() >= BLOCK);
    // The two f64 halves of a 16-lane f32 register.
    let halves = |x: __m512| {
        let hi = _mm512_extractf64x4_pd::<1>(_mm512_castps_pd(x));
        (
            _mm512_cvtps_pd(_mm512_castps512_ps256(x)),
            _mm512_cvtps_pd(_mm256_castpd_ps(hi)),
        )
    };
    // SAFETY: rows j < 48 of 16 values, inside the slices (checked above).
    unsafe {
        let at = |m: &[f32], j: usize| _mm512_loadu_ps(m.as_ptr().add(j * WIDTH));
        let (mut delta_lo, mut delta_hi) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        for j in 0..KEYS {
            let ((g_lo, g_hi), (p_lo, p_hi)) = (halves(at(ds_t, j)), halves(at(pt, j)));
            delta_lo = _mm512_add_pd(delta_lo, _mm512_mul_pd(g_lo, p_lo));
            delta_hi = _mm512_add_pd(delta_hi, _mm512_mul_pd(g_hi, p_hi));
        }
        for j in 0..KEYS {
            let ((g_lo, g_hi), (p_lo, p_hi)) = (halves(at(ds_t, j)), halves(at(pt, j)));
            let lo = _mm512_cvtpd_ps(_mm512_mul_pd(p_lo, _mm512_sub_pd(g_lo, delta_lo)));
            let hi = _mm512_cvtpd_ps(_mm512_mul_pd(p_hi, _mm512_sub_pd(g_hi, delta_hi)));
            let ds = _mm512_castpd_ps(_mm512_insertf64x4::<1>(
                _mm512_castps_pd(_mm512_castps256_ps512(lo)),
                _mm256_castps_pd(hi),
            ));
            let keep = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(at(mask_t, j), _mm512_setzero_ps());
            _mm512_storeu_ps(
                ds_t.as_mut_ptr().add(j * WIDTH),
                _mm512_maskz_mov_ps(keep, ds),
            );
        }
    }
}

/// e^x of each lane (x <= 0: a logit minus its row's maximum): [`crate::host_math::exp`], or
/// [`crate::host_math::exp_f32_via_f64`] when `EXACT`, through a lane array whose loop the
/// compiler vectorises.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn exp_lanes<const EXACT: bool>(x: __m512) -> __m512 {
    let mut lanes = [0f32; WIDTH];
    // SAFETY: `lanes` holds the 16 values of one register.
    unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), x) };
    for x in &mut lanes {
        *x = if EXACT {
            crate::host_math::exp_f32_via_f64(*x)
        } else {
            crate::host_math::exp(*x)
        };
    }
    // SAFETY: as above.
    unsafe { _mm512_loadu_ps(lanes.as_ptr()) }
}

/// `super::rotate_pieces` for 16-wide pieces: each piece `x` (one register) becomes
/// `x·cos + swap(x)·sin`, the halves swapped by one shuffle; the same two products and sum.
/// rows: [R, per_position·16], tables `(cos, sin)`: [positions, 16]
///
/// # Safety
/// The CPU must support AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn rotate_pieces(
    rows: &mut [f32],
    (cos, sin): (&[f32], &[f32]),
    [first_pos, per_position]: [usize; 2],
) {
    let width = WIDTH * per_position;
    if width == 0 {
        return;
    }
    assert_eq!(rows.len() % width, 0, "rows of {per_position} pieces of 16");
    let positions = rows.len() / width;
    assert!(
        cos.len() >= (first_pos + positions) * WIDTH
            && sin.len() >= (first_pos + positions) * WIDTH,
        "rotary tables"
    );
    for (r, row) in rows.chunks_exact_mut(width).enumerate() {
        let t = (first_pos + r) * WIDTH;
        // SAFETY: rows of the tables inside them (checked above); pieces of 16 inside `row`.
        unsafe {
            let c = _mm512_loadu_ps(cos.as_ptr().add(t));
            let s = _mm512_loadu_ps(sin.as_ptr().add(t));
            for piece in row.chunks_exact_mut(WIDTH) {
                let x = _mm512_loadu_ps(piece.as_ptr());
                // [a | b] -> [b | a]: 256-bit halves exchanged
                let swapped = _mm512_shuffle_f32x4::<0b01_00_11_10>(x, x);
                let y = _mm512_add_ps(_mm512_mul_ps(x, c), _mm512_mul_ps(swapped, s));
                _mm512_storeu_ps(piece.as_mut_ptr(), y);
            }
        }
    }
}

/// `mask` `[16, 48]` transposed into `mask_t` `[48, 16]`.
fn transpose_mask(mask: &[f32], mask_t: &mut [f32]) {
    for i in 0..WIDTH {
        for j in 0..KEYS {
            mask_t[j * WIDTH + i] = mask[i * KEYS + j];
        }
    }
}

/// Columns `col..col + 16` of the 16 rows of `m` (row stride `d`), transposed: `t[c·16 + i]`.
fn transpose_head(m: &[f32], d: usize, col: usize, t: &mut [f32; WIDTH * WIDTH]) {
    for i in 0..WIDTH {
        for c in 0..WIDTH {
            t[c * WIDTH + i] = m[i * d + col + c];
        }
    }
}
