//! MPA confidence rescoring (HPTR `WaymoPostProcessing.mpa_nms`, `use_ade`), plain arrays.

use crate::error::{ModelError, Result};

/// Per-type ADE thresholds (veh, ped, cyc) in metres used by the tra-dec config.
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

/// Rescore: for each valid agent, visit proposals in descending original score; a proposal
/// within its type's ADE threshold of another proposal with a currently higher score gets
/// [`SUPPRESSED_SCORE`]; scores are then renormalised. Invalid agents are returned unchanged.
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
    if scores.len() != a * k
        || trajs.len() != a * k * t * 2
        || types.len() != a * 3
        || k == 0
        || t == 0
    {
        return Err(ModelError::Input {
            name: "mpa".into(),
            message: "scores [A,K], trajs [A,K,T,2], types [A,3] and valid [A] disagree".into(),
        });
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
