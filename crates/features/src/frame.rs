//! The agent-centric frame: origin at the target's current position, rotated so that its
//! current box heading points along +x. Both variants use it; the arithmetic variants below are
//! the ones the reference pipelines use (fixture README 2.4 and 3.4).

/// A target frame: world position `shift` and heading `yaw` (float32, as the references store
/// them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub shift: [f32; 2],
    pub yaw: f32,
    cos: f32,
    sin: f32,
}

/// float32 cos/sin of a float32 angle as NumPy computes them (`np.cos(np.float32)`): its SIMD
/// float32 kernel (Cody-Waite reduction by pi/2, then minimax polynomials evaluated with fused
/// multiply-adds; max error about 1.5 ulp). The reference's frames are built with it, so the
/// same rounding is needed for bit-exact coordinates.
pub fn cos_sin_f32(angle: f32) -> (f32, f32) {
    (numpy_trig_f32(angle, true), numpy_trig_f32(angle, false))
}

// The constants are written with every digit of their exact float32 values, as in NumPy.
#[allow(clippy::excessive_precision)]
fn numpy_trig_f32(x: f32, cosine: bool) -> f32 {
    if x.is_nan() {
        return f32::NAN;
    }
    let limit = if cosine { 71476.0625f32 } else { 117435.992f32 };
    if x.abs() > limit {
        // NumPy falls back to the C library outside the Cody-Waite range.
        return if cosine { x.cos() } else { x.sin() };
    }
    const TWO_OVER_PI: f32 = f32::from_bits(0x3f22f983); // 0x1.45f306p-1
    const PIO2_HIGH: f32 = f32::from_bits(0xbfc90fd8); // -0x1.921fb0p+00
    const PIO2_MED: f32 = f32::from_bits(0xb4a8885a); // -0x1.5110b4p-22
    const PIO2_LOW: f32 = f32::from_bits(0xa7c234c4); // -0x1.846988p-48
    let quadrant = (x * TWO_OVER_PI).round_ties_even();
    let mut r = quadrant.mul_add(PIO2_HIGH, x);
    r = quadrant.mul_add(PIO2_MED, r);
    r = quadrant.mul_add(PIO2_LOW, r);
    let r2 = r * r;
    let cos_poly = {
        let mut c = 2.430_112_448_055_297_136_306_762_695_312_5e-5_f32
            .mul_add(r2, -1.388_886_710_628_867_149_353_027_343_75e-3);
        c = c.mul_add(r2, 4.166_666_418_313_980_102_539_062_5e-2);
        c = c.mul_add(r2, -0.5);
        c.mul_add(r2, 1.0)
    };
    let sin_poly = {
        let mut s = 2.760_012_648_650_445_044_040_679_931_640_625e-6_f32
            .mul_add(r2, -1.984_260_452_445_596_456_527_709_960_937_5e-4);
        s = s.mul_add(r2, 8.333_333_767_950_534_820_556_640_625e-3);
        s = s.mul_add(r2, -0.166_666_671_633_720_397_949_218_75);
        s = s.mul_add(r2, 0.0);
        s.mul_add(r, r)
    };
    let mut q = quadrant as i32;
    if cosine {
        q += 1;
    }
    let v = if q & 1 == 0 { sin_poly } else { cos_poly };
    if q & 2 == 2 { -v } else { v }
}

impl Frame {
    /// The frame at world position `shift` with heading `yaw`.
    pub fn new(shift: [f32; 2], yaw: f32) -> Self {
        let (cos, sin) = cos_sin_f32(yaw);
        Frame {
            shift,
            yaw,
            cos,
            sin,
        }
    }

    /// float32 cos / sin of the heading.
    pub fn cos_sin(&self) -> (f32, f32) {
        (self.cos, self.sin)
    }

    /// World -> local in float32 with fused multiply-adds: x' = fma(dy, s, dx c),
    /// y' = fma(dy, c, dx (-s)) (the reference's float32 matmul kernel of the fixtures).
    pub fn to_local_f32(&self, p: [f32; 2]) -> [f32; 2] {
        let dx = p[0] - self.shift[0];
        let dy = p[1] - self.shift[1];
        [
            dy.mul_add(self.sin, dx * self.cos),
            dy.mul_add(self.cos, dx * -self.sin),
        ]
    }

    /// World -> local in float64 (float32 inputs and frame widened), as for roadgraph rows.
    pub fn to_local_f64(&self, p: [f32; 2]) -> [f64; 2] {
        let dx = p[0] as f64 - self.shift[0] as f64;
        let dy = p[1] as f64 - self.shift[1] as f64;
        let (c, s) = (self.cos as f64, self.sin as f64);
        [dx * c + dy * s, dx * -s + dy * c]
    }

    /// Local -> world in float64: p = R(psi) local + shift. Used to map predictions back.
    pub fn to_world(&self, local: [f64; 2]) -> [f64; 2] {
        let (c, s) = (self.cos as f64, self.sin as f64);
        [
            local[0] * c - local[1] * s + self.shift[0] as f64,
            local[0] * s + local[1] * c + self.shift[1] as f64,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_world_round_trip() {
        let f = Frame::new([10.0, -5.0], 0.7);
        let p = [13.5f32, -1.25];
        let l = f.to_local_f64(p);
        let w = f.to_world(l);
        // float32 cos^2 + sin^2 is not exactly 1: micrometre-level round-trip error.
        assert!((w[0] - 13.5).abs() < 1e-5 && (w[1] + 1.25).abs() < 1e-5);
        // The heading direction maps to +x.
        let ahead = [10.0 + 0.7f32.cos() * 2.0, -5.0 + 0.7f32.sin() * 2.0];
        let l = f.to_local_f32(ahead);
        assert!((l[0] - 2.0).abs() < 1e-5 && l[1].abs() < 1e-5);
    }
}
