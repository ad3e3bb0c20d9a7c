//! Model B's `LocalMHA` attention for one window, all heads, when heads are 16 wide and windows
//! 16 tokens long (the paper's model), with AVX-512: the products and the softmax of a head in
//! registers instead of two `gemm` calls.
//!
//! Why: a window's per-head products are 16×16·16×48 and 16×48·48×16, so `gemm`'s packing and
//! dispatch cost more than the arithmetic (the `LocalMHA` kernel ran at ~30 GFLOP/s against
//! ~100 for the projections around it). Here one head's 16 queries sit in the 16 lanes of a
//! register: the scores are computed transposed (`[48 keys, 16 queries]`: each key channel is
//! broadcast against the transposed queries, four keys at a time), the softmax over the keys
//! runs lane-wise (no horizontal reductions), and the weighted sum of the values takes eight
//! queries at a time, each broadcasting its weight against a value row.
//!
//! Numerics: each score and output is a sequential sum of fused multiply-adds (channel order,
//! key order); the softmax is [`super::softmax_row`]'s per query (maximum that skips NaN,
//! [`crate::host_math::exp`] of `x - max`, sum in key order, times the reciprocal, 0 for a row
//! without a finite logit) — only the order of its sum differs from the row kernel.

use std::arch::x86_64::*;

/// Head width and window length this kernel takes.
pub(super) const WIDTH: usize = 16;
/// Look-around keys of a window.
const KEYS: usize = 3 * WIDTH;

/// Whether the CPU runs [`attend`].
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// One window: `q` `[16, d]` (scaled and rotated), `k` `[48, d]` (rotated) and `v` `[48, d]`,
/// head h in columns `16h..16h + 16`; `mask` `[16, 48]` (replaces a logit wherever non-zero);
/// output rows `o` `[16, d]`. `scratch` holds `2·48·16` values.
///
/// # Safety
/// The CPU must support AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn attend(
    [q, k, v]: [&[f32]; 3],
    mask: &[f32],
    d: usize,
    scratch: &mut [f32],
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
            && scratch.len() >= 2 * KEYS * WIDTH,
        "window shapes"
    );
    let (mask_t, pt) = scratch.split_at_mut(KEYS * WIDTH);
    // The mask transposed [48, 16], shared by the heads.
    for i in 0..WIDTH {
        for j in 0..KEYS {
            mask_t[j * WIDTH + i] = mask[i * KEYS + j];
        }
    }
    let mut qt = [0f32; WIDTH * WIDTH];
    for h in 0..heads {
        let col = h * WIDTH;
        for i in 0..WIDTH {
            for c in 0..WIDTH {
                qt[c * WIDTH + i] = q[i * d + col + c];
            }
        }
        // SAFETY: every load and store below addresses elements inside the slices, whose
        // lengths were checked above (rows of d values, head columns col..col+16 < d).
        unsafe {
            let qv: [__m512; WIDTH] =
                std::array::from_fn(|c| _mm512_loadu_ps(qt.as_ptr().add(c * WIDTH)));
            // scores, transposed: pt[j] = Σ_c q[·, c]·k[j, c]
            for j0 in (0..KEYS).step_by(4) {
                let mut acc = [_mm512_setzero_ps(); 4];
                for (c, &qc) in qv.iter().enumerate() {
                    for (kk, a) in acc.iter_mut().enumerate() {
                        let kj = _mm512_set1_ps(k[(j0 + kk) * d + col + c]);
                        *a = _mm512_fmadd_ps(qc, kj, *a);
                    }
                }
                for (kk, &a) in acc.iter().enumerate() {
                    _mm512_storeu_ps(pt.as_mut_ptr().add((j0 + kk) * WIDTH), a);
                }
            }
            softmax_columns(pt, mask_t);
            // outputs: o[i] = Σ_j p[j, i]·v[j], eight queries at a time
            for i0 in (0..WIDTH).step_by(8) {
                let mut acc = [_mm512_setzero_ps(); 8];
                for j in 0..KEYS {
                    let vj = _mm512_loadu_ps(v.as_ptr().add(j * d + col));
                    for (qq, a) in acc.iter_mut().enumerate() {
                        let p = _mm512_set1_ps(pt[j * WIDTH + i0 + qq]);
                        *a = _mm512_fmadd_ps(p, vj, *a);
                    }
                }
                for (qq, &a) in acc.iter().enumerate() {
                    _mm512_storeu_ps(o.as_mut_ptr().add((i0 + qq) * d + col), a);
                }
            }
        }
    }
}

/// In place: each of the 16 columns of `pt` `[48, 16]` (one query's logits over the keys)
/// becomes its softmax, with `mask_t` `[48, 16]` replacing a logit wherever non-zero.
///
/// # Safety
/// The CPU must support AVX-512F; both slices hold at least 48·16 values.
#[target_feature(enable = "avx512f")]
unsafe fn softmax_columns(pt: &mut [f32], mask_t: &[f32]) {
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
        let mut lanes = [0f32; WIDTH];
        for j in 0..KEYS {
            _mm512_storeu_ps(
                lanes.as_mut_ptr(),
                _mm512_sub_ps(_mm512_loadu_ps(row(j)), max),
            );
            for x in &mut lanes {
                *x = crate::host_math::exp(*x);
            }
            let e = _mm512_loadu_ps(lanes.as_ptr());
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
