//! MTR-style non-maximum suppression on trajectory end points: how networks with more
//! proposals than the challenge takes (8 or 16, the paper's appendix) are reduced to 6 (hptr
//! `WaymoPostProcessing` with `mtr_nms_thresh`, the `batch_nms` of MTR).
//!
//! The reference, per agent: sort the proposals by score (descending); `keep` times, take the
//! proposal of highest *current* value, then zero the value of every proposal whose end point
//! lies within `dist` of the taken one (itself included) and mark the taken ones with −1. Once
//! every remaining proposal is covered, the rounds take the covered ones in score order. The
//! result depends on the visiting order: a proposal suppressed by an earlier pick cannot
//! suppress others.

/// Indices (into `scores`) of the `keep` proposals MTR's `batch_nms` returns, in its selection
/// order. `end_points[i]` is proposal i's last point; `scores` are its confidences. With no
/// more proposals than `keep`, or `dist <= 0` (NMS off), the top `keep` by descending score.
pub fn mtr_nms(end_points: &[[f64; 2]], scores: &[f32], dist: f64, keep: usize) -> Vec<usize> {
    let n = scores.len().min(end_points.len());
    // Descending by score; stable, so equal scores keep their proposal order.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    if n <= keep || dist <= 0.0 {
        // Nothing to suppress: the top `keep` by score.
        order.truncate(keep);
        return order;
    }
    let goal = |i: usize| end_points[order[i]];
    let covers = |i: usize, j: usize| {
        let (a, b) = (goal(i), goal(j));
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < dist
    };
    // The reference's running values, in float32 as its scores are.
    let mut value: Vec<f32> = order.iter().map(|&i| scores[i]).collect();
    let mut taken = vec![0.0f32; n];
    let mut out = Vec::with_capacity(keep);
    for _ in 0..keep {
        // argmax: the first of equal maxima.
        let mut cur = 0;
        for j in 1..n {
            if value[j] > value[cur] {
                cur = j;
            }
        }
        out.push(order[cur]);
        for (j, v) in value.iter_mut().enumerate() {
            if covers(cur, j) {
                *v *= 0.0;
            }
        }
        taken[cur] = -1.0;
        for (v, t) in value.iter_mut().zip(&taken) {
            *v += t;
        }
    }
    out
}

/// The proposals of `agents` agents (`k` each, `h` points of (x, y) each) reduced to `keep`:
/// by [`mtr_nms`] on the end points when `dist > 0`, else the `keep` highest scores (top-k).
/// conf: [A, K], traj: [A, K, H, 2] -> ([A, keep], [A, keep, H, 2]), each agent's kept
/// proposals in selection order.
pub fn reduce_proposals(
    conf: &[f32],
    traj: &[f32],
    agents: usize,
    k: usize,
    h: usize,
    keep: usize,
    dist: f64,
) -> (Vec<f32>, Vec<f32>) {
    let keep = keep.min(k);
    let mut c = Vec::with_capacity(agents * keep);
    let mut t = Vec::with_capacity(agents * keep * h * 2);
    for a in 0..agents {
        let scores = &conf[a * k..(a + 1) * k];
        let point = |m: usize, s: usize| {
            let base = ((a * k + m) * h + s) * 2;
            [traj[base] as f64, traj[base + 1] as f64]
        };
        let ends: Vec<[f64; 2]> = (0..k).map(|m| point(m, h - 1)).collect();
        for m in mtr_nms(&ends, scores, dist, keep) {
            c.push(scores[m]);
            let base = (a * k + m) * h * 2;
            t.extend_from_slice(&traj[base..base + h * 2]);
        }
    }
    (c, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eight proposals on a line (end points x = 0, 1, ..., 7 m), scores falling with x except
    /// that x = 2 scores highest. With 2.5 m: 2 covers 0..4 (|dx| < 2.5), then 5 is the best
    /// uncovered, covering 3..7; then only covered ones remain, taken in score order.
    #[test]
    fn suppression_follows_the_reference_rounds() {
        let ends: Vec<[f64; 2]> = (0..8).map(|x| [x as f64, 0.0]).collect();
        let scores = [0.20f32, 0.15, 0.30, 0.10, 0.08, 0.07, 0.06, 0.04];
        let kept = mtr_nms(&ends, &scores, 2.5, 6);
        assert_eq!(kept, vec![2, 5, 0, 1, 3, 4]);
    }

    /// Order dependence: a proposal that is suppressed by an earlier pick does not suppress
    /// its own neighbours. A (score 0.5, x = 0) covers B (0.4, x = 2); B would cover C (0.3,
    /// x = 4), but B is already covered, so C is taken second, before B.
    #[test]
    fn a_suppressed_proposal_does_not_suppress() {
        let ends = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [30.0, 0.0]];
        let scores = [0.5f32, 0.4, 0.3, 0.01];
        assert_eq!(mtr_nms(&ends, &scores, 2.5, 3), vec![0, 2, 3]);
        // Visiting B first (higher score) changes the outcome: B covers A and C.
        let scores = [0.4f32, 0.5, 0.3, 0.01];
        assert_eq!(mtr_nms(&ends, &scores, 2.5, 3), vec![1, 3, 0]);
    }

    #[test]
    fn top_k_without_suppression_and_fewer_proposals_than_kept() {
        let ends = vec![[0.0, 0.0]; 4];
        assert_eq!(mtr_nms(&ends, &[0.1, 0.4, 0.2, 0.3], 0.0, 2), vec![1, 3]);
        assert_eq!(mtr_nms(&ends, &[0.1, 0.4], 2.5, 6), vec![1, 0]);
        // Reduction of flat tensors: 1 agent, 3 proposals of 2 points, keep 2.
        let conf = [0.2f32, 0.5, 0.3];
        let traj: Vec<f32> = (0..3)
            .flat_map(|m| [0.0, 0.0, m as f32 * 10.0, 0.0])
            .collect();
        let (c, t) = reduce_proposals(&conf, &traj, 1, 3, 2, 2, 2.5);
        assert_eq!(c, vec![0.5, 0.3]);
        assert_eq!(t, vec![0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 20.0, 0.0]);
    }
}
