//! Vectorisable f32 elementary functions for the CPU kernels, and the GEGLU gating (forward,
//! and its gradient for training) built on them.
//!
//! burn 0.22's CPU backend evaluates `exp` and `erf` (inside GELU) with scalar libm calls; in a
//! profile of model B at one agent GELU alone took ~15 % of the forward. The functions here are
//! branch-free polynomial forms that the compiler vectorises inside the `#[target_feature]`
//! wrappers (AVX-512 or AVX2, chosen at run time).
//!
//! Allows `unsafe` (denied elsewhere in the workspace) only to call those wrappers after the
//! run-time CPU check.
#![allow(unsafe_code)]

/// `$vis fn $name(args) { body }` whose body is compiled three times, for AVX-512 (F and DQ:
/// DQ has the 64-bit multiply the dropout generator needs), for AVX2 + FMA and as portable code, and run in the best form the CPU has (checked at run time): the
/// way the kernels of this crate get vectorised for the machine they run on without a
/// `-C target-cpu` build. The body is an `#[inline(always)]` function inlined into each
/// `#[target_feature]` wrapper; the arguments are copied to each, so they are references or
/// `Copy` values, and nothing is returned.
macro_rules! vectorised {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn portable($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The CPU must support AVX-512F/DQ, AVX2 and FMA.
                #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
                unsafe fn avx512($($arg: $ty),*) {
                    portable($($arg),*)
                }
                /// # Safety
                /// The CPU must support AVX2 and FMA.
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) {
                    portable($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                {
                    // SAFETY: the CPU supports the enabled features (checked just above).
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            portable($($arg),*)
        }
    };
}
pub(crate) use vectorised;

/// e^x for x <= 0 (softmax after subtracting the row maximum), ~2 ulp: x = n·ln2 + r with
/// |r| <= ln2/2, e^r by its degree-7 Taylor polynomial, 2^n through the exponent bits.
/// e^x for x <= 0 rounded to f32 from a double-precision evaluation: correctly rounded on
/// the softmax range (2^24 sampled points, see the test), so as accurate as libm's `expf`
/// (< 0.502 ulp; the two differ by one ulp on ~0.05 % of inputs, where libm misrounds), but a
/// vectorisable loop body instead of a call. x = n·ln2 + r with
/// |r| <= ln2/2, e^r by its degree-11 Taylor polynomial (truncation < 7e-15 relative), 2^n
/// through the exponent bits; the one rounding is the final cast, which also produces f32's
/// subnormals and its 0 below -103.97 exactly as libm does. -inf gives 0, NaN stays NaN (a
/// NaN logit poisons its softmax row, as in PyTorch). Not for x > 0 beyond ~700 (never
/// passed: the softmax subtracts the row maximum).
///
/// Why not [`exp`]: the training kernels' softmax feeds gradients whose fixture tolerances
/// (`b-grads` LayerNorm weights) are at the edge of f32 and need libm's accuracy.
#[inline(always)]
pub(crate) fn exp_f32_via_f64(x: f32) -> f32 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 0.693_147_180_369_123_8; // ln 2 with 32 significant bits: n·LN2_HI exact
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // Adding and subtracting 1.5·2^52 rounds to the nearest integer (vectorises; no call).
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // Below -200 the result is 0 in f32 anyway; the clamp keeps 2^n a normal double.
    let xd = (x as f64).max(-200.0);
    let t = xd * LOG2E + ROUND;
    let n = t - ROUND;
    let ni = (t.to_bits() as i64).wrapping_sub(ROUND.to_bits() as i64);
    let r = (xd - n * LN2_HI) - n * LN2_LO;
    const C: [f64; 12] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
    ];
    let mut p = C[11];
    for &c in C[..11].iter().rev() {
        p = c + r * p;
    }
    let scale = f64::from_bits(((ni + 1023) as u64) << 52);
    let y = (p * scale) as f32;
    if x.is_nan() { x } else { y }
}

/// Below -87 (where e^x leaves the normal range) the result is 0; NaN stays NaN, so that a
/// NaN logit poisons its softmax row as in PyTorch. Not for x above ~88: the exponent bits
/// overflow there and the result is wrong, not infinite. Both callers stay far below (the
/// softmax passes x - max <= 0, `erfc_nonneg` passes p - a² <= 0).
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that n·LN2_HI is exact for |n| < 2^11.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Adding and subtracting 1.5·2^23 rounds to the nearest integer (vectorises; no call).
    const ROUND: f32 = 12_582_912.0;
    let xc = x.max(-87.0);
    let t = xc * LOG2E + ROUND;
    let n = t - ROUND;
    // t's mantissa holds n: its bits are those of ROUND plus n (|n| < 2^22). Reading the
    // integer this way keeps the conversion vectorised (`n as i32` saturates and is not).
    let ni = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Coefficients as products: a division by a constant is not turned into a multiplication.
    const C: [f32; 8] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
    ];
    let p = C[0]
        + r * (C[1] + r * (C[2] + r * (C[3] + r * (C[4] + r * (C[5] + r * (C[6] + r * C[7]))))));
    let scale = f32::from_bits(((ni + 127) as u32) << 23);
    if x < -87.0 {
        0.0
    } else if x.is_nan() {
        x
    } else {
        p * scale
    }
}

/// erfc(a) for a >= 0 with relative error < 1e-7: t·e^(−a² + P(t)), t = 1 / (1 + a/2), P of
/// degree 9 fitted by us (least squares on Chebyshev nodes in t for a in [0, 9], mpmath at 40
/// digits; measured max relative error 6.8e-8 with these f32 coefficients). Beyond a ≈ 9.3 the
/// exponent leaves the f32 range and the result is 0, as erfc itself is in f32.
#[inline(always)]
fn erfc_nonneg(a: f32) -> f32 {
    const P: [f32; 10] = [
        -1.265_415_1,
        0.997_978_3,
        0.392_154_96,
        0.008_687_085,
        0.076_345_52,
        -0.219_760_45,
        -0.529_553_3,
        1.032_769_9,
        -0.628_631_7,
        0.135_424_72,
    ];
    let t = 1.0 / (1.0 + 0.5 * a);
    let mut p = P[9];
    for &c in P[..9].iter().rev() {
        p = p * t + c;
    }
    t * exp(p - a * a)
}

/// GELU with the exact erf form, `0.5·x·(1 + erf(x/√2))` (PyTorch's default), written as
/// `0.5·x·erfc(−x/√2)` so that both tails keep their relative accuracy.
#[inline(always)]
pub(crate) fn gelu(x: f32) -> f32 {
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let c = erfc_nonneg(z.abs());
    let one_plus_erf = if z >= 0.0 { 2.0 - c } else { c };
    0.5 * x * one_plus_erf
}

/// GELU and its derivative, `(0.5·x·(1 + erf(x/√2)), Φ(x) + x·φ(x))`, where Φ is the normal
/// CDF `0.5·(1 + erf(x/√2))` and φ its density `e^(−x²/2)/√(2π)`.
#[inline(always)]
fn gelu_with_slope(x: f32) -> (f32, f32) {
    /// 1/√(2π)
    const INV_SQRT_2PI: f32 = 0.398_942_3;
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let c = erfc_nonneg(z.abs());
    let two_cdf = if z >= 0.0 { 2.0 - c } else { c };
    let pdf = exp(-0.5 * x * x) * INV_SQRT_2PI;
    (0.5 * x * two_cdf, 0.5 * two_cdf + x * pdf)
}

vectorised! {
    /// `out[i] = a[i]·gelu(g[i])` (GEGLU gating, the training forward); the slices have one
    /// length.
    pub(crate) fn geglu_into(a: &[f32], g: &[f32], out: &mut [f32]) {
        assert!(
            a.len() == g.len() && a.len() == out.len(),
            "GEGLU halves differ in length"
        );
        for ((o, &x), &y) in out.iter_mut().zip(a).zip(g) {
            *o = x * gelu(y);
        }
    }
}

vectorised! {
    /// The gradients of `y = a·gelu(g)` from `dy`: `da = dy·gelu(g)`, `dg = dy·a·gelu'(g)`;
    /// the slices have one length.
    pub(crate) fn geglu_backward_into(
        a: &[f32],
        g: &[f32],
        dy: &[f32],
        da: &mut [f32],
        dg: &mut [f32],
    ) {
        let n = a.len();
        assert!(
            g.len() == n && dy.len() == n && da.len() == n && dg.len() == n,
            "GEGLU gradient buffers differ in length"
        );
        for (((&x, &y), &d), (ga, gg)) in a.iter().zip(g).zip(dy).zip(da.iter_mut().zip(dg)) {
            let (value, slope) = gelu_with_slope(y);
            *ga = d * value;
            *gg = d * x * slope;
        }
    }
}

vectorised! {
    /// In place: `a[i] *= gelu(g[i])` (the GEGLU gating of model B's feed-forward).
    pub(crate) fn geglu_in_place(a: &mut [f32], g: &[f32]) {
        assert_eq!(a.len(), g.len(), "GEGLU halves differ in length");
        for (x, &y) in a.iter_mut().zip(g) {
            *x *= gelu(y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_a_few_ulp_of_libm_on_the_softmax_range() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x <= 0.0 {
            let (got, want) = (exp(x) as f64, (x as f64).exp());
            worst = worst.max(((got - want) / want).abs());
            x += 0.0137;
        }
        assert!(worst < 4.0 * f32::EPSILON as f64, "relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert!(exp(f32::NAN).is_nan());
    }

    /// The training softmax's exp is e^x correctly rounded to f32 (checked against the f64
    /// exp on 2^24 points of [-104, 0] and the edges), so it differs from libm's `expf`
    /// (< 0.502 ulp) only where that one misrounds: by one ulp, on well under 0.1 % of points.
    #[test]
    fn exp_via_f64_is_correctly_rounded_on_the_softmax_range() {
        let n = 1u32 << 24;
        let (mut misrounded, mut from_libm) = (0usize, 0usize);
        let mut first = None;
        for i in 0..=n {
            let x = -104.0f32 * (i as f32 / n as f32);
            let got = exp_f32_via_f64(x);
            if got.to_bits() != ((x as f64).exp() as f32).to_bits() {
                misrounded += 1;
                first.get_or_insert((x, got));
            }
            let libm = x.exp();
            if got.to_bits() != libm.to_bits() {
                from_libm += 1;
                assert!(
                    got.to_bits().abs_diff(libm.to_bits()) <= 1,
                    "x = {x}: {got} vs {libm}"
                );
            }
        }
        assert_eq!(misrounded, 0, "first misrounded (x, got): {first:?}");
        assert!(
            from_libm < (n / 1000) as usize,
            "{from_libm} differ from libm"
        );
        for x in [0.0f32, -0.0, -1e-30, -87.3, -103.9, -104.5, -200.0, -1e30] {
            assert_eq!(exp_f32_via_f64(x).to_bits(), x.exp().to_bits(), "x = {x}");
        }
        assert_eq!(exp_f32_via_f64(f32::NEG_INFINITY), 0.0);
        assert!(exp_f32_via_f64(f32::NAN).is_nan());
    }

    #[test]
    fn gelu_matches_the_erf_form_in_f64() {
        let mut worst_abs = 0f64;
        let mut x = -12.0f32;
        while x <= 12.0 {
            let want = 0.5 * x as f64 * (1.0 + erf64(x as f64 / std::f64::consts::SQRT_2));
            let got = gelu(x) as f64;
            worst_abs = worst_abs.max((got - want).abs() / (1.0 + want.abs()));
            x += 0.001_7;
        }
        assert!(worst_abs < 3e-7, "error {worst_abs}");
        assert_eq!(gelu(0.0), 0.0);
        assert_eq!(gelu(-20.0), 0.0);
        assert_eq!(gelu(20.0), 20.0);
        assert!(gelu(f32::NAN).is_nan());
        let (mut a, g) = (vec![2.0f32; 37], vec![1.5f32; 37]);
        geglu_in_place(&mut a, &g);
        assert!(a.iter().all(|&v| v == 2.0 * gelu(1.5)));
    }

    #[test]
    fn gelu_slope_matches_the_derivative_in_f64() {
        let mut worst = 0f64;
        let mut x = -12.0f32;
        while x <= 12.0 {
            let xd = x as f64;
            let cdf = 0.5 * (1.0 + erf64(xd / std::f64::consts::SQRT_2));
            let pdf = (-0.5 * xd * xd).exp() / (2.0 * std::f64::consts::PI).sqrt();
            let (value, slope) = gelu_with_slope(x);
            assert_eq!(value, gelu(x), "value at {x}");
            worst = worst.max((slope as f64 - (cdf + xd * pdf)).abs());
            x += 0.001_3;
        }
        assert!(worst < 3e-7, "slope error {worst}");
        // The kernels: out = a·gelu(g); da = dy·gelu(g), dg = dy·a·gelu'(g).
        let n = 37;
        let a: Vec<f32> = (0..n).map(|i| 0.3 * i as f32 - 5.0).collect();
        let g: Vec<f32> = (0..n).map(|i| 4.0 - 0.21 * i as f32).collect();
        let dy: Vec<f32> = (0..n).map(|i| 1.0 + 0.1 * i as f32).collect();
        let mut out = vec![0f32; n];
        geglu_into(&a, &g, &mut out);
        let (mut da, mut dg) = (vec![0f32; n], vec![0f32; n]);
        geglu_backward_into(&a, &g, &dy, &mut da, &mut dg);
        for i in 0..n {
            let (value, slope) = gelu_with_slope(g[i]);
            assert_eq!(out[i], a[i] * value);
            assert_eq!(da[i], dy[i] * value);
            assert_eq!(dg[i], dy[i] * a[i] * slope);
        }
        assert!(gelu_with_slope(f32::NAN).1.is_nan());
        assert_eq!(gelu_with_slope(-20.0), (0.0, 0.0));
        assert_eq!(gelu_with_slope(20.0), (20.0, 1.0));
    }

    /// erf in f64 by its Taylor series (|x| <= 3) or continued fraction (|x| > 3): accurate to
    /// ~1e-15, a reference independent of the approximation under test.
    fn erf64(x: f64) -> f64 {
        let a = x.abs();
        let v = if a <= 3.0 {
            let (mut term, mut sum, mut n) = (a, a, 0.0);
            loop {
                n += 1.0;
                term *= -a * a / n;
                let add = term / (2.0 * n + 1.0);
                sum += add;
                if add.abs() < 1e-17 * sum.abs() {
                    break;
                }
            }
            sum * 2.0 / std::f64::consts::PI.sqrt()
        } else {
            // erfc(a) = e^(−a²)/√π · 1/(a + 1/2/(a + 1/(a + 3/2/(a + ...))))
            let mut f = a;
            for k in (1..60).rev() {
                f = a + (k as f64 / 2.0) / f;
            }
            1.0 - (-a * a).exp() / std::f64::consts::PI.sqrt() / f
        };
        v.copysign(x)
    }
}
