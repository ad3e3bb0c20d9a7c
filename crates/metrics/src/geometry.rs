//! Planar geometry of the overlap metric: oriented boxes and the area of their intersection.

/// Wraps an angle into [-π, π).
pub fn normalize_angle(angle: f64) -> f64 {
    use std::f64::consts::PI;
    (angle + PI).rem_euclid(2.0 * PI) - PI
}

/// The circular mean of two angles (direction of the sum of their unit vectors).
pub fn average_angle(a: f64, b: f64) -> f64 {
    (a.sin() + b.sin()).atan2(a.cos() + b.cos())
}

/// An oriented rectangle: centre, heading of its length axis, full length and width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub center_x: f64,
    pub center_y: f64,
    pub heading: f64,
    pub length: f64,
    pub width: f64,
}

impl OrientedBox {
    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (self.length.abs() / 2.0, self.width.abs() / 2.0);
        let (lx, ly) = (c * hl, s * hl);
        let (wx, wy) = (-s * hw, c * hw);
        let (x, y) = (self.center_x, self.center_y);
        [
            [x + lx - wx, y + ly - wy],
            [x + lx + wx, y + ly + wy],
            [x - lx + wx, y - ly + wy],
            [x - lx - wx, y - ly - wy],
        ]
    }

    fn is_degenerate(&self) -> bool {
        self.length == 0.0 || self.width == 0.0
    }

    /// Half the diagonal: every point of the box lies within this distance of the centre.
    fn radius(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }

    /// Area of the intersection of two boxes (0 when they are disjoint or only touch).
    pub fn intersection_area(&self, other: &OrientedBox) -> f64 {
        if self.is_degenerate() || other.is_degenerate() {
            // A box of zero length or width has no area to share; clipping against its
            // zero-length edges would be ill-defined.
            return 0.0;
        }
        let d = (self.center_x - other.center_x).hypot(self.center_y - other.center_y);
        if d > self.radius() + other.radius() {
            return 0.0;
        }
        let clip = other.corners();
        let mut poly: Vec<[f64; 2]> = self.corners().to_vec();
        let mut next = Vec::with_capacity(8);
        for i in 0..4 {
            let a = clip[i];
            let b = clip[(i + 1) % 4];
            clip_half_plane(&poly, a, b, &mut next);
            std::mem::swap(&mut poly, &mut next);
            if poly.is_empty() {
                return 0.0;
            }
        }
        polygon_area(&poly)
    }

    /// True when the intersection has positive area (the overlap-rate test).
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        self.intersection_area(other) > 0.0
    }
}

/// Keeps the part of `poly` on the left of the directed line a→b (Sutherland–Hodgman step).
fn clip_half_plane(poly: &[[f64; 2]], a: [f64; 2], b: [f64; 2], out: &mut Vec<[f64; 2]>) {
    out.clear();
    let side = |p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let n = poly.len();
    for i in 0..n {
        let p = poly[i];
        let q = poly[(i + 1) % n];
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            let t = sp / (sp - sq);
            out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
    }
}

fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n < 3 {
        return 0.0;
    }
    let twice: f64 = (0..n)
        .map(|i| {
            let p = poly[i];
            let q = poly[(i + 1) % n];
            p[0] * q[1] - q[0] * p[1]
        })
        .sum();
    (twice / 2.0).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(x: f64, y: f64, h: f64, l: f64, w: f64) -> OrientedBox {
        OrientedBox {
            center_x: x,
            center_y: y,
            heading: h,
            length: l,
            width: w,
        }
    }

    #[test]
    fn axis_aligned_overlap_area() {
        let a = bx(0.0, 0.0, 0.0, 4.0, 2.0);
        let b = bx(3.0, 0.5, 0.0, 4.0, 2.0);
        assert!((a.intersection_area(&b) - 1.0 * 1.5).abs() < 1e-12);
        assert!((b.intersection_area(&a) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn rotated_box_inside_and_disjoint() {
        let a = bx(0.0, 0.0, 0.3, 10.0, 10.0);
        let b = bx(0.5, 0.5, 1.1, 1.0, 1.0);
        assert!((a.intersection_area(&b) - 1.0).abs() < 1e-9);
        let far = bx(20.0, 0.0, 0.7, 4.0, 2.0);
        assert_eq!(a.intersection_area(&far), 0.0);
        // Diamond against a square: corners just apart along the diagonal.
        let sq = bx(0.0, 0.0, 0.0, 2.0, 2.0);
        let diamond = bx(
            1.0 + 2f64.sqrt() / 2.0 + 0.01,
            0.0,
            std::f64::consts::FRAC_PI_4,
            1.0,
            1.0,
        );
        assert!(!sq.overlaps(&diamond));
    }

    #[test]
    fn zero_size_boxes_never_overlap() {
        let a = bx(0.0, 0.0, 0.0, 0.0, 0.0);
        let b = bx(0.0, 0.0, 0.0, 4.0, 2.0);
        assert!(!a.overlaps(&b));
        assert!(!b.overlaps(&a));
    }

    #[test]
    fn angles() {
        assert!((normalize_angle(3.0 * std::f64::consts::PI) + std::f64::consts::PI).abs() < 1e-12);
        assert!((average_angle(3.0, -3.0).abs() - std::f64::consts::PI).abs() < 1e-9);
        assert!((average_angle(0.2, 0.4) - 0.3).abs() < 1e-12);
    }
}
