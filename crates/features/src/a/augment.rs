//! Road Barlow Twins augmentation (view B of RBT pre-training, README 2.6): one rotation about
//! the target (angle ~ U(-10, 10) degrees) followed by one shift (tx, ty ~ U(-1, 1) m), applied to
//! the positions of all unpadded environment tokens. Types, order and mask are unchanged; ego and
//! future tensors are never augmented.

use crate::rng::Rng;

/// float32 degrees-to-radians factor, float32 pi / 180 in float32 (NumPy's `deg2rad` constant).
const DEG2RAD: f32 = std::f32::consts::PI / 180.0;

/// The parameters of one augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RbtParams {
    pub angle_deg: f32,
    pub shift: [f32; 2],
}

/// Ranges of [`RbtParams::draw`]; `Default` is the reference's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RbtRanges {
    pub max_angle_deg: f32,
    pub max_shift: f32,
}

impl Default for RbtRanges {
    fn default() -> Self {
        RbtRanges {
            max_angle_deg: 10.0,
            max_shift: 1.0,
        }
    }
}

impl RbtParams {
    /// Draws angle, then tx, then ty (the reference's order) from `rng`. The stream is ours, not
    /// torch's, so the values differ from the reference's for the same seed; the transform given
    /// the values is bit-exact.
    pub fn draw(rng: &mut Rng, ranges: &RbtRanges) -> Self {
        let angle_deg = rng.uniform_f32(-ranges.max_angle_deg, ranges.max_angle_deg);
        let tx = rng.uniform_f32(-ranges.max_shift, ranges.max_shift);
        let ty = rng.uniform_f32(-ranges.max_shift, ranges.max_shift);
        RbtParams {
            angle_deg,
            shift: [tx, ty],
        }
    }

    /// Applies the augmentation: theta = deg2rad(angle) in float32, c/s float32, then
    /// x' = x c - y s + tx, y' = y c + x s + ty in float64, stored float32.
    pub fn apply(&self, pos: &[[f32; 2]]) -> Vec<[f32; 2]> {
        let theta = self.angle_deg * DEG2RAD;
        // torch evaluates cos/sin of the float32 angle with the C library (correctly rounded
        // here), not with NumPy's SIMD kernel.
        let (c, s) = (theta.cos() as f64, theta.sin() as f64);
        let (tx, ty) = (self.shift[0] as f64, self.shift[1] as f64);
        pos.iter()
            .map(|&[x, y]| {
                let (x, y) = (x as f64, y as f64);
                [(x * c - y * s + tx) as f32, (y * c + x * s + ty) as f32]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_then_shift() {
        let p = RbtParams {
            angle_deg: 90.0,
            shift: [1.0, -1.0],
        };
        let out = p.apply(&[[2.0, 0.0]]);
        assert!((out[0][0] - 1.0).abs() < 1e-6 && (out[0][1] - 1.0).abs() < 1e-6);
        let mut rng = Rng::new(3);
        for _ in 0..100 {
            let d = RbtParams::draw(&mut rng, &RbtRanges::default());
            assert!(d.angle_deg.abs() <= 10.0 && d.shift.iter().all(|s| s.abs() <= 1.0));
        }
    }
}
