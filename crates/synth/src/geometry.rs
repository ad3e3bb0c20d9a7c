//! Plane geometry used by the map builder and the traffic simulation: points, arc-length
//! parameterised polylines, Bézier connectors and oriented-box overlap tests.

use std::f64::consts::PI;

/// A point or vector in the local (pre-offset) map frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Unit vector pointing at `angle` radians.
    pub fn from_angle(angle: f64) -> Self {
        Self::new(angle.cos(), angle.sin())
    }

    pub fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }

    pub fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }

    pub fn scale(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }

    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }

    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }

    pub fn dist(self, o: Vec2) -> f64 {
        self.sub(o).norm()
    }

    /// The vector turned 90° counter-clockwise (to the left of the direction of travel).
    pub fn left(self) -> Vec2 {
        Vec2::new(-self.y, self.x)
    }

    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }

    pub fn lerp(self, o: Vec2, t: f64) -> Vec2 {
        self.add(o.sub(self).scale(t))
    }
}

/// Wraps an angle into `[-π, π)`, the range WOMD headings use.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w >= PI { w - 2.0 * PI } else { w }
}

/// A polyline with cumulative arc lengths, so that agents can be placed by distance travelled.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Polyline {
    pub points: Vec<Vec2>,
    /// `cum[i]` is the arc length from `points[0]` to `points[i]`.
    pub cum: Vec<f64>,
}

impl Polyline {
    /// Builds the arc-length table. Consecutive duplicate points are kept out because they would
    /// give zero-length segments with undefined direction.
    pub fn new(points: Vec<Vec2>) -> Self {
        let mut pts: Vec<Vec2> = Vec::with_capacity(points.len());
        for p in points {
            if pts.last().is_none_or(|q: &Vec2| q.dist(p) > 1e-6) {
                pts.push(p);
            }
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                acc += p.dist(pts[i - 1]);
            }
            cum.push(acc);
        }
        Self { points: pts, cum }
    }

    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Segment index and fraction within it for arc length `s` (clamped to the polyline).
    pub fn locate(&self, s: f64) -> (usize, f64) {
        let n = self.points.len();
        if n < 2 {
            return (0, 0.0);
        }
        let s = s.clamp(0.0, self.length());
        let i = match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let seg = self.cum[i + 1] - self.cum[i];
        let f = if seg > 0.0 {
            (s - self.cum[i]) / seg
        } else {
            0.0
        };
        (i, f.clamp(0.0, 1.0))
    }

    /// The point at fractional index `(i, f)`.
    pub fn at_index(&self, i: usize, f: f64) -> Vec2 {
        if self.points.len() < 2 {
            return self.points.first().copied().unwrap_or_default();
        }
        self.points[i].lerp(self.points[i + 1], f)
    }

    /// Arc length at fractional index `(i, f)`.
    pub fn s_at_index(&self, i: usize, f: f64) -> f64 {
        if self.points.len() < 2 {
            return 0.0;
        }
        self.cum[i] + f * (self.cum[i + 1] - self.cum[i])
    }

    /// The point at arc length `s`; beyond the ends the polyline is extended along its end
    /// directions so that look-ahead queries stay well defined.
    pub fn point_at(&self, s: f64) -> Vec2 {
        let len = self.length();
        if s < 0.0 {
            return self.points[0].add(Vec2::from_angle(self.heading_at(0.0)).scale(s));
        }
        if s > len {
            let last = *self.points.last().expect("non-empty polyline");
            return last.add(Vec2::from_angle(self.heading_at(len)).scale(s - len));
        }
        let (i, f) = self.locate(s);
        self.at_index(i, f)
    }

    /// Direction of travel at arc length `s`, from the chord over ±1 m so that headings vary
    /// smoothly across the vertices of a finely sampled curve.
    pub fn heading_at(&self, s: f64) -> f64 {
        let len = self.length();
        let a = (s - 1.0).clamp(0.0, len);
        let b = (s + 1.0).clamp(0.0, len);
        let (ia, fa) = self.locate(a);
        let (ib, fb) = self.locate(b);
        let d = self.at_index(ib, fb).sub(self.at_index(ia, fa));
        if d.norm() < 1e-9 {
            let n = self.points.len();
            if n >= 2 {
                return self.points[n - 1].sub(self.points[n - 2]).angle();
            }
            return 0.0;
        }
        d.angle()
    }

    /// Arc length of the point of the polyline closest to `p`, and the distance to it.
    pub fn project(&self, p: Vec2) -> (f64, f64) {
        let mut best = (0.0, f64::INFINITY);
        for i in 0..self.points.len().saturating_sub(1) {
            let a = self.points[i];
            let d = self.points[i + 1].sub(a);
            let l2 = d.dot(d);
            let t = if l2 > 0.0 {
                (p.sub(a).dot(d) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist = a.add(d.scale(t)).dist(p);
            if dist < best.1 {
                best = (self.cum[i] + t * (self.cum[i + 1] - self.cum[i]), dist);
            }
        }
        best
    }

    /// Re-sampled copy at (about) `spacing` metres, keeping both ends.
    pub fn resampled(&self, spacing: f64) -> Polyline {
        let len = self.length();
        let n = ((len / spacing).ceil() as usize).max(1);
        Polyline::new(
            (0..=n)
                .map(|k| self.point_at(len * k as f64 / n as f64))
                .collect(),
        )
    }

    /// Arc lengths at which this polyline crosses `other` (segment intersections).
    pub fn crossings(&self, other: &Polyline) -> Vec<f64> {
        let mut out = Vec::new();
        for i in 0..self.points.len().saturating_sub(1) {
            let (p, p2) = (self.points[i], self.points[i + 1]);
            for j in 0..other.points.len().saturating_sub(1) {
                if let Some(t) = segment_intersection(p, p2, other.points[j], other.points[j + 1]) {
                    out.push(self.cum[i] + t * (self.cum[i + 1] - self.cum[i]));
                }
            }
        }
        out
    }
}

/// Fraction along `a→b` where it crosses `c→d`, if the closed segments intersect properly.
pub fn segment_intersection(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> Option<f64> {
    let r = b.sub(a);
    let s = d.sub(c);
    let den = r.cross(s);
    if den.abs() < 1e-12 {
        return None;
    }
    let q = c.sub(a);
    let t = q.cross(s) / den;
    let u = q.cross(r) / den;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some(t)
}

/// A cubic Bézier from `p0` leaving along `h0` to `p3` arriving along `h3`, with handles of
/// `handle` metres, re-sampled every `spacing` metres.
pub fn bezier_connector(
    p0: Vec2,
    h0: f64,
    p3: Vec2,
    h3: f64,
    handle: f64,
    spacing: f64,
) -> Polyline {
    let p1 = p0.add(Vec2::from_angle(h0).scale(handle));
    let p2 = p3.sub(Vec2::from_angle(h3).scale(handle));
    let dense: Vec<Vec2> = (0..=200)
        .map(|i| {
            let t = i as f64 / 200.0;
            let u = 1.0 - t;
            p0.scale(u * u * u)
                .add(p1.scale(3.0 * u * u * t))
                .add(p2.scale(3.0 * u * t * t))
                .add(p3.scale(t * t * t))
        })
        .collect();
    Polyline::new(dense).resampled(spacing)
}

/// An oriented rectangle (agent footprint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub center: Vec2,
    pub heading: f64,
    pub length: f64,
    pub width: f64,
}

impl OrientedBox {
    fn corners(&self) -> [Vec2; 4] {
        let f = Vec2::from_angle(self.heading).scale(self.length / 2.0);
        let l = Vec2::from_angle(self.heading)
            .left()
            .scale(self.width / 2.0);
        let c = self.center;
        [
            c.add(f).add(l),
            c.add(f).sub(l),
            c.sub(f).sub(l),
            c.sub(f).add(l),
        ]
    }

    /// Separating-axis test: true when the two rectangles share interior area.
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        let reach = (self.length.hypot(self.width) + other.length.hypot(other.width)) / 2.0;
        if self.center.dist(other.center) > reach {
            return false;
        }
        let (a, b) = (self.corners(), other.corners());
        for h in [self.heading, other.heading] {
            for axis in [Vec2::from_angle(h), Vec2::from_angle(h).left()] {
                let (amin, amax) = project_corners(&a, axis);
                let (bmin, bmax) = project_corners(&b, axis);
                if amax <= bmin || bmax <= amin {
                    return false;
                }
            }
        }
        true
    }
}

fn project_corners(c: &[Vec2; 4], axis: Vec2) -> (f64, f64) {
    c.iter()
        .map(|p| p.dot(axis))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// True when `p` lies inside the polygon (even-odd rule).
pub fn point_in_polygon(p: Vec2, poly: &[Vec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_arc_length_and_heading() {
        let p = Polyline::new(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ]);
        assert!((p.length() - 20.0).abs() < 1e-12);
        let q = p.point_at(15.0);
        assert!((q.x - 10.0).abs() < 1e-12 && (q.y - 5.0).abs() < 1e-12);
        assert!((p.heading_at(5.0)).abs() < 1e-12);
        assert!((p.heading_at(15.0) - PI / 2.0).abs() < 1e-12);
        let (s, d) = p.project(Vec2::new(12.0, 4.0));
        assert!((s - 14.0).abs() < 1e-9 && (d - 2.0).abs() < 1e-9);
    }

    #[test]
    fn wrap_angle_range() {
        for a in [-7.0, -PI, 0.0, PI, 3.5, 10.0] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn boxes_overlap_only_when_touching_area() {
        let a = OrientedBox {
            center: Vec2::new(0.0, 0.0),
            heading: 0.0,
            length: 4.0,
            width: 2.0,
        };
        let mut b = a;
        b.center = Vec2::new(3.9, 0.0);
        assert!(a.overlaps(&b));
        b.center = Vec2::new(4.1, 0.0);
        assert!(!a.overlaps(&b));
        b.center = Vec2::new(3.5, 3.0);
        b.heading = PI / 4.0;
        assert!(!a.overlaps(&b));
    }

    #[test]
    fn connector_ends_where_asked() {
        let c = bezier_connector(
            Vec2::new(0.0, 0.0),
            0.0,
            Vec2::new(10.0, 10.0),
            PI / 2.0,
            5.5,
            0.5,
        );
        assert!(c.points[0].dist(Vec2::new(0.0, 0.0)) < 1e-9);
        assert!(c.points.last().unwrap().dist(Vec2::new(10.0, 10.0)) < 1e-9);
        assert!(c.length() > 14.1 && c.length() < 20.0);
        assert!(point_in_polygon(
            Vec2::new(1.0, 1.0),
            &[
                Vec2::new(0.0, 0.0),
                Vec2::new(2.0, 0.0),
                Vec2::new(2.0, 2.0),
                Vec2::new(0.0, 2.0)
            ]
        ));
    }
}
