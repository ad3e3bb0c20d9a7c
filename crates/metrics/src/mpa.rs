//! MPA confidence rescoring of variant B (HPTR `WaymoPostProcessing.mpa_nms` with `use_ade`):
//! proposals close to a currently more confident one get a small fixed score, then every
//! agent's scores are renormalised. Trajectories are not modified. Plain arrays, no ML
//! dependency, so any post-processing (ours, or a user's on exported predictions) can use it.

use crate::error::{MetricsError, Result};

/// Per-type ADE thresholds in metres (vehicle, pedestrian, cyclist) of the tra-dec config.
pub const MPA_THRESHOLDS: [f32; 3] = [2.5, 1.0, 2.0];

/// Score given to a suppressed proposal before renormalisation.
pub const SUPPRESSED_SCORE: f32 = 1e-3;

/// Mean over steps of the per-step L2 distance between proposals `i` and `j` of one agent.
/// trajs: [K, T, 2] of that agent.
fn ade(trajs: &[f32], t: usize, i: usize, j: usize) -> f32 {
    let mut s = 0.0f32;
    for st in 0..t {
        let a = (i * t + st) * 2;
        let b = (j * t + st) * 2;
        let dx = trajs[a] - trajs[b];
        let dy = trajs[a + 1] - trajs[b + 1];
        s += (dx * dx + dy * dy).sqrt();
    }
    s / t as f32
}

/// Rescored probabilities, as the reference computes them.
///
/// For each valid agent, proposals are visited in descending *original* score; a proposal
/// whose ADE to some other proposal with a *current* score above its own is below the agent's
/// type threshold gets [`SUPPRESSED_SCORE`]. The comparison is with current scores, so a
/// suppressed proposal (now 1e-3) still suppresses proposals scored below 1e-3, and the
/// result depends on the visiting order. Scores are then renormalised to sum to 1. Invalid
/// agents are returned unchanged. The threshold of an agent is the sum of `thresholds` over
/// its one-hot type (0 for an agent of none of the three types: nothing is suppressed).
///
/// scores: [A, K] probabilities, trajs: [A, K, T, 2], types: [A, 3] one-hot, valid: [A].
pub fn mpa_rescore(
    scores: &[f32],
    trajs: &[f32],
    types: &[bool],
    valid: &[bool],
    k: usize,
    t: usize,
    thresholds: [f32; 3],
) -> Result<Vec<f32>> {
    let a = valid.len();
    if k == 0 || t == 0 {
        return Err(MetricsError::invalid(format!(
            "MPA: {k} proposals of {t} steps (both must be non-zero)"
        )));
    }
    if scores.len() != a * k || trajs.len() != a * k * t * 2 || types.len() != a * 3 {
        return Err(MetricsError::invalid(format!(
            "MPA: scores ({}) [A,K], trajs ({}) [A,K,T,2] and types ({}) [A,3] disagree with \
             A = {a} valid flags, K = {k}, T = {t}",
            scores.len(),
            trajs.len(),
            types.len()
        )));
    }
    let mut out = scores.to_vec();
    for ai in 0..a {
        if !valid[ai] {
            continue;
        }
        let thresh: f32 = (0..3)
            .filter(|&c| types[ai * 3 + c])
            .map(|c| thresholds[c])
            .sum();
        let orig = &scores[ai * k..(ai + 1) * k];
        let tr = &trajs[ai * k * t * 2..(ai + 1) * k * t * 2];
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&x, &y| orig[y].total_cmp(&orig[x]));
        let cur = &mut out[ai * k..(ai + 1) * k];
        for &i in &order {
            let suppressed = (0..k).any(|j| j != i && cur[j] > cur[i] && ade(tr, t, i, j) < thresh);
            if suppressed {
                cur[i] = SUPPRESSED_SCORE;
            }
        }
        let total: f32 = cur.iter().sum();
        if total > 0.0 {
            cur.iter_mut().for_each(|s| *s /= total);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// K straight proposals along x, proposal k at lateral offset `ys[k]`, T steps.
    fn lanes(ys: &[f32], t: usize) -> Vec<f32> {
        ys.iter()
            .flat_map(|&y| (0..t).flat_map(move |s| [s as f32, y]))
            .collect()
    }

    const VEHICLE: [bool; 3] = [true, false, false];
    const PEDESTRIAN: [bool; 3] = [false, true, false];

    #[test]
    fn near_duplicates_of_a_stronger_proposal_are_suppressed() {
        // Proposal 1 is 1 m from proposal 0 (vehicle threshold 2.5 m), proposal 2 is 5 m away.
        let scores = [0.6, 0.3, 0.1];
        let got = mpa_rescore(
            &scores,
            &lanes(&[0.0, 1.0, 5.0], 8),
            &VEHICLE,
            &[true],
            3,
            8,
            MPA_THRESHOLDS,
        )
        .unwrap();
        let total = 0.6 + SUPPRESSED_SCORE + 0.1;
        assert!((got[0] - 0.6 / total).abs() < 1e-6);
        assert!((got[1] - SUPPRESSED_SCORE / total).abs() < 1e-6);
        assert!((got[2] - 0.1 / total).abs() < 1e-6);
    }

    #[test]
    fn a_suppressed_proposal_still_outranks_scores_below_the_suppressed_score() {
        // Pedestrian (1 m). 0 suppresses 1 (0.9 m). 2 is 1.7 m from 0 but 0.8 m from 1: with
        // 2's score above 1e-3 it survives; with a score below 1e-3 the suppressed 1 (now at
        // 1e-3) suppresses it, raising it to 1e-3 - the reference's rule, order-dependent.
        let trajs = lanes(&[0.0, 0.9, 1.7], 4);
        let kept = mpa_rescore(
            &[0.7, 0.2, 0.1],
            &trajs,
            &PEDESTRIAN,
            &[true],
            3,
            4,
            MPA_THRESHOLDS,
        )
        .unwrap();
        assert!(kept[2] > kept[1]);
        assert!((kept[2] / kept[0] - 0.1 / 0.7).abs() < 1e-6);
        let raised = mpa_rescore(
            &[0.7, 0.2995, 0.0005],
            &trajs,
            &PEDESTRIAN,
            &[true],
            3,
            4,
            MPA_THRESHOLDS,
        )
        .unwrap();
        assert_eq!(raised[1], raised[2], "both at the suppressed score");
        assert!((raised[2] - SUPPRESSED_SCORE / (0.7 + 2.0 * SUPPRESSED_SCORE)).abs() < 1e-6);
    }

    #[test]
    fn invalid_agents_and_untyped_agents_keep_their_scores() {
        let trajs: Vec<f32> = [lanes(&[0.0, 0.1], 2), lanes(&[0.0, 0.1], 2)].concat();
        let scores = [0.8, 0.2, 0.6, 0.4];
        let types = [true, false, false, false, false, false];
        let got = mpa_rescore(
            &scores,
            &trajs,
            &types,
            &[false, true],
            2,
            2,
            MPA_THRESHOLDS,
        )
        .unwrap();
        assert_eq!(got[..2], scores[..2], "invalid: untouched");
        assert!((got[2] - 0.6).abs() < 1e-6 && (got[3] - 0.4).abs() < 1e-6);
    }

    #[test]
    fn shapes_that_disagree_are_errors() {
        let e = mpa_rescore(&[1.0], &[0.0; 4], &VEHICLE, &[true], 2, 1, MPA_THRESHOLDS);
        assert!(e.unwrap_err().to_string().contains("disagree"));
        assert!(mpa_rescore(&[], &[], &[], &[], 0, 1, MPA_THRESHOLDS).is_err());
    }
}
