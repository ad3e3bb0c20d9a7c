//! float64 -> float16 conversion with a single round-to-nearest-even, as NumPy's
//! `astype(np.float16)` does. (`half::f16::from_f64` rounds through float32 first, which gives
//! a different result when the float32 rounding lands exactly on a float16 midpoint.)

use half::f16;

/// Rounds `x` to the nearest float16 (ties to even), overflowing to infinity like IEEE.
pub fn f16_from_f64(x: f64) -> f16 {
    if x.is_nan() {
        return f16::NAN;
    }
    let sign: u16 = if x.is_sign_negative() { 0x8000 } else { 0 };
    let a = x.abs();
    // Largest finite f16 is 65504; the midpoint to the next (virtual) value is 65520.
    if a >= 65520.0 {
        return f16::from_bits(sign | 0x7c00);
    }
    let bits = if a < 6.103515625e-05 {
        // Subnormal range: units of 2^-24 (exact scaling), may round up to the smallest normal.
        (a * 16_777_216.0).round_ties_even() as u16
    } else {
        let e = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1023; // -14..=15
        // a * 2^(10 - e), an exact power-of-two scaling built from its bits.
        let scale = f64::from_bits(((1023 + 10 - e) as u64) << 52);
        let m = (a * scale).round_ties_even() as u32; // 1024..=2048
        let (e, m) = if m == 2048 { (e + 1, 1024) } else { (e, m) };
        if e > 15 {
            0x7c00
        } else {
            (((e + 15) as u16) << 10) | (m - 1024) as u16
        }
    };
    f16::from_bits(sign | bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_half_away_from_double_rounding_cases() {
        for &x in &[
            0.0,
            1.0,
            -2.5,
            65504.0,
            1e-7,
            6e-8,
            3e-8,
            0.1,
            123.456,
            -70000.0,
            5.9604645e-8,
        ] {
            assert_eq!(f16_from_f64(x).to_bits(), f16::from_f64(x).to_bits(), "{x}");
        }
        // 23.86718718... is below the f16 midpoint 23.8671875 but rounds to it in float32.
        let x = 23.867_187_184_581_78_f64;
        assert_eq!(f16_from_f64(x).to_f32(), 23.859375);
        assert_eq!(f16::from_f64(x).to_f32(), 23.875);
        assert!(f16_from_f64(f64::NAN).is_nan());
        assert_eq!(f16_from_f64(65520.0), f16::INFINITY);
    }
}
