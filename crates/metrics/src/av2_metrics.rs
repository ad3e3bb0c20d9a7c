//! Argoverse 2 single-agent metrics for k = 1 and 6: minADE_k (two named conventions), minFDE_k,
//! MR_k (2 m) and brier-minFDE_k, per focal agent and as plain means over scenarios.
//!
//! The `av2` package only computes per-mode arrays; the aggregation follows the fixture
//! conventions: top k = rows by probability descending (stable on ties), best mode = smallest
//! FDE within the top k (the more probable one on ties).

use std::collections::BTreeMap;

use serde_json::{Value, json};

use crate::error::{MetricsError, Result};

/// The AV2 miss threshold on the final displacement, metres.
pub const AV2_MISS_THRESHOLD_M: f64 = 2.0;

/// The k values of the leaderboard.
pub const AV2_KS: [usize; 2] = [1, 6];

/// Metrics of one focal agent for one k.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Av2TopK {
    pub k: usize,
    /// Row indices (within the scenario's modes) of the top k, most probable first.
    pub top_rows: Vec<usize>,
    /// Row index of the best-FDE mode within the top k.
    pub best_row: usize,
    /// min over the top k of ADE (each metric its own minimum).
    pub min_ade_independent: f64,
    /// ADE of the best-FDE mode (Argoverse 1 API / QCNet convention; leaderboard-style).
    pub min_ade_fde_best: f64,
    pub min_fde: f64,
    /// 1 if the best FDE exceeds 2 m.
    pub miss: f64,
    /// FDE(best) + (1 − p_best)² with the probability as submitted.
    pub brier_min_fde: f64,
    /// The same with p renormalised over the top k.
    pub brier_min_fde_topk_renormalized: f64,
}

/// Per-mode values and per-k metrics of one focal agent.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Av2ScenarioMetrics {
    pub scenario_id: String,
    pub focal_track_id: String,
    pub probabilities: Vec<f64>,
    pub ade_per_mode: Vec<f64>,
    pub fde_per_mode: Vec<f64>,
    pub per_k: Vec<Av2TopK>,
}

/// ADE (mean L2 over the steps) and FDE (L2 at the last step) of one mode.
pub fn ade_fde(ground_truth: &[[f64; 2]], mode: &[[f64; 2]]) -> Result<(f64, f64)> {
    if ground_truth.is_empty() || mode.len() != ground_truth.len() {
        return Err(MetricsError::invalid(format!(
            "mode has {} points, ground truth {} (must be equal and non-zero)",
            mode.len(),
            ground_truth.len()
        )));
    }
    let d: Vec<f64> = ground_truth
        .iter()
        .zip(mode)
        .map(|(g, p)| (p[0] - g[0]).hypot(p[1] - g[1]))
        .collect();
    Ok((d.iter().sum::<f64>() / d.len() as f64, d[d.len() - 1]))
}

impl Av2ScenarioMetrics {
    /// Computes the metrics of one focal agent from its ground-truth future and the submitted
    /// modes `(probability, points)` in file order.
    pub fn compute(
        scenario_id: &str,
        focal_track_id: &str,
        ground_truth: &[[f64; 2]],
        modes: &[(f64, Vec<[f64; 2]>)],
    ) -> Result<Self> {
        let ctx = |e: MetricsError| MetricsError::Prediction {
            scenario_id: scenario_id.to_string(),
            object_id: None,
            what: format!("focal track {focal_track_id}: {e}"),
        };
        if modes.is_empty() {
            return Err(ctx(MetricsError::invalid("no predicted modes")));
        }
        if let Some((i, (p, _))) = modes
            .iter()
            .enumerate()
            .find(|(_, (p, _))| !(p.is_finite() && (0.0..=1.0).contains(p)))
        {
            return Err(ctx(MetricsError::invalid(format!(
                "mode {i} has probability {p}, expected a value in [0, 1]"
            ))));
        }
        let mut ade = Vec::with_capacity(modes.len());
        let mut fde = Vec::with_capacity(modes.len());
        for (i, (_, points)) in modes.iter().enumerate() {
            if points.iter().flatten().any(|v| !v.is_finite()) {
                return Err(ctx(MetricsError::invalid(format!(
                    "mode {i} has a non-finite point"
                ))));
            }
            let (a, f) = ade_fde(ground_truth, points)
                .map_err(|e| ctx(MetricsError::invalid(format!("mode {i}: {e}"))))?;
            ade.push(a);
            fde.push(f);
        }
        let probabilities: Vec<f64> = modes.iter().map(|(p, _)| *p).collect();
        let mut order: Vec<usize> = (0..modes.len()).collect();
        order.sort_by(|&a, &b| probabilities[b].total_cmp(&probabilities[a]));
        let per_k = AV2_KS
            .iter()
            .map(|&k| {
                let top: Vec<usize> = order.iter().copied().take(k).collect();
                let mut best = top[0];
                for &r in &top[1..] {
                    if fde[r] < fde[best] {
                        best = r;
                    }
                }
                let p_sum: f64 = top.iter().map(|&r| probabilities[r]).sum();
                let p_renorm = if p_sum > 0.0 {
                    probabilities[best] / p_sum
                } else {
                    1.0 / top.len() as f64
                };
                Av2TopK {
                    k,
                    best_row: best,
                    min_ade_independent: top.iter().map(|&r| ade[r]).fold(f64::INFINITY, f64::min),
                    min_ade_fde_best: ade[best],
                    min_fde: fde[best],
                    miss: if fde[best] > AV2_MISS_THRESHOLD_M {
                        1.0
                    } else {
                        0.0
                    },
                    brier_min_fde: fde[best] + (1.0 - probabilities[best]).powi(2),
                    brier_min_fde_topk_renormalized: fde[best] + (1.0 - p_renorm).powi(2),
                    top_rows: top,
                }
            })
            .collect();
        Ok(Self {
            scenario_id: scenario_id.to_string(),
            focal_track_id: focal_track_id.to_string(),
            probabilities,
            ade_per_mode: ade,
            fde_per_mode: fde,
            per_k,
        })
    }

    /// The metrics under the fixture key names (`minADE_6_fde_best`, `MR_1`, ...).
    pub fn named_values(&self) -> Vec<(String, f64)> {
        self.per_k
            .iter()
            .flat_map(|t| {
                let k = t.k;
                [
                    (format!("minADE_{k}_independent"), t.min_ade_independent),
                    (format!("minADE_{k}_fde_best"), t.min_ade_fde_best),
                    (format!("minFDE_{k}"), t.min_fde),
                    (format!("MR_{k}"), t.miss),
                    (format!("brier_minFDE_{k}"), t.brier_min_fde),
                    (
                        format!("brier_minFDE_{k}_topk_renormalized"),
                        t.brier_min_fde_topk_renormalized,
                    ),
                ]
            })
            .collect()
    }
}

/// Result of an AV2 evaluation: per-scenario values and plain means over scenarios.
#[derive(Debug, Clone, PartialEq)]
pub struct Av2Report {
    pub per_scenario: Vec<Av2ScenarioMetrics>,
    /// Keyed like the fixtures: `minADE_6_independent`, `minADE_6_fde_best`, `minFDE_6`, `MR_6`,
    /// `brier_minFDE_6`, `brier_minFDE_6_topk_renormalized`, and the same for k = 1.
    pub mean: BTreeMap<String, f64>,
}

impl Av2Report {
    /// Means over the scenarios (all zero for an empty list). The scenarios are put in
    /// scenario-id order first, so that the means do not depend on the order they were
    /// computed in (threads, shards): a merged evaluation is bit-identical to a single one.
    pub fn from_scenarios(mut per_scenario: Vec<Av2ScenarioMetrics>) -> Self {
        per_scenario.sort_by(|a, b| a.scenario_id.cmp(&b.scenario_id));
        let mut mean: BTreeMap<String, f64> = BTreeMap::new();
        for s in &per_scenario {
            for (k, v) in s.named_values() {
                *mean.entry(k).or_default() += v;
            }
        }
        let n = per_scenario.len().max(1) as f64;
        mean.values_mut().for_each(|v| *v /= n);
        Self { per_scenario, mean }
    }

    /// JSON with the fixture keys: `mean`, `num_scenarios`, `per_scenario`.
    pub fn to_json(&self) -> Value {
        let per: Vec<Value> = self
            .per_scenario
            .iter()
            .map(|s| {
                let mut o = serde_json::Map::new();
                o.insert("scenario_id".into(), json!(s.scenario_id));
                o.insert("focal_track_id".into(), json!(s.focal_track_id));
                o.insert("num_modes".into(), json!(s.probabilities.len()));
                o.insert("probability_per_row".into(), json!(s.probabilities));
                o.insert("ade_per_row".into(), json!(s.ade_per_mode));
                o.insert("fde_per_row".into(), json!(s.fde_per_mode));
                for (k, v) in s.named_values() {
                    o.insert(k, json!(v));
                }
                for t in &s.per_k {
                    o.insert(format!("best_mode_{}", t.k), json!(t.best_row));
                    o.insert(format!("topk_rows_{}", t.k), json!(t.top_rows));
                }
                Value::Object(o)
            })
            .collect();
        json!({
            "mean": self.mean,
            "num_scenarios": self.per_scenario.len(),
            "per_scenario": per,
        })
    }

    /// A text table of the means.
    pub fn to_table(&self) -> String {
        let g = |k: &str| self.mean.get(k).copied().unwrap_or(0.0);
        let mut out = format!(
            "{:<4} {:>14} {:>14} {:>9} {:>7} {:>14}\n",
            "k", "minADE(fdebest)", "minADE(indep)", "minFDE", "MR", "brier-minFDE"
        );
        for k in AV2_KS {
            out.push_str(&format!(
                "{:<4} {:>14.4} {:>14.4} {:>9.4} {:>7.4} {:>14.4}\n",
                k,
                g(&format!("minADE_{k}_fde_best")),
                g(&format!("minADE_{k}_independent")),
                g(&format!("minFDE_{k}")),
                g(&format!("MR_{k}")),
                g(&format!("brier_minFDE_{k}")),
            ));
        }
        out.push_str(&format!("{} scenarios\n", self.per_scenario.len()));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(offset_y: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n).map(|i| [i as f64, offset_y]).collect()
    }

    #[test]
    fn conventions_differ_when_best_fde_mode_is_not_best_ade() {
        let gt = line(0.0, 60);
        // Mode 0: offset 1 m everywhere (ADE 1, FDE 1). Mode 1: on the path but 0.5 m off at
        // the end only (ADE ~0.008, FDE 0.5)... make mode 1 worse in ADE and better in FDE.
        let mut m1 = line(3.0, 60);
        m1[59] = [59.0, 0.5];
        let modes = vec![(0.6, line(1.0, 60)), (0.4, m1)];
        let s = Av2ScenarioMetrics::compute("s", "1", &gt, &modes).unwrap();
        let k6 = &s.per_k[1];
        assert_eq!(k6.best_row, 1);
        assert!((k6.min_fde - 0.5).abs() < 1e-12);
        assert!((k6.min_ade_independent - 1.0).abs() < 1e-12);
        assert!(k6.min_ade_fde_best > 2.9);
        assert!((k6.brier_min_fde - (0.5 + 0.36)).abs() < 1e-12);
        let k1 = &s.per_k[0];
        assert_eq!(k1.top_rows, vec![0]);
        assert_eq!(k1.miss, 0.0);
        assert!((k1.brier_min_fde_topk_renormalized - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ties_keep_file_order_and_bad_probabilities_are_rejected() {
        let gt = line(0.0, 60);
        let modes = vec![(0.5, line(3.0, 60)), (0.5, line(3.0, 60))];
        let s = Av2ScenarioMetrics::compute("s", "1", &gt, &modes).unwrap();
        assert_eq!(s.per_k[0].top_rows, vec![0]);
        assert_eq!(s.per_k[1].best_row, 0);
        assert_eq!(s.per_k[1].miss, 1.0);
        let bad = vec![(1.5, line(0.0, 60))];
        let e = Av2ScenarioMetrics::compute("s", "1", &gt, &bad).unwrap_err();
        assert!(e.to_string().contains("probability 1.5"), "{e}");
        let short = vec![(1.0, line(0.0, 59))];
        assert!(Av2ScenarioMetrics::compute("s", "1", &gt, &short).is_err());
    }
}
