//! Metrics of a predictor: WOMD (official motion metrics) for WOMD scenes, AV2 (single-agent)
//! for AV2 scenes. [`Evaluator`] streams: scenes are added in chunks and only the metric
//! accumulators (and, on request, the forecasts) are kept.

use metrics::MotionMetricsConfig;
use metrics::av2_metrics::{Av2Report, Av2ScenarioMetrics};
use metrics::ground_truth::GtScenario;
use metrics::report::WomdReport;
use metrics::womd::WomdAccumulator;
use scene::Scenario;

use crate::Predictor;
use crate::error::Result;
use crate::forecast::SceneForecast;
use crate::targets::{Target, targets_checked};

/// The benchmark targets of every scene (see [`crate::targets::benchmark_targets`]).
pub fn benchmark_targets_of(scenes: &[Scenario]) -> Result<Vec<Vec<Target>>> {
    scenes.iter().map(targets_checked).collect()
}

/// The evaluation of one predictor, whatever the dataset.
#[derive(Debug, Clone)]
pub enum Evaluation {
    Womd(WomdReport),
    Av2(Av2Report),
}

impl Evaluation {
    /// minADE averaged as the benchmark reports it (WOMD: mean over the breakdowns; AV2:
    /// `minADE_6_independent`, mean over scenarios).
    pub fn min_ade(&self) -> f64 {
        match self {
            Evaluation::Womd(r) => r.mean.min_ade,
            Evaluation::Av2(r) => r
                .mean
                .get("minADE_6_independent")
                .copied()
                .unwrap_or(f64::NAN),
        }
    }

    /// minFDE averaged as [`Evaluation::min_ade`].
    pub fn min_fde(&self) -> f64 {
        match self {
            Evaluation::Womd(r) => r.mean.min_fde,
            Evaluation::Av2(r) => r.mean.get("minFDE_6").copied().unwrap_or(f64::NAN),
        }
    }

    /// Miss rate (WOMD: mean over breakdowns; AV2: `MR_6`).
    pub fn miss_rate(&self) -> f64 {
        match self {
            Evaluation::Womd(r) => r.mean.miss_rate,
            Evaluation::Av2(r) => r.mean.get("MR_6").copied().unwrap_or(f64::NAN),
        }
    }

    /// WOMD mAP (mean over the breakdowns); NaN for AV2, which has none.
    pub fn map(&self) -> f64 {
        match self {
            Evaluation::Womd(r) => r.mean.map,
            Evaluation::Av2(_) => f64::NAN,
        }
    }

    /// WOMD soft mAP (mean over the breakdowns); NaN for AV2.
    pub fn soft_map(&self) -> f64 {
        match self {
            Evaluation::Womd(r) => r.mean.soft_map,
            Evaluation::Av2(_) => f64::NAN,
        }
    }

    /// Leaderboard-style text.
    pub fn to_table(&self) -> String {
        match self {
            Evaluation::Womd(r) => r.to_table(),
            Evaluation::Av2(r) => {
                let mut s = format!(
                    "AV2 single-agent metrics (mean over {} scenarios)\n",
                    r.per_scenario.len()
                );
                for (k, v) in &r.mean {
                    s.push_str(&format!("  {k:<36} {v:>10.4}\n"));
                }
                s
            }
        }
    }

    /// JSON (the metrics crate's schema for WOMD; `{"av2": {metric: mean}, "scenarios": n}` for
    /// AV2).
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            Evaluation::Womd(r) => r.to_json(),
            Evaluation::Av2(r) => {
                serde_json::json!({ "av2": r.mean, "scenarios": r.per_scenario.len() })
            }
        }
    }
}

/// Everything an [`Evaluator`] has measured: every match and value (not averages), so that
/// the states of several processes (the shards of a cluster job) merge into exactly the
/// evaluation of one process over all their scenes ([`EvaluationState::merge`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvaluationState {
    womd: WomdAccumulator,
    av2: Vec<Av2ScenarioMetrics>,
    /// `Some(true)` once AV2 scenes were added, `Some(false)` for WOMD scenes.
    kind: Option<bool>,
    scenes: usize,
}

impl EvaluationState {
    /// Nothing measured yet.
    pub fn new(config: &MotionMetricsConfig) -> Self {
        Self {
            womd: WomdAccumulator::new(config.clone()),
            av2: Vec::new(),
            kind: None,
            scenes: 0,
        }
    }

    /// Scenes measured.
    pub fn scenes(&self) -> usize {
        self.scenes
    }

    /// Adds the measurements of `other` (another shard's). Fails when the two measured
    /// different datasets (WOMD and AV2) or used different metrics configs.
    pub fn merge(&mut self, other: &EvaluationState) -> Result<()> {
        let incompatible = |what: &str| crate::PredictError::Predictor {
            predictor: "-".into(),
            what: format!("cannot merge evaluations: {what}"),
        };
        match (self.kind, other.kind) {
            (Some(a), Some(b)) if a != b => return Err(incompatible("WOMD and AV2 scenes")),
            _ => {}
        }
        if !self.womd.can_merge(&other.womd) {
            return Err(incompatible("different metrics configs"));
        }
        self.kind = self.kind.or(other.kind);
        self.womd.merge(&other.womd);
        self.av2.extend_from_slice(&other.av2);
        self.scenes += other.scenes;
        Ok(())
    }

    /// The metrics of everything measured.
    pub fn finish(&self) -> Evaluation {
        if self.kind == Some(true) {
            Evaluation::Av2(Av2Report::from_scenarios(self.av2.clone()))
        } else {
            Evaluation::Womd(WomdReport::from_accumulator(&self.womd))
        }
    }
}

/// Streaming evaluation of one predictor.
///
/// The kind of metrics is fixed by the first chunk: AV2 metrics when its scenes are AV2 scenes,
/// WOMD metrics otherwise; a later chunk of the other kind is an error.
pub struct Evaluator {
    state: EvaluationState,
    keep_forecasts: bool,
    forecasts: Vec<SceneForecast>,
}

impl Evaluator {
    /// An empty evaluation; `keep_forecasts` keeps every forecast for [`Evaluator::forecasts`].
    pub fn new(config: &MotionMetricsConfig, keep_forecasts: bool) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            state: EvaluationState::new(config),
            keep_forecasts,
            forecasts: Vec::new(),
        })
    }

    /// Forecasts the benchmark targets of `scenes` with `predictor` and adds them.
    pub fn add(&mut self, predictor: &dyn Predictor, scenes: &[Scenario]) -> Result<()> {
        let targets = benchmark_targets_of(scenes)?;
        let forecasts = predictor.predict(scenes, &targets)?;
        self.add_forecasts(scenes, forecasts)
    }

    /// Adds forecasts made elsewhere (one per scene, in order).
    pub fn add_forecasts(
        &mut self,
        scenes: &[Scenario],
        forecasts: Vec<SceneForecast>,
    ) -> Result<()> {
        if scenes.is_empty() {
            return Ok(());
        }
        let is_av2 = scenes.iter().all(|s| s.av2.is_some());
        let kind = *self.state.kind.get_or_insert(is_av2);
        if kind != is_av2 {
            return Err(crate::PredictError::Scene {
                scenario_id: scenes[0].id.clone(),
                what: "WOMD and AV2 scenes cannot be evaluated together".into(),
            });
        }
        if forecasts.len() != scenes.len() {
            return Err(crate::PredictError::Predictor {
                predictor: "-".into(),
                what: format!("{} forecasts for {} scenes", forecasts.len(), scenes.len()),
            });
        }
        if is_av2 {
            let mut rows = Vec::new();
            for (s, f) in scenes.iter().zip(&forecasts) {
                rows.extend(f.to_av2_rows(s, 60)?);
            }
            let r = metrics::evaluate::evaluate_av2_predictions(scenes, &rows)?;
            self.state.av2.extend(r.per_scenario);
        } else {
            for (s, f) in scenes.iter().zip(&forecasts) {
                let p = f.to_womd(&self.state.womd.config)?;
                self.state
                    .womd
                    .add_scenario(&GtScenario::from_scene(s), &p)?;
            }
        }
        self.state.scenes += scenes.len();
        if self.keep_forecasts {
            self.forecasts.extend(forecasts);
        }
        Ok(())
    }

    /// Scenes added so far.
    pub fn scenes(&self) -> usize {
        self.state.scenes
    }

    /// The forecasts kept so far (empty unless `keep_forecasts`).
    pub fn forecasts(&self) -> &[SceneForecast] {
        &self.forecasts
    }

    /// Everything measured so far, for merging with other processes' evaluations.
    pub fn state(&self) -> &EvaluationState {
        &self.state
    }

    /// The metrics of everything added.
    pub fn finish(&self) -> Evaluation {
        self.state.finish()
    }
}

/// Evaluates `predictor` on in-memory `scenes` in chunks of 64; returns the metrics and the
/// forecasts.
pub fn evaluate(
    predictor: &dyn Predictor,
    scenes: &[Scenario],
    config: &MotionMetricsConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<(Evaluation, Vec<SceneForecast>)> {
    let mut ev = Evaluator::new(config, true)?;
    for part in scenes.chunks(64) {
        ev.add(predictor, part)?;
        progress(ev.scenes());
    }
    let eval = ev.finish();
    Ok((eval, ev.forecasts))
}
