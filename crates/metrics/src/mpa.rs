//! MPA-style confidence rescoring (RedMotion spec 4C, model B): suppress proposals that lie
//! within a type-dependent ADE distance of a more confident surviving proposal, then
//! renormalise. Plain-array post-processing; trajectories are not modified.

use scene::ObjectType;

use crate::error::{MetricsError, Result};

/// Score given to a suppressed proposal before renormalisation.
pub const SUPPRESSED_SCORE: f64 = 1e-3;

/// The ADE threshold by object type: vehicle 2.5 m, pedestrian 1.0 m, cyclist 2.0 m. Other and
/// unset objects use the vehicle threshold (the reference configures only the three classes).
pub fn mpa_threshold(object_type: ObjectType) -> f64 {
    match object_type {
        ObjectType::Pedestrian => 1.0,
        ObjectType::Cyclist => 2.0,
        ObjectType::Vehicle | ObjectType::Other | ObjectType::Unset => 2.5,
    }
}

/// Numerically stable softmax.
pub fn softmax(logits: &[f64]) -> Vec<f64> {
    let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

/// Mean per-step L2 distance between two proposals.
fn ade(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / a.len() as f64
}

/// Rescored probabilities of one agent's proposals.
///
/// `logits`: K raw scores; `trajectories`: K paths of equal, non-zero length. Proposals are
/// visited by descending softmax score; one within `threshold_m` (ADE) of a more confident
/// proposal that was not itself suppressed gets [`SUPPRESSED_SCORE`]; the result sums to 1.
pub fn mpa_rescore(
    logits: &[f64],
    trajectories: &[Vec<[f64; 2]>],
    threshold_m: f64,
) -> Result<Vec<f64>> {
    let k = logits.len();
    if k == 0 || trajectories.len() != k {
        return Err(MetricsError::invalid(format!(
            "{k} logits and {} trajectories (must be equal and non-zero)",
            trajectories.len()
        )));
    }
    let t = trajectories[0].len();
    if t == 0 || trajectories.iter().any(|p| p.len() != t) {
        return Err(MetricsError::invalid(
            "trajectories must have the same non-zero length",
        ));
    }
    if logits.iter().any(|l| !l.is_finite())
        || trajectories
            .iter()
            .flatten()
            .flatten()
            .any(|v| !v.is_finite())
    {
        return Err(MetricsError::invalid(
            "logits and trajectories must be finite",
        ));
    }
    let original = softmax(logits);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| original[b].total_cmp(&original[a]));
    let mut scores = original.clone();
    let mut kept: Vec<usize> = Vec::with_capacity(k);
    for &i in &order {
        let suppressed = kept.iter().any(|&j| {
            original[j] > original[i] && ade(&trajectories[i], &trajectories[j]) < threshold_m
        });
        if suppressed {
            scores[i] = SUPPRESSED_SCORE;
        } else {
            kept.push(i);
        }
    }
    let sum: f64 = scores.iter().sum();
    Ok(scores.iter().map(|s| s / sum).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(y: f64) -> Vec<[f64; 2]> {
        (0..80).map(|i| [i as f64, y]).collect()
    }

    #[test]
    fn near_duplicates_of_a_stronger_proposal_are_suppressed() {
        let logits = [2.0, 1.0, 0.5];
        // Proposal 1 is 1 m from proposal 0 (suppressed at 2.5 m), proposal 2 is 5 m away.
        let trajs = vec![path(0.0), path(1.0), path(5.0)];
        let p = mpa_rescore(&logits, &trajs, mpa_threshold(ObjectType::Vehicle)).unwrap();
        let sm = softmax(&logits);
        let total = sm[0] + SUPPRESSED_SCORE + sm[2];
        assert!((p[0] - sm[0] / total).abs() < 1e-12);
        assert!((p[1] - SUPPRESSED_SCORE / total).abs() < 1e-12);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_suppressed_proposal_does_not_suppress_others() {
        // 0 suppresses 1 (0.9 m apart at the pedestrian threshold 1 m); 2 is 0.8 m from 1 but
        // 1.7 m from 0, so it survives.
        let trajs = vec![path(0.0), path(0.9), path(1.7)];
        let p = mpa_rescore(
            &[3.0, 2.0, 1.0],
            &trajs,
            mpa_threshold(ObjectType::Pedestrian),
        )
        .unwrap();
        let sm = softmax(&[3.0, 2.0, 1.0]);
        assert!(p[2] > p[1]);
        assert!((p[2] / p[0] - sm[2] / sm[0]).abs() < 1e-12);
        assert!(mpa_rescore(&[1.0], &[], 1.0).is_err());
    }
}
