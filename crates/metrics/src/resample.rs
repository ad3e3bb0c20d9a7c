//! Predicted points back to the track rate: the one upsampling that validation (`train`) and
//! forecasts (`predict`) use, so that a network's training-time and evaluation-time paths are
//! the same path. The predicted steps come from the network's configuration
//! (`model::ModelAConfig::predicted_steps` and its siblings).

/// Positions at every future step `0..horizon` from `points` predicted at the increasing
/// future `steps`, by linear interpolation that starts from `origin` (the position at the
/// current step, step −1). Steps after the last predicted one keep its position; a step
/// listed twice keeps the first point.
///
/// steps: [P], points: [P, 2] -> [horizon, 2]
pub fn upsample(
    origin: [f64; 2],
    steps: &[usize],
    points: &[[f64; 2]],
    horizon: usize,
) -> Vec<[f64; 2]> {
    let known = steps.len().min(points.len());
    let mut out = Vec::with_capacity(horizon);
    let (mut prev_t, mut prev) = (-1.0f64, origin);
    let mut k = 0;
    for t in 0..horizon {
        // Advance to the knot at or after `t`; `prev` is the last knot before it.
        while k < known && steps[k] < t {
            (prev_t, prev) = (steps[k] as f64, points[k]);
            k += 1;
        }
        if k == known {
            out.push(prev);
            continue;
        }
        let (t1, p1) = (steps[k] as f64, points[k]);
        let w = (t as f64 - prev_t) / (t1 - prev_t);
        out.push([
            prev[0] + w * (p1[0] - prev[0]),
            prev[1] + w * (p1[1] - prev[1]),
        ]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_rate_is_the_identity_and_the_last_point_is_held() {
        let p = vec![[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        assert_eq!(upsample([0.0, 0.0], &[0, 1, 2], &p, 3), p);
        assert_eq!(upsample([0.0, 0.0], &[0, 1, 2], &p, 4)[3], [3.0, 0.0]);
    }

    #[test]
    fn interpolates_from_the_origin_and_hits_the_points() {
        let up = upsample([0.0, 0.0], &[4, 9], &[[5.0, 0.0], [10.0, 5.0]], 10);
        assert_eq!(up.len(), 10);
        assert_eq!(up[4], [5.0, 0.0]);
        assert_eq!(up[9], [10.0, 5.0]);
        assert!((up[0][0] - 1.0).abs() < 1e-12);
        assert!((up[6][1] - 2.0).abs() < 1e-12);
        // A straight line x = step + 1 sampled every 5 steps comes back exactly.
        let line = upsample([0.0, 0.0], &[4, 9], &[[5.0, 0.0], [10.0, 0.0]], 10);
        for (s, q) in line.iter().enumerate() {
            assert!((q[0] - (s as f64 + 1.0)).abs() < 1e-12, "step {s}: {q:?}");
        }
    }

    #[test]
    fn irregular_steps_as_the_three_point_head() {
        // The 3 s / 5 s / 8 s head of the paper's three-point variant.
        let up = upsample(
            [0.0, 0.0],
            &[29, 49, 79],
            &[[30.0, 0.0], [50.0, 0.0], [80.0, 0.0]],
            80,
        );
        for (s, q) in up.iter().enumerate() {
            assert!((q[0] - (s as f64 + 1.0)).abs() < 1e-9, "step {s}: {q:?}");
        }
    }
}
