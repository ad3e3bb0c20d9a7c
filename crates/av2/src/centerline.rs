//! Lane centrelines as the AV2 API computes them (`ArgoverseStaticMap.get_lane_segment_centerline`):
//! both lane boundaries are resampled to [`NUM_CENTERLINE_INTERP_PTS`] points equally spaced in
//! chordal arc length (`interp_arc`) and the centreline is their point-wise midpoint
//! (`compute_midpoint_line`). The JSON's own `centerline` is not used by the API (its z is 0).
//!
//! The arithmetic follows NumPy operation by operation — including NumPy's pairwise summation for
//! the total arc length — so that the points agree bit for bit with the Python API on ordinary
//! lanes. Two deliberate departures, both where the API would return NaN or drop data:
//! - a sample that falls on a zero-length segment (duplicate consecutive points, where NumPy
//!   divides 0 by 0) takes the segment's start point, and a boundary of zero total length
//!   resamples to copies of its first point;
//! - when one boundary has a single point (a cul-de-sac, the API "pivots" around it and returns as
//!   many points as the other boundary has, in 2-D only), the z midpoint is kept as well.

use scene::MapPoint;

/// Points per resampled lane boundary / centreline (`NUM_CENTERLINE_INTERP_PTS` in av2).
pub const NUM_CENTERLINE_INTERP_PTS: usize = 10;

/// `t` points equally spaced in chordal arc length along `points` (the AV2 API's `interp_arc`,
/// 3-D chord lengths). An empty input gives an empty output; a single point is repeated.
pub fn interp_arc(t: usize, points: &[MapPoint]) -> Vec<MapPoint> {
    let n = points.len();
    if n == 0 || t == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![points[0]; t];
    }
    let chord: Vec<f64> = points
        .windows(2)
        .map(|w| {
            let (dx, dy, dz) = (w[1].x - w[0].x, w[1].y - w[0].y, w[1].z - w[0].z);
            (dx * dx + dy * dy + dz * dz).sqrt()
        })
        .collect();
    let total = numpy_sum(&chord);
    if total <= 0.0 || !total.is_finite() {
        // All points coincide (or the lengths overflow): NumPy would give NaN everywhere; the
        // only sensible arc is the first point.
        return vec![points[0]; t];
    }
    let norm: Vec<f64> = chord.iter().map(|c| c / total).collect();
    let mut cumarc = Vec::with_capacity(n);
    cumarc.push(0.0);
    let mut acc = 0.0;
    for (i, c) in norm.iter().enumerate() {
        // np.cumsum starts from the first element itself, not from 0 + first.
        acc = if i == 0 { *c } else { acc + c };
        cumarc.push(acc);
    }
    linspace_unit(t)
        .into_iter()
        .map(|e| {
            // np.digitize(x, bins) for increasing bins = number of bins <= x.
            let mut bin = cumarc.partition_point(|&c| c <= e);
            if bin == 0 || e <= 0.0 {
                bin = 1;
            }
            if bin >= n || e >= 1.0 {
                bin = n - 1;
            }
            let seg = norm[bin - 1];
            let s = if seg > 0.0 {
                (e - cumarc[bin - 1]) / seg
            } else {
                0.0
            };
            let (a, b) = (points[bin - 1], points[bin]);
            MapPoint::new(
                a.x + (b.x - a.x) * s,
                a.y + (b.y - a.y) * s,
                a.z + (b.z - a.z) * s,
            )
        })
        .collect()
}

/// The centreline between two lane boundaries (the AV2 API's `compute_midpoint_line` with
/// `num_interp_pts` points). `None` when a boundary is empty.
pub fn midpoint_line(
    left: &[MapPoint],
    right: &[MapPoint],
    num_interp_pts: usize,
) -> Option<Vec<MapPoint>> {
    if left.is_empty() || right.is_empty() {
        return None;
    }
    let mid = |a: &MapPoint, b: &MapPoint| {
        MapPoint::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0, (a.z + b.z) / 2.0)
    };
    if left.len() == 1 {
        return Some(right.iter().map(|r| mid(&left[0], r)).collect());
    }
    if right.len() == 1 {
        return Some(left.iter().map(|l| mid(&right[0], l)).collect());
    }
    let l = interp_arc(num_interp_pts, left);
    let r = interp_arc(num_interp_pts, right);
    Some(l.iter().zip(&r).map(|(a, b)| mid(a, b)).collect())
}

/// The AV2 centreline of a lane segment with these boundaries.
pub fn lane_centerline(left: &[MapPoint], right: &[MapPoint]) -> Option<Vec<MapPoint>> {
    midpoint_line(left, right, NUM_CENTERLINE_INTERP_PTS)
}

/// `np.linspace(0, 1, t)`: `i * (1 / (t - 1))`, with the last value forced to exactly 1.
fn linspace_unit(t: usize) -> Vec<f64> {
    if t == 1 {
        return vec![0.0];
    }
    let step = 1.0 / (t - 1) as f64;
    let mut v: Vec<f64> = (0..t).map(|i| i as f64 * step).collect();
    v[t - 1] = 1.0;
    v
}

/// `np.sum` of a contiguous float64 array: the reduction starts from the identity 0 and adds
/// NumPy's pairwise sum (8 interleaved accumulators per block of at most 128, recursive halving
/// above), which differs from a left-to-right sum in the last bits for 9 or more terms.
fn numpy_sum(a: &[f64]) -> f64 {
    0.0 + pairwise_sum(a)
}

fn pairwise_sum(a: &[f64]) -> f64 {
    const BLOCK: usize = 128;
    let n = a.len();
    if n < 8 {
        // NumPy starts this short loop from -0.0 so that an all-(-0.0) input keeps its sign.
        let mut res = -0.0;
        for x in a {
            res += x;
        }
        res
    } else if n <= BLOCK {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - (n % 8) {
            for (j, acc) in r.iter_mut().enumerate() {
                *acc += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for x in &a[i..] {
            res += x;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> MapPoint {
        MapPoint::new(x, y, 0.0)
    }

    #[test]
    fn straight_line_resamples_evenly() {
        let pts = [p(0.0, 0.0), p(3.0, 0.0), p(9.0, 0.0)];
        let out = interp_arc(10, &pts);
        assert_eq!(out.len(), 10);
        for (i, q) in out.iter().enumerate() {
            assert!((q.x - i as f64).abs() < 1e-12, "{i}: {q:?}");
            assert_eq!(q.y, 0.0);
        }
        // Like NumPy, the last point is interpolated on the last segment, not copied.
        assert!((out[9].x - 9.0).abs() < 1e-12);
    }

    #[test]
    fn endpoints_are_kept() {
        let pts = [p(1.5, -2.0), p(2.0, 7.25), p(-3.0, 11.0), p(-3.5, 12.0)];
        let out = interp_arc(10, &pts);
        assert_eq!(out[0], pts[0]);
        assert!((out[9].x - pts[3].x).abs() < 1e-12 && (out[9].y - pts[3].y).abs() < 1e-12);
    }

    #[test]
    fn duplicate_points_do_not_give_nan() {
        let pts = [p(0.0, 0.0), p(0.0, 0.0), p(4.0, 0.0), p(4.0, 0.0)];
        let out = interp_arc(5, &pts);
        assert!(out.iter().all(|q| q.x.is_finite()), "{out:?}");
        assert!((out[4].x - 4.0).abs() < 1e-12);
        assert_eq!(
            interp_arc(3, &[p(1.0, 1.0), p(1.0, 1.0)]),
            vec![p(1.0, 1.0); 3]
        );
    }

    #[test]
    fn midpoint_of_parallel_boundaries_is_the_middle() {
        let left = [p(0.0, 1.0), p(10.0, 1.0)];
        let right = [p(0.0, -1.0), p(5.0, -1.0), p(10.0, -1.0)];
        let c = lane_centerline(&left, &right).unwrap();
        assert_eq!(c.len(), NUM_CENTERLINE_INTERP_PTS);
        for q in &c {
            assert_eq!(q.y, 0.0);
        }
        assert_eq!(c[0].x, 0.0);
        assert!((c[9].x - 10.0).abs() < 1e-12);
    }

    #[test]
    fn single_point_boundary_pivots() {
        let left = [p(0.0, 2.0)];
        let right = [p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0)];
        let c = lane_centerline(&left, &right).unwrap();
        assert_eq!(c, vec![p(0.0, 1.0), p(0.5, 1.0), p(1.0, 1.0)]);
        assert!(lane_centerline(&[], &right).is_none());
    }

    #[test]
    fn pairwise_sum_matches_plain_sum_for_short_input_and_groups_long_input() {
        let a: Vec<f64> = (0..5).map(|i| 0.1 * i as f64).collect();
        assert_eq!(numpy_sum(&a), a.iter().fold(0.0, |s, x| s + x));
        // 16 terms: eight accumulators of two terms each, combined as a tree.
        let b: Vec<f64> = (1..=16).map(|i| 1.0 / i as f64).collect();
        let r: Vec<f64> = (0..8).map(|j| b[j] + b[j + 8]).collect();
        let tree = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        assert_eq!(numpy_sum(&b), tree);
        let long: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        assert_eq!(numpy_sum(&long), 499_500.0);
    }
}
