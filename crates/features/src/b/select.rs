//! Variant B stage-2 selections (README 3.4): the 8 targets per scene and, per target, the
//! nearest other agents, polylines and stop points, each with torch's tie order ([`topk`]).
//!
//! Inputs are the packed scene arrays (`history/agent/*`, `map/*`, `history/tl_stop/*`) as plain
//! slices so that both our packer and the reference's packed files can feed them.

use super::topk::topk_indices;

/// Target weights of evaluation mode: 10 * tracks_to_predict + (sdc + interest + predict) +
/// valid at the current step (int64 in the reference; exact in f64).
pub fn eval_target_weights(role: &[[bool; 3]], valid_now: &[bool]) -> Vec<f64> {
    role.iter()
        .zip(valid_now)
        .map(|(r, &v)| {
            let roles = r.iter().filter(|&&b| b).count() as f64;
            10.0 * f64::from(u8::from(r[2])) + roles + f64::from(u8::from(v))
        })
        .collect()
}

/// Training-mode weights: roles + valid now (no predict bonus).
pub fn train_target_weights(role: &[[bool; 3]], valid_now: &[bool]) -> Vec<f64> {
    role.iter()
        .zip(valid_now)
        .map(|(r, &v)| r.iter().filter(|&&b| b).count() as f64 + f64::from(u8::from(v)))
        .collect()
}

/// The `k` slots with the largest weights, in torch's order.
pub fn select_targets(weights: &[f64], k: usize) -> Vec<i64> {
    topk_indices(weights, k.min(weights.len()), true)
}

/// float32 distance as the reference computes it: sqrt(f32(dx*dx) + f32(dy*dy)).
pub fn distance_f32(p: [f32; 2], c: [f32; 2]) -> f32 {
    let dx = p[0] - c[0];
    let dy = p[1] - c[1];
    (dx * dx + dy * dy).sqrt()
}

/// Distances from `c` to `points`, +inf where `valid` is false or the index is `exclude`.
pub fn masked_distances(
    points: &[[f32; 2]],
    valid: &[bool],
    c: [f32; 2],
    exclude: Option<usize>,
) -> Vec<f64> {
    points
        .iter()
        .zip(valid)
        .enumerate()
        .map(|(j, (&p, &v))| {
            if !v || Some(j) == exclude {
                f64::INFINITY
            } else {
                distance_f32(p, c) as f64
            }
        })
        .collect()
}

/// The `k` nearest entries (smallest distances), in torch's order.
pub fn nearest(distances: &[f64], k: usize) -> Vec<i64> {
    topk_indices(distances, k.min(distances.len()), false)
}
