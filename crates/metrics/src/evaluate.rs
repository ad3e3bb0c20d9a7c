//! Entry points for the CLI and for training code: evaluate WOMD submissions against scenario
//! shards (streaming, all cores, bounded memory), validate submissions, evaluate AV2
//! submissions, and the same on in-memory scenarios and predictions.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use scene::Scenario;
use scene::shard::{RecordFilter, Shard};

use crate::av2_metrics::{Av2Report, Av2ScenarioMetrics};
use crate::config::MotionMetricsConfig;
use crate::error::{MetricsError, Result};
use crate::ground_truth::GtScenario;
use crate::prediction::ScenarioPrediction;
use crate::report::WomdReport;
use crate::submission::av2_parquet::{Av2SubmissionRow, read_av2_submission};
use crate::submission::womd_file::{predictions_from_submission, read_submission};
use crate::validate::{ScenarioRequirements, ValidationReport, validate, validate_shard};
use crate::womd::WomdAccumulator;

/// Scenarios evaluated together by the thread pool while a shard is being read: large enough to
/// keep all cores busy, small enough to bound memory (WOMD scenarios are ~1 MB each).
const SCENARIO_BATCH: usize = 32;

/// Checks that a scenario's prediction covers exactly its tracks_to_predict objects (the
/// official `ValidatePredictions`), then adds it.
fn add_checked(
    acc: &mut WomdAccumulator,
    scenario: &Scenario,
    prediction: &ScenarioPrediction,
) -> Result<()> {
    let required: HashSet<i32> = ScenarioRequirements::from_scenario(scenario)
        .required_ids
        .into_iter()
        .collect();
    let predicted: HashSet<i32> = prediction
        .groups
        .iter()
        .flat_map(|g| {
            g.modes
                .iter()
                .flat_map(|m| m.agents.iter().map(|a| a.object_id))
        })
        .collect();
    if let Some(missing) = required.difference(&predicted).min() {
        return Err(MetricsError::Prediction {
            scenario_id: scenario.id.clone(),
            object_id: Some(*missing),
            what: "tracks_to_predict object has no prediction".into(),
        });
    }
    let gt = GtScenario::from_scene(scenario);
    acc.add_scenario(&gt, prediction)
}

fn index_predictions(
    predictions: &[ScenarioPrediction],
) -> Result<HashMap<&str, &ScenarioPrediction>> {
    let mut by_id = HashMap::with_capacity(predictions.len());
    for p in predictions {
        if by_id.insert(p.scenario_id.as_str(), p).is_some() {
            return Err(MetricsError::Prediction {
                scenario_id: p.scenario_id.clone(),
                object_id: None,
                what: "scenario appears more than once in the predictions".into(),
            });
        }
    }
    Ok(by_id)
}

fn not_found(predictions: &[ScenarioPrediction], seen: &HashSet<String>) -> Result<()> {
    match predictions.iter().find(|p| !seen.contains(&p.scenario_id)) {
        Some(p) => Err(MetricsError::Prediction {
            scenario_id: p.scenario_id.clone(),
            object_id: None,
            what: "scenario of the predictions is not in the ground truth".into(),
        }),
        None => Ok(()),
    }
}

/// WOMD metrics of in-memory predictions against in-memory scenarios. Only scenarios named in
/// `predictions` are evaluated (as the official code does); each must be among `scenarios`.
pub fn evaluate_predictions(
    config: &MotionMetricsConfig,
    scenarios: &[Scenario],
    predictions: &[ScenarioPrediction],
) -> Result<WomdReport> {
    config.validate()?;
    let by_id = index_predictions(predictions)?;
    let acc = scenarios
        .par_iter()
        .filter_map(|s| by_id.get(s.id.as_str()).map(|p| (s, *p)))
        .try_fold(
            || WomdAccumulator::new(config.clone()),
            |mut acc, (s, p)| add_checked(&mut acc, s, p).map(|_| acc),
        )
        .try_reduce(
            || WomdAccumulator::new(config.clone()),
            |mut a, b| {
                a.merge(&b);
                Ok(a)
            },
        )?;
    let seen: HashSet<String> = scenarios.iter().map(|s| s.id.clone()).collect();
    not_found(predictions, &seen)?;
    Ok(WomdReport::from_accumulator(&acc))
}

/// Opens one file as a stream of the decoded items its record filter keeps.
type OpenShard<'a, I> =
    dyn Fn(&Path, RecordFilter) -> Result<Box<dyn Iterator<Item = Result<I>>>> + Sync + 'a;

/// Streams the items of all shards through `f` with bounded memory: shards in parallel, and
/// within a shard batches of items in parallel. Returns every scenario id seen.
#[allow(clippy::too_many_arguments)]
fn stream_shards<I: Send + Sync, T: Send>(
    shards: &[(PathBuf, RecordFilter)],
    open: &OpenShard<'_, I>,
    id_of: fn(&I) -> &str,
    wanted: &(dyn Fn(&str) -> bool + Sync),
    identity: &(dyn Fn() -> T + Sync),
    f: &(dyn Fn(&mut T, &I) -> Result<()> + Sync),
    merge: &(dyn Fn(&mut T, T) + Sync),
) -> Result<(T, Vec<String>)> {
    let parts: Vec<(T, Vec<String>)> = shards
        .par_iter()
        .map(|(shard, filter)| -> Result<(T, Vec<String>)> {
            let mut acc = identity();
            let mut seen = Vec::new();
            let mut batch: Vec<I> = Vec::with_capacity(SCENARIO_BATCH);
            let run = |acc: &mut T, batch: &mut Vec<I>| -> Result<()> {
                let part = batch
                    .par_iter()
                    .try_fold(identity, |mut a, s| f(&mut a, s).map(|_| a))
                    .try_reduce(identity, |mut a, b| {
                        merge(&mut a, b);
                        Ok(a)
                    })?;
                merge(acc, part);
                batch.clear();
                Ok(())
            };
            for item in open(shard, *filter)? {
                let item = item?;
                seen.push(id_of(&item).to_string());
                if wanted(id_of(&item)) {
                    batch.push(item);
                    if batch.len() == SCENARIO_BATCH {
                        run(&mut acc, &mut batch)?;
                    }
                }
            }
            run(&mut acc, &mut batch)?;
            Ok((acc, seen))
        })
        .collect::<Result<_>>()?;
    let mut total = identity();
    let mut seen = Vec::new();
    for (part, ids) in parts {
        merge(&mut total, part);
        seen.extend(ids);
    }
    Ok((total, seen))
}

/// Full scene-model scenarios of a WOMD shard.
fn open_scenarios(
    path: &Path,
    filter: RecordFilter,
) -> Result<Box<dyn Iterator<Item = Result<Scenario>>>> {
    let reader = scene::womd::ScenarioReader::open(path)?.only(filter);
    Ok(Box::new(reader.map(|r| r.map_err(MetricsError::from))))
}

/// Only the metric-relevant ground truth of a WOMD shard (map features are skipped unparsed).
fn open_ground_truth(
    path: &Path,
    filter: RecordFilter,
) -> Result<Box<dyn Iterator<Item = Result<GtScenario>>>> {
    let reader = scene::tfrecord::RecordReader::open(path)?.only(filter);
    let path = path.to_path_buf();
    Ok(Box::new(reader.map(move |r| {
        let record = r?;
        GtScenario::decode_record(&path, &record)
    })))
}

/// Checks the required ids of streamed ground truth, then adds it.
fn add_gt_checked(
    acc: &mut WomdAccumulator,
    gt: &GtScenario,
    prediction: &ScenarioPrediction,
) -> Result<()> {
    let predicted: HashSet<i32> = prediction
        .groups
        .iter()
        .flat_map(|g| {
            g.modes
                .iter()
                .flat_map(|m| m.agents.iter().map(|a| a.object_id))
        })
        .collect();
    if let Some(missing) = gt
        .required_ids()
        .into_iter()
        .find(|id| !predicted.contains(id))
    {
        return Err(MetricsError::Prediction {
            scenario_id: gt.scenario_id.clone(),
            object_id: Some(missing),
            what: "tracks_to_predict object has no prediction".into(),
        });
    }
    acc.add_scenario(gt, prediction)
}

/// WOMD metrics of a submission file (`.binproto`/`.bin` or `.tar.gz`) against WOMD Scenario
/// TFRecords (`scenario_paths`: files, directories or globs). Only the scenarios named in the
/// submission are evaluated; one of them missing from the ground truth is an error.
///
/// The fast path: the ground truth is read with [`GtScenario::decode_record`], which skips map
/// features and signal states unparsed, and the submission is not validated. For ground truth
/// or submissions that may be damaged use [`evaluate_womd_validated`] (what `redmotion
/// evaluate` and the Python `metrics.evaluate` do): its full decode rejects what the official
/// parser rejects.
pub fn evaluate_womd(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
) -> Result<WomdReport> {
    let part = evaluate_womd_shard(scenario_paths, submission, config, Shard::WHOLE)?;
    WomdPartial::merge_all(vec![part])
}

/// [`evaluate_womd`] on one shard of the ground truth (see [`scene::shard`]): the partial
/// state that [`WomdPartial::merge_all`] turns into the report of the whole, bit-identical to
/// [`evaluate_womd`] over all of it.
pub fn evaluate_womd_shard(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
    shard: Shard,
) -> Result<WomdPartial> {
    config.validate()?;
    let loaded = read_submission(submission)?;
    let predictions = predictions_from_submission(&loaded.submission)?;
    let by_id = index_predictions(&predictions)?;
    let files = shard.select(&scene::inputs::expand(scenario_paths)?);
    let (accumulator, seen) = stream_shards(
        &files,
        &open_ground_truth,
        |g: &GtScenario| g.scenario_id.as_str(),
        &|id| by_id.contains_key(id),
        &|| WomdAccumulator::new(config.clone()),
        &|acc, g| add_gt_checked(acc, g, by_id[g.scenario_id.as_str()]),
        &|a, b| a.merge(&b),
    )?;
    let seen: HashSet<String> = seen.into_iter().collect();
    let (mut evaluated, mut unmatched): (Vec<String>, Vec<String>) = predictions
        .iter()
        .map(|p| p.scenario_id.clone())
        .partition(|id| seen.contains(id));
    evaluated.sort();
    unmatched.sort();
    Ok(WomdPartial {
        shard,
        accumulator,
        evaluated,
        unmatched,
    })
}

/// What one shard of a WOMD evaluation found: every match and value (not averages), and which
/// scenarios of the submission it did and did not find in its part of the ground truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WomdPartial {
    pub shard: Shard,
    pub accumulator: WomdAccumulator,
    /// Scenarios of the submission evaluated here (sorted).
    pub evaluated: Vec<String>,
    /// Scenarios of the submission not in this shard's ground truth (sorted).
    pub unmatched: Vec<String>,
}

impl WomdPartial {
    /// The report of the union of `parts` (in any order): exactly the report of one evaluation
    /// over the same data. Fails as that evaluation would when a scenario of a submission is in
    /// no part's ground truth, and when parts disagree on the metrics config or evaluated a
    /// scenario twice.
    pub fn merge_all(parts: Vec<WomdPartial>) -> Result<WomdReport> {
        let mut parts = parts.into_iter();
        let first = parts
            .next()
            .ok_or_else(|| MetricsError::invalid("no partial evaluation to merge"))?;
        let mut coverage = Coverage::default();
        coverage.add(first.shard, first.evaluated, first.unmatched)?;
        let mut acc = first.accumulator;
        for p in parts {
            if !acc.can_merge(&p.accumulator) {
                return Err(MetricsError::invalid(format!(
                    "shard {} was evaluated with another metrics config",
                    p.shard
                )));
            }
            acc.merge(&p.accumulator);
            coverage.add(p.shard, p.evaluated, p.unmatched)?;
        }
        coverage.check("scenario of the predictions is not in the ground truth")?;
        Ok(WomdReport::from_accumulator(&acc))
    }
}

/// Which scenarios of a submission the merged parts of an evaluation found in their ground
/// truth: each at most once, and every one in some part.
#[derive(Default)]
struct Coverage {
    evaluated: HashSet<String>,
    unmatched: Vec<String>,
}

impl Coverage {
    /// Adds one part's scenarios; a scenario already evaluated by another part is an error.
    fn add(&mut self, shard: Shard, evaluated: Vec<String>, unmatched: Vec<String>) -> Result<()> {
        for id in evaluated {
            if !self.evaluated.insert(id.clone()) {
                return Err(MetricsError::Prediction {
                    scenario_id: id,
                    object_id: None,
                    what: format!(
                        "evaluated by two shards (shard {shard} among them): the shards overlap"
                    ),
                });
            }
        }
        self.unmatched.extend(unmatched);
        Ok(())
    }

    /// The first scenario (in id order) that no part found is an error saying `what`.
    fn check(mut self, what: &str) -> Result<()> {
        self.unmatched.sort();
        match self
            .unmatched
            .into_iter()
            .find(|id| !self.evaluated.contains(id))
        {
            Some(id) => Err(MetricsError::Prediction {
                scenario_id: id,
                object_id: None,
                what: what.into(),
            }),
            None => Ok(()),
        }
    }
}

/// A WOMD evaluation with the validator's findings.
#[derive(Debug, Clone)]
pub struct ValidatedEvaluation {
    pub report: WomdReport,
    /// Every problem the validator found (header problems and warnings included).
    pub validation: ValidationReport,
}

/// `redmotion evaluate` on WOMD: validates the submission first and refuses one with errors in
/// its predictions (NaN coordinates, wrong point counts, duplicates, ...) as the server does
/// ([`MetricsError::InvalidSubmission`]), unless `allow_invalid` (then it is scored as the
/// official op scores it). Header problems never refuse: they change no score.
pub fn evaluate_womd_validated(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
    allow_invalid: bool,
) -> Result<ValidatedEvaluation> {
    let (part, validation) = evaluate_womd_validated_shard(
        scenario_paths,
        submission,
        config,
        allow_invalid,
        Shard::WHOLE,
    )?;
    let report = WomdPartial::merge_all(vec![part])?;
    Ok(ValidatedEvaluation { report, validation })
}

/// [`evaluate_womd_validated`] on one shard of the ground truth: the validator checks the
/// submission's scenarios in the shard ([`validate_submission_shard`]), then the shard is
/// evaluated ([`evaluate_womd_shard`]).
pub fn evaluate_womd_validated_shard(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
    allow_invalid: bool,
    shard: Shard,
) -> Result<(WomdPartial, ValidationReport)> {
    let validation = validate_submission_shard(scenario_paths, submission, config, shard)?;
    if !allow_invalid && validation.prediction_errors().next().is_some() {
        let mut refused = validation;
        refused.problems.retain(|p| !p.kind.is_header());
        return Err(MetricsError::InvalidSubmission {
            report: Box::new(refused),
        });
    }
    let part = evaluate_womd_shard(scenario_paths, submission, config, shard)?;
    Ok((part, validation))
}

/// Validates a submission file against WOMD Scenario TFRecords (files, directories or globs).
/// Problems of the submission are in the report (never an `Err`); `Err` means the inputs could
/// not be read.
pub fn validate_submission(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
) -> Result<ValidationReport> {
    validate_submission_shard(scenario_paths, submission, config, Shard::WHOLE)
}

/// [`validate_submission`] against one shard of the ground truth (see
/// [`crate::validate::validate_shard`] for what it can and cannot check).
pub fn validate_submission_shard(
    scenario_paths: &[PathBuf],
    submission: &Path,
    config: &MotionMetricsConfig,
    shard: Shard,
) -> Result<ValidationReport> {
    config.validate()?;
    let loaded = read_submission(submission)?;
    let files = shard.select(&scene::inputs::expand(scenario_paths)?);
    let (requirements, _) = stream_shards(
        &files,
        &open_scenarios,
        |s: &Scenario| s.id.as_str(),
        &|_| true,
        &Vec::new,
        &|v: &mut Vec<ScenarioRequirements>, s| {
            v.push(ScenarioRequirements::from_scenario(s));
            Ok(())
        },
        &|a, mut b| a.append(&mut b),
    )?;
    let check = if shard.is_whole() {
        validate
    } else {
        validate_shard
    };
    Ok(check(
        config,
        &requirements,
        &loaded.submission,
        &loaded.shards_with_other_header,
    ))
}

/// The focal track's ground-truth future (timesteps after the current one) of an AV2 scenario.
fn av2_focal_future(s: &Scenario) -> Result<(String, Vec<[f64; 2]>)> {
    let gt_err = |what: String| MetricsError::GroundTruth {
        scenario_id: s.id.clone(),
        what,
    };
    let focal_id = s
        .av2
        .as_ref()
        .map(|a| a.focal_track_id.clone())
        .ok_or_else(|| gt_err("not an AV2 scenario (no focal_track_id)".into()))?;
    let track = s
        .tracks
        .iter()
        .find(|t| t.av2.as_ref().is_some_and(|a| a.track_id == focal_id))
        .ok_or_else(|| gt_err(format!("focal track {focal_id} not among the tracks")))?;
    let future = &track.states[(s.current_time_index + 1).min(track.states.len())..];
    if future.is_empty() {
        return Err(gt_err(format!(
            "focal track {focal_id} has no future states"
        )));
    }
    if let Some(i) = future.iter().position(|st| !st.valid) {
        return Err(gt_err(format!(
            "focal track {focal_id} is not observed at timestep {}",
            s.current_time_index + 1 + i
        )));
    }
    Ok((
        focal_id,
        future.iter().map(|st| [st.center_x, st.center_y]).collect(),
    ))
}

/// AV2 metrics of in-memory submission rows against in-memory scenarios. Every scenario named in
/// the rows is evaluated (in first-appearance order); rows must name the scenario's focal track.
pub fn evaluate_av2_predictions(
    scenarios: &[Scenario],
    rows: &[Av2SubmissionRow],
) -> Result<Av2Report> {
    let mut order: Vec<&str> = Vec::new();
    let mut modes: HashMap<&str, Vec<&Av2SubmissionRow>> = HashMap::new();
    for r in rows {
        let e = modes.entry(r.scenario_id.as_str()).or_default();
        if e.is_empty() {
            order.push(r.scenario_id.as_str());
        }
        e.push(r);
    }
    let by_id: HashMap<&str, &Scenario> = scenarios.iter().map(|s| (s.id.as_str(), s)).collect();
    let per_scenario = order
        .par_iter()
        .map(|sid| {
            let s = by_id.get(sid).ok_or_else(|| MetricsError::Prediction {
                scenario_id: sid.to_string(),
                object_id: None,
                what: "scenario of the submission is not in the ground truth".into(),
            })?;
            let (focal, gt) = av2_focal_future(s)?;
            let rows = &modes[sid];
            if let Some(r) = rows.iter().find(|r| r.track_id != focal) {
                return Err(MetricsError::Prediction {
                    scenario_id: sid.to_string(),
                    object_id: None,
                    what: format!(
                        "row for track {} but the focal track is {focal}",
                        r.track_id
                    ),
                });
            }
            let m: Vec<(f64, Vec<[f64; 2]>)> = rows
                .iter()
                .map(|r| {
                    let pts = r
                        .predicted_trajectory_x
                        .iter()
                        .zip(&r.predicted_trajectory_y)
                        .map(|(x, y)| [*x, *y])
                        .collect::<Vec<_>>();
                    if r.predicted_trajectory_x.len() != r.predicted_trajectory_y.len() {
                        return Err(MetricsError::Prediction {
                            scenario_id: sid.to_string(),
                            object_id: None,
                            what: format!(
                                "{} x and {} y values in one row",
                                r.predicted_trajectory_x.len(),
                                r.predicted_trajectory_y.len()
                            ),
                        });
                    }
                    Ok((r.probability, pts))
                })
                .collect::<Result<_>>()?;
            Av2ScenarioMetrics::compute(sid, &focal, &gt, &m)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Av2Report::from_scenarios(per_scenario))
}

/// AV2 metrics of a submission parquet against scenario folders (each holding
/// `scenario_<id>.parquet`). Every scenario of the submission must be among the folders.
pub fn evaluate_av2(scenario_dirs: &[PathBuf], submission_parquet: &Path) -> Result<Av2Report> {
    let part = evaluate_av2_shard(scenario_dirs, submission_parquet, Shard::WHOLE)?;
    Av2Partial::merge_all(vec![part])
}

/// [`evaluate_av2`] on one shard of the scenario folders: the per-scenario rows that
/// [`Av2Partial::merge_all`] turns into the report of the whole, bit-identical to
/// [`evaluate_av2`] over all of them.
pub fn evaluate_av2_shard(
    scenario_dirs: &[PathBuf],
    submission_parquet: &Path,
    shard: Shard,
) -> Result<Av2Partial> {
    let rows = read_av2_submission(submission_parquet)?;
    let dirs: Vec<PathBuf> = shard
        .select(scenario_dirs)
        .into_iter()
        .filter(|(_, keep)| keep.keeps(0))
        .map(|(d, _)| d)
        .collect();
    let wanted: HashSet<&str> = rows.iter().map(|r| r.scenario_id.as_str()).collect();
    let scenarios: Vec<Scenario> = dirs
        .par_iter()
        .map(|d| av2::read_scenario_dir(d).map_err(MetricsError::from))
        .filter(|s| s.as_ref().map_or(true, |s| wanted.contains(s.id.as_str())))
        .collect::<Result<_>>()?;
    let here: HashSet<&str> = scenarios.iter().map(|s| s.id.as_str()).collect();
    let (mut evaluated, mut unmatched): (Vec<String>, Vec<String>) = wanted
        .iter()
        .map(|id| id.to_string())
        .partition(|id| here.contains(id.as_str()));
    evaluated.sort();
    unmatched.sort();
    let mine: Vec<Av2SubmissionRow> = rows
        .into_iter()
        .filter(|r| here.contains(r.scenario_id.as_str()))
        .collect();
    let report = evaluate_av2_predictions(&scenarios, &mine)?;
    Ok(Av2Partial {
        shard,
        per_scenario: report.per_scenario,
        evaluated,
        unmatched,
    })
}

/// What one shard of an AV2 evaluation found: its per-scenario rows, and which scenarios of
/// the submission it did and did not find among its folders.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Av2Partial {
    pub shard: Shard,
    pub per_scenario: Vec<Av2ScenarioMetrics>,
    /// Scenarios of the submission evaluated here (sorted).
    pub evaluated: Vec<String>,
    /// Scenarios of the submission not among this shard's folders (sorted).
    pub unmatched: Vec<String>,
}

impl Av2Partial {
    /// The report of the union of `parts` (in any order), bit-identical to one evaluation over
    /// the same folders; fails as it would when a scenario of the submission is in no part.
    pub fn merge_all(parts: Vec<Av2Partial>) -> Result<Av2Report> {
        if parts.is_empty() {
            return Err(MetricsError::invalid("no partial evaluation to merge"));
        }
        let mut coverage = Coverage::default();
        let mut rows = Vec::new();
        for p in parts {
            coverage.add(p.shard, p.evaluated, p.unmatched)?;
            rows.extend(p.per_scenario);
        }
        coverage.check("scenario of the submission is not in the ground truth")?;
        Ok(Av2Report::from_scenarios(rows))
    }
}
