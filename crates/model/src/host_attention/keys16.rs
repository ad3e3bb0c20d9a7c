//! Packed attention for inference when heads are 16 or 32 wide (model B's dense attentions:
//! the red decoder's 100 queries over ~2600 tokens, the latent queries over ~3000), with
//! AVX-512: sixteen queries at a time in the lanes of a register, streaming over the keys.
//!
//! Why: with such narrow heads the `gemm` form's products have an inner dimension of 16-32
//! (scores) or an output width of 16-32 (values), so packing the keys and values for every
//! (batch, head) pair, writing the `[Lq, Lk]` scores and reading them back twice (softmax,
//! values) cost about as much as the arithmetic: ~15 % of a one-agent forward of model B went
//! to this attention. Here a block of sixteen queries makes three passes over the keys: the
//! scores (transposed, `[Lk, 16]`: each key channel broadcast against the transposed queries,
//! four keys at a time) with their lane-wise maximum; e^(x − max) and its sum; the weighted
//! sum of the values, each query broadcasting its weight against a value row (sixteen queries'
//! outputs in registers for 16-wide heads, eight for 32-wide), divided by the sum at the end.
//! (Fusing the last two passes stored each key's weights and broadcast them back at once, a
//! store-forwarding stall per weight.)
//!
//! Numerics: each score is a sequential sum of fused multiply-adds over the channels (the
//! queries scaled first), the softmax is [`super::softmax_row`]'s per query (maximum that skips
//! NaN, [`crate::host_math::exp`], 0 for a row without a finite logit, NaN for a row with a NaN
//! logit), the output Σ_j e_j·v_j / Σ_j e_j in key order — the division moved after the sum is
//! the one rounding difference from the row kernel beyond summation order.

use super::Mat;
use super::local_window16::exp_lanes;
use std::arch::x86_64::*;

/// Queries per block: the lanes of a register.
const LANES: usize = 16;

/// Whether [`attend`] takes heads `dh` wide on this CPU.
pub(super) fn takes(dh: usize) -> bool {
    (dh == 16 || dh == 32) && super::local_window16::available()
}

/// One (batch, head) pair: `o = softmax(scale·q·kᵀ + bias)·v` with `bias` one value per key
/// (or none). q: [Lq, dh], k, v: [Lk, dh] (dh = 16 or 32), bias: [Lk], o: rows `o_rs` apart,
/// [Lq, dh]; `scores` holds at least `16·Lk` values.
///
/// # Safety
/// The CPU must support AVX-512F ([`takes`]).
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn attend(
    [q, k, v]: [Mat; 3],
    bias: Option<&[f32]>,
    scale: f32,
    scores: &mut [f32],
    o: (&mut [f32], usize),
) {
    // SAFETY: the caller's guarantee, passed on.
    unsafe {
        match q.cols {
            16 => attend_heads::<16, 16>([q, k, v], bias, scale, scores, o),
            32 => attend_heads::<32, 8>([q, k, v], bias, scale, scores, o),
            dh => panic!("heads {dh} wide"),
        }
    }
}

/// [`attend`] for heads `DH` wide, `QB` queries' outputs in registers at a time
/// (`QB · DH / 16 <= 16` accumulators).
///
/// # Safety
/// The CPU must support AVX-512F.
#[target_feature(enable = "avx512f")]
unsafe fn attend_heads<const DH: usize, const QB: usize>(
    [q, k, v]: [Mat; 3],
    bias: Option<&[f32]>,
    scale: f32,
    scores: &mut [f32],
    (o, o_rs): (&mut [f32], usize),
) {
    let (lq, lk) = (q.rows, k.rows);
    let parts = DH / LANES;
    assert!(
        q.cols == DH && k.cols == DH && v.cols == DH && v.rows == lk,
        "q/k/v shapes"
    );
    assert!(bias.is_none_or(|b| b.len() == lk), "bias length");
    assert!(scores.len() >= LANES * lk, "scratch too small");
    if lq == 0 {
        return;
    }
    assert!(
        o_rs >= DH && o.len() >= (lq - 1) * o_rs + DH,
        "output too small"
    );
    let (kp, vp) = (k.ptr(), v.ptr());
    for i0 in (0..lq).step_by(LANES) {
        let nq = LANES.min(lq - i0);
        // the block's queries, scaled and transposed: lane i of qt[c] is query i0 + i
        let mut qt = [[0f32; LANES]; DH];
        for (c, lanes) in qt.iter_mut().enumerate() {
            for (i, lane) in lanes[..nq].iter_mut().enumerate() {
                *lane = q.data[q.off + (i0 + i) * q.rs + c] * scale;
            }
        }
        // SAFETY: `Mat::strided` checked that the lk rows of k and v (DH values each, rows
        // k.rs / v.rs apart) lie inside their slices; `scores` holds 16·lk values and `o` the
        // rows written (checked above); every offset below stays inside those.
        unsafe {
            let sp = scores.as_mut_ptr();
            let score4 = |j: usize| {
                let mut acc = [_mm512_setzero_ps(); 4];
                for (c, qc) in qt.iter().enumerate() {
                    let qc = _mm512_loadu_ps(qc.as_ptr());
                    for (kk, a) in acc.iter_mut().enumerate() {
                        let kj = _mm512_set1_ps(*kp.add((j + kk) * k.rs + c));
                        *a = _mm512_fmadd_ps(qc, kj, *a);
                    }
                }
                acc
            };
            let biased = |x: __m512, j: usize| match bias {
                Some(b) => _mm512_add_ps(x, _mm512_set1_ps(b[j])),
                None => x,
            };
            // pass 1: the scores and their maximum (max returns its second operand when
            // either is NaN: a NaN logit is skipped, as by `x > max` in the row kernel)
            let mut max = _mm512_set1_ps(f32::NEG_INFINITY);
            let mut j = 0;
            while j + 4 <= lk {
                for (kk, &x) in score4(j).iter().enumerate() {
                    let x = biased(x, j + kk);
                    _mm512_storeu_ps(sp.add((j + kk) * LANES), x);
                    max = _mm512_max_ps(x, max);
                }
                j += 4;
            }
            for j in j..lk {
                let mut acc = _mm512_setzero_ps();
                for (c, qc) in qt.iter().enumerate() {
                    let kj = _mm512_set1_ps(*kp.add(j * k.rs + c));
                    acc = _mm512_fmadd_ps(_mm512_loadu_ps(qc.as_ptr()), kj, acc);
                }
                let x = biased(acc, j);
                _mm512_storeu_ps(sp.add(j * LANES), x);
                max = _mm512_max_ps(x, max);
            }
            // pass 2: e^(x − max) in place and its sum
            let mut sum = _mm512_setzero_ps();
            for j in 0..lk {
                let e = exp_lanes::<false>(_mm512_sub_ps(_mm512_loadu_ps(sp.add(j * LANES)), max));
                _mm512_storeu_ps(sp.add(j * LANES), e);
                sum = _mm512_add_ps(sum, e);
            }
            let dead = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(max, _mm512_set1_ps(f32::NEG_INFINITY));
            let mut inv = [0f32; LANES];
            _mm512_storeu_ps(
                inv.as_mut_ptr(),
                _mm512_mask_mov_ps(
                    _mm512_div_ps(_mm512_set1_ps(1.0), sum),
                    dead,
                    _mm512_setzero_ps(),
                ),
            );
            // pass 3: Σ e·v, QB queries at a time, each broadcasting its weight
            for b0 in (0..nq).step_by(QB) {
                let mut acc = [[_mm512_setzero_ps(); 2]; QB];
                for j in 0..lk {
                    let vj: [__m512; 2] = std::array::from_fn(|h| {
                        if h < parts {
                            _mm512_loadu_ps(vp.add(j * v.rs + h * LANES))
                        } else {
                            _mm512_setzero_ps()
                        }
                    });
                    for (qq, a) in acc.iter_mut().enumerate() {
                        let e = _mm512_set1_ps(*sp.add(j * LANES + b0 + qq));
                        for h in 0..parts {
                            a[h] = _mm512_fmadd_ps(e, vj[h], a[h]);
                        }
                    }
                }
                for (qq, a) in acc.iter().enumerate().take(nq - b0) {
                    // a row without a finite logit gives 0 (its sum is 0, its weights NaN)
                    let r = inv[b0 + qq];
                    for (h, &a) in a.iter().enumerate().take(parts) {
                        let out = if r == 0.0 {
                            _mm512_setzero_ps()
                        } else {
                            _mm512_mul_ps(a, _mm512_set1_ps(r))
                        };
                        _mm512_storeu_ps(
                            o.as_mut_ptr().add((i0 + b0 + qq) * o_rs + h * LANES),
                            out,
                        );
                    }
                }
            }
        }
    }
}
