//! The L5Kit-style per-sample metrics of the RedMotion paper's Table 1 protocol (variant A):
//! availability-masked displacement (unavailable steps count as 0 but still count in the mean),
//! minADE, minFDE, the unit-variance Gaussian-mixture NLL and its RMSE, and the protocol's
//! aggregation (per class, mean over classes, mean over horizons).

use std::collections::BTreeMap;

use crate::error::{MetricsError, Result};

/// Metrics of one agent at one horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct L5kitSample {
    pub min_ade: f64,
    pub min_fde: f64,
    pub nll: f64,
    /// √(2·NLL/T).
    pub rmse: f64,
}

/// Per-sample metrics over the first `horizon` steps.
///
/// `ground_truth`: [T][2]; `modes`: K × [T][2]; `confidences`: K probabilities that sum to 1
/// (as L5Kit requires); `availability`: [T] in {0, 1}.
pub fn l5kit_metrics(
    ground_truth: &[[f64; 2]],
    modes: &[Vec<[f64; 2]>],
    confidences: &[f64],
    availability: &[f64],
    horizon: usize,
) -> Result<L5kitSample> {
    let t = horizon;
    if t == 0 || ground_truth.len() < t || availability.len() < t {
        return Err(MetricsError::invalid(format!(
            "horizon {t} needs at least {t} ground-truth points and availabilities (got {} and {})",
            ground_truth.len(),
            availability.len()
        )));
    }
    if modes.is_empty() || modes.len() != confidences.len() {
        return Err(MetricsError::invalid(format!(
            "{} modes and {} confidences (must be equal and non-zero)",
            modes.len(),
            confidences.len()
        )));
    }
    if let Some((k, m)) = modes.iter().enumerate().find(|(_, m)| m.len() < t) {
        return Err(MetricsError::invalid(format!(
            "mode {k} has {} points, horizon is {t}",
            m.len()
        )));
    }
    let sum: f64 = confidences.iter().sum();
    if confidences.iter().any(|c| !c.is_finite() || *c < 0.0) || (sum - 1.0).abs() > 1e-6 {
        return Err(MetricsError::invalid(format!(
            "confidences {confidences:?} must be non-negative probabilities summing to 1"
        )));
    }
    let mut min_ade = f64::INFINITY;
    let mut min_fde = f64::INFINITY;
    let mut log_terms = Vec::with_capacity(modes.len());
    for (mode, &c) in modes.iter().zip(confidences) {
        let mut dist_sum = 0.0;
        let mut sq_sum = 0.0;
        let mut last = 0.0;
        for step in 0..t {
            let a = availability[step];
            let dx = (ground_truth[step][0] - mode[step][0]) * a;
            let dy = (ground_truth[step][1] - mode[step][1]) * a;
            last = dx.hypot(dy);
            dist_sum += last;
            sq_sum += dx * dx + dy * dy;
        }
        min_ade = min_ade.min(dist_sum / t as f64);
        min_fde = min_fde.min(last);
        log_terms.push(c.ln() - 0.5 * sq_sum);
    }
    let max = log_terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let nll = -(log_terms.iter().map(|v| (v - max).exp()).sum::<f64>().ln()) - max;
    Ok(L5kitSample {
        min_ade,
        min_fde,
        nll,
        rmse: (2.0 * nll / t as f64).sqrt(),
    })
}

/// Running means of the protocol: per (class, horizon), then over classes and horizons.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct L5kitProtocol {
    /// (class name, horizon) → (sum of min_ade, sum of min_fde, sum of nll, count).
    sums: BTreeMap<(String, usize), [f64; 4]>,
}

/// Aggregated protocol numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct L5kitSummary {
    /// (class, horizon) → (min_ade, min_fde, nll) means.
    pub per_class: BTreeMap<(String, usize), (f64, f64, f64)>,
    /// horizon → (min_ade, min_fde) averaged over the classes.
    pub per_horizon: BTreeMap<usize, (f64, f64)>,
    /// meanADE / meanFDE: the per-horizon values averaged over the horizons.
    pub mean_ade: f64,
    pub mean_fde: f64,
}

impl L5kitProtocol {
    /// Adds one sample of `class` (vehicle, pedestrian, cyclist) at `horizon` steps.
    pub fn add(&mut self, class: &str, horizon: usize, s: &L5kitSample) {
        let e = self.sums.entry((class.to_string(), horizon)).or_default();
        e[0] += s.min_ade;
        e[1] += s.min_fde;
        e[2] += s.nll;
        e[3] += 1.0;
    }

    pub fn summary(&self) -> L5kitSummary {
        let per_class: BTreeMap<(String, usize), (f64, f64, f64)> = self
            .sums
            .iter()
            .map(|(k, s)| (k.clone(), (s[0] / s[3], s[1] / s[3], s[2] / s[3])))
            .collect();
        let mut per_horizon_acc: BTreeMap<usize, (f64, f64, f64)> = BTreeMap::new();
        for ((_, h), (a, f, _)) in &per_class {
            let e = per_horizon_acc.entry(*h).or_default();
            e.0 += a;
            e.1 += f;
            e.2 += 1.0;
        }
        let per_horizon: BTreeMap<usize, (f64, f64)> = per_horizon_acc
            .into_iter()
            .map(|(h, (a, f, n))| (h, (a / n, f / n)))
            .collect();
        let n = per_horizon.len().max(1) as f64;
        L5kitSummary {
            mean_ade: per_horizon.values().map(|v| v.0).sum::<f64>() / n,
            mean_fde: per_horizon.values().map(|v| v.1).sum::<f64>() / n,
            per_class,
            per_horizon,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unavailable_steps_count_as_zero_error() {
        let gt: Vec<[f64; 2]> = (0..4).map(|i| [i as f64, 0.0]).collect();
        let mode: Vec<[f64; 2]> = (0..4).map(|i| [i as f64, 2.0]).collect();
        let avail = [1.0, 1.0, 1.0, 0.0];
        let s = l5kit_metrics(&gt, &[mode], &[1.0], &avail, 4).unwrap();
        assert!((s.min_ade - 1.5).abs() < 1e-12); // (2+2+2+0)/4
        assert_eq!(s.min_fde, 0.0); // last step unavailable
        assert!((s.nll - 6.0).abs() < 1e-12); // 0.5 * (4+4+4), log 1 = 0
        assert!((s.rmse - 3f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn nll_is_a_log_sum_exp_over_modes() {
        let gt = vec![[0.0, 0.0]; 2];
        let near = vec![[0.0, 0.0]; 2];
        let far = vec![[0.0, 1.0]; 2];
        let s = l5kit_metrics(&gt, &[near, far], &[0.5, 0.5], &[1.0, 1.0], 2).unwrap();
        let expected = -(0.5f64 * 1.0 + 0.5 * (-1.0f64).exp()).ln();
        assert!((s.nll - expected).abs() < 1e-12);
        assert!(l5kit_metrics(&gt, std::slice::from_ref(&gt), &[0.7], &[1.0, 1.0], 2).is_err());
    }

    #[test]
    fn protocol_averages_classes_then_horizons() {
        let mut p = L5kitProtocol::default();
        let s = |a| L5kitSample {
            min_ade: a,
            min_fde: 2.0 * a,
            nll: 0.0,
            rmse: 0.0,
        };
        p.add("vehicle", 30, &s(1.0));
        p.add("vehicle", 30, &s(3.0));
        p.add("pedestrian", 30, &s(4.0));
        p.add("vehicle", 50, &s(6.0));
        let sum = p.summary();
        assert_eq!(sum.per_horizon[&30], (3.0, 6.0)); // (2 + 4) / 2
        assert_eq!(sum.mean_ade, 4.5); // (3 + 6) / 2
    }
}
