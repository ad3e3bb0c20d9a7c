//! The submission validator: every problem the official server would reject (or silently
//! mis-score), each reported with its scenario id and object id, as a typed list of errors and
//! warnings so that a CLI can exit non-zero on any error.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;

use crate::config::MotionMetricsConfig;
use crate::submission::proto::{
    ChallengeScenarioPredictions, MotionChallengeSubmission, PredictionSetKind, SubmissionType,
    Trajectory,
};

/// How bad a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Severity {
    /// The submission would be rejected or mis-scored.
    Error,
    /// Suspicious but scored (e.g. trajectories beyond the 6 that count).
    Warning,
}

/// What is wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum ProblemKind {
    /// A required header field is unset or empty.
    HeaderFieldMissing { field: &'static str },
    /// An optional header field is unset (reported as a warning).
    HeaderFieldRecommended { field: &'static str },
    /// `num_model_parameters` is not an integer with an optional multiplier suffix
    /// (K, M, B, T), the form the official proto asks for (e.g. "200K").
    MalformedParameterCount { value: String },
    /// `submission_type` is not MOTION_PREDICTION or INTERACTION_PREDICTION.
    InvalidSubmissionType { value: Option<i32> },
    /// A shard of the archive has a different header than the first shard.
    ShardHeaderDiffers { shard: String },
    /// A scenario entry without `scenario_id`.
    MissingScenarioId { entry: usize },
    /// A scenario id that is not in the ground truth.
    UnknownScenario,
    /// The same scenario id in several entries.
    DuplicateScenario { entries: usize },
    /// A ground-truth scenario without predictions (not evaluated).
    ScenarioNotPredicted,
    /// Neither `single_predictions` nor `joint_prediction` is set.
    NoPredictionSet,
    /// The prediction set does not match the submission type.
    WrongPredictionSetKind {
        expected: &'static str,
        found: &'static str,
    },
    /// A prediction without `object_id`.
    MissingObjectId { prediction: usize },
    /// A tracks_to_predict object without prediction.
    MissingObject,
    /// An object predicted more than once in the scenario.
    DuplicateObject { count: usize },
    /// An object id that is not a tracks_to_predict object of the scenario.
    UnknownObject { is_track_of_scenario: bool },
    /// An object with no trajectory.
    NoTrajectories,
    /// A scored trajectory whose `trajectory` message is unset.
    MissingTrajectory { trajectory: usize },
    /// A trajectory with the wrong number of points.
    WrongPointCount {
        trajectory: usize,
        center_x: usize,
        center_y: usize,
        expected: usize,
    },
    /// More trajectories than count; the extra ones are ignored by the metrics.
    TooManyTrajectories { count: usize, counted: usize },
    /// A NaN or infinite coordinate.
    NonFiniteValue {
        trajectory: usize,
        point: usize,
        axis: &'static str,
    },
    /// A confidence that is NaN, infinite or negative.
    InvalidConfidence { trajectory: usize, value: f32 },
    /// A confidence that is unset (scored as 0).
    MissingConfidence { trajectory: usize },
    /// Every confidence of the object is 0: mAP ranks arbitrarily, overlap uses mode 0.
    AllConfidencesZero,
    /// A joint trajectory with the wrong number of agents (interaction challenge: 2).
    WrongAgentCount {
        trajectory: usize,
        count: usize,
        expected: usize,
    },
}

impl ProblemKind {
    /// The severity of this kind of problem.
    /// Whether the problem is about the submission's header (who submitted, the method
    /// description, the shards' headers): the server rejects it, but it does not change any
    /// score, so local evaluation only warns about it.
    pub fn is_header(&self) -> bool {
        use ProblemKind::*;
        matches!(
            self,
            HeaderFieldMissing { .. }
                | HeaderFieldRecommended { .. }
                | MalformedParameterCount { .. }
                | ShardHeaderDiffers { .. }
        )
    }

    pub fn severity(&self) -> Severity {
        use ProblemKind::*;
        match self {
            HeaderFieldRecommended { .. }
            | ShardHeaderDiffers { .. }
            | ScenarioNotPredicted
            | TooManyTrajectories { .. }
            | MissingConfidence { .. }
            | AllConfidencesZero => Severity::Warning,
            _ => Severity::Error,
        }
    }
}

impl fmt::Display for ProblemKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ProblemKind::*;
        match self {
            HeaderFieldMissing { field } => write!(f, "header field {field} is not set"),
            HeaderFieldRecommended { field } => {
                write!(f, "header field {field} is not set (recommended)")
            }
            MalformedParameterCount { value } => write!(
                f,
                "num_model_parameters is {value:?}, expected an integer with an optional \
                 multiplier suffix K, M, B or T (e.g. \"200K\")"
            ),
            InvalidSubmissionType { value } => write!(
                f,
                "submission_type is {value:?}, expected MOTION_PREDICTION (1) or INTERACTION_PREDICTION (2)"
            ),
            ShardHeaderDiffers { shard } => write!(
                f,
                "shard {shard} has a different header than the first shard"
            ),
            MissingScenarioId { entry } => write!(f, "scenario entry {entry} has no scenario_id"),
            UnknownScenario => write!(f, "scenario is not in the ground truth"),
            DuplicateScenario { entries } => {
                write!(f, "scenario appears in {entries} entries (expected once)")
            }
            ScenarioNotPredicted => write!(
                f,
                "ground-truth scenario has no predictions; it is not evaluated"
            ),
            NoPredictionSet => write!(f, "neither single_predictions nor joint_prediction is set"),
            WrongPredictionSetKind { expected, found } => {
                write!(
                    f,
                    "prediction set is {found}, the submission type needs {expected}"
                )
            }
            MissingObjectId { prediction } => write!(f, "prediction {prediction} has no object_id"),
            MissingObject => write!(f, "tracks_to_predict object has no prediction"),
            DuplicateObject { count } => {
                write!(f, "object is predicted {count} times (expected once)")
            }
            UnknownObject {
                is_track_of_scenario,
            } => {
                if *is_track_of_scenario {
                    write!(
                        f,
                        "object is a track of the scenario but not in tracks_to_predict"
                    )
                } else {
                    write!(f, "object id is not a track of the scenario")
                }
            }
            NoTrajectories => write!(f, "object has no trajectory"),
            MissingTrajectory { trajectory } => {
                write!(f, "trajectory {trajectory} has no points message")
            }
            WrongPointCount {
                trajectory,
                center_x,
                center_y,
                expected,
            } => write!(
                f,
                "trajectory {trajectory} has {center_x} center_x and {center_y} center_y points, expected {expected}"
            ),
            TooManyTrajectories { count, counted } => write!(
                f,
                "{count} trajectories; only the first {counted} (submission order) are scored"
            ),
            NonFiniteValue {
                trajectory,
                point,
                axis,
            } => {
                write!(
                    f,
                    "trajectory {trajectory} point {point}: center_{axis} is not finite"
                )
            }
            InvalidConfidence { trajectory, value } => {
                write!(
                    f,
                    "trajectory {trajectory} has confidence {value}, expected a finite value >= 0"
                )
            }
            MissingConfidence { trajectory } => {
                write!(f, "trajectory {trajectory} has no confidence (scored as 0)")
            }
            AllConfidencesZero => write!(f, "all confidences are 0 (mAP ranking is arbitrary)"),
            WrongAgentCount {
                trajectory,
                count,
                expected,
            } => {
                write!(
                    f,
                    "joint trajectory {trajectory} has {count} agents, expected {expected}"
                )
            }
        }
    }
}

/// One problem with where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub severity: Severity,
    pub scenario_id: Option<String>,
    pub object_id: Option<i32>,
    pub kind: ProblemKind,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{sev}: ")?;
        if let Some(s) = &self.scenario_id {
            write!(f, "scenario {s}: ")?;
        }
        if let Some(o) = self.object_id {
            write!(f, "object {o}: ")?;
        }
        write!(f, "{}", self.kind)
    }
}

/// The outcome of a validation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ValidationReport {
    pub problems: Vec<Problem>,
    pub scenarios_in_submission: usize,
    pub objects_in_submission: usize,
    /// Scenarios of the submission left to other shards: a validation of one shard of the
    /// ground truth ([`validate_shard`]) checks only the submission's scenarios in that shard.
    pub outside_shard: usize,
}

impl ValidationReport {
    pub fn errors(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Error)
    }

    pub fn warnings(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Warning)
    }

    pub fn error_count(&self) -> usize {
        self.errors().count()
    }

    /// Errors about the predictions themselves (not the header): what makes a score
    /// meaningless or that the server would refuse to score, e.g. a NaN coordinate.
    pub fn prediction_errors(&self) -> impl Iterator<Item = &Problem> {
        self.errors().filter(|p| !p.kind.is_header())
    }

    /// True when there is no error (warnings allowed).
    pub fn is_valid(&self) -> bool {
        self.error_count() == 0
    }

    pub(crate) fn first_error_text(&self) -> String {
        self.errors()
            .next()
            .map(|p| p.to_string())
            .unwrap_or_default()
    }

    /// One line per problem, then a summary line.
    pub fn to_text(&self) -> String {
        let mut out: String = self.problems.iter().map(|p| format!("{p}\n")).collect();
        out.push_str(&format!(
            "{} scenarios, {} objects checked: {} error(s), {} warning(s)\n",
            self.scenarios_in_submission - self.outside_shard,
            self.objects_in_submission,
            self.error_count(),
            self.warnings().count()
        ));
        if self.outside_shard > 0 {
            out.push_str(&format!(
                "{} scenarios of the submission are in other shards of the ground truth (checked \
                 there); a scenario in no shard is found by `merge-metrics` or an unsharded run\n",
                self.outside_shard
            ));
        }
        out
    }

    fn push(&mut self, scenario_id: Option<&str>, object_id: Option<i32>, kind: ProblemKind) {
        self.problems.push(Problem {
            severity: kind.severity(),
            scenario_id: scenario_id.map(str::to_string),
            object_id,
            kind,
        });
    }
}

/// What the validator needs to know about one ground-truth scenario (small, so that many shards
/// can be summarised without holding the scenarios).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioRequirements {
    pub scenario_id: String,
    /// `Track.id` of each tracks_to_predict entry, in order.
    pub required_ids: Vec<i32>,
    /// All track ids of the scenario.
    pub track_ids: HashSet<i32>,
}

impl ScenarioRequirements {
    pub fn from_scenario(s: &scene::Scenario) -> Self {
        Self {
            scenario_id: s.id.clone(),
            required_ids: s
                .tracks_to_predict
                .iter()
                .filter_map(|r| s.tracks.get(r.track_index).map(|t| t.id))
                .collect(),
            track_ids: s.tracks.iter().map(|t| t.id).collect(),
        }
    }
}

fn check_header(report: &mut ValidationReport, s: &MotionChallengeSubmission) -> SubmissionType {
    let unset = |v: &Option<String>| v.as_deref().is_none_or(|v| v.trim().is_empty());
    // The official proto (motion_submission.proto) marks these "REQUIRED for a valid
    // submission"; the three flags and the parameter count were added in its 2024 revision.
    let required = [
        ("account_name", unset(&s.account_name)),
        ("unique_method_name", unset(&s.unique_method_name)),
        ("authors", s.authors.iter().all(|a| a.trim().is_empty())),
        ("affiliation", unset(&s.affiliation)),
        ("uses_lidar_data", s.uses_lidar_data.is_none()),
        ("uses_camera_data", s.uses_camera_data.is_none()),
        (
            "uses_public_model_pretraining",
            s.uses_public_model_pretraining.is_none(),
        ),
        ("num_model_parameters", unset(&s.num_model_parameters)),
    ];
    for (field, missing) in required {
        if missing {
            report.push(None, None, ProblemKind::HeaderFieldMissing { field });
        }
    }
    if let Some(v) = s.num_model_parameters.as_deref()
        && !v.trim().is_empty()
        && !is_parameter_count(v)
    {
        report.push(
            None,
            None,
            ProblemKind::MalformedParameterCount {
                value: v.to_string(),
            },
        );
    }
    let recommended = [
        ("description", unset(&s.description)),
        ("method_link", unset(&s.method_link)),
    ];
    for (field, missing) in recommended {
        if missing {
            report.push(None, None, ProblemKind::HeaderFieldRecommended { field });
        }
    }
    match s
        .submission_type
        .and_then(|v| SubmissionType::try_from(v).ok())
    {
        Some(t @ (SubmissionType::MotionPrediction | SubmissionType::InteractionPrediction)) => t,
        _ => {
            report.push(
                None,
                None,
                ProblemKind::InvalidSubmissionType {
                    value: s.submission_type,
                },
            );
            SubmissionType::MotionPrediction
        }
    }
}

/// Whether `v` is a parameter count as the proto documents it: an integer followed by an
/// optional multiplier suffix (K, M, B, T; either case), e.g. "200K" or "6379371".
pub fn is_parameter_count(v: &str) -> bool {
    let digits = v.trim_end_matches(['K', 'M', 'B', 'T', 'k', 'm', 'b', 't']);
    v.len() - digits.len() <= 1 && !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit())
}

/// `n` parameters written as the proto asks: an integer and a multiplier suffix, rounded to
/// the nearest thousand from 10 000 on (6 379 371 -> "6379K"), exact below.
pub fn format_parameter_count(n: usize) -> String {
    if n < 10_000 {
        n.to_string()
    } else {
        format!("{}K", (n + 500) / 1000)
    }
}

fn check_trajectory(
    report: &mut ValidationReport,
    sid: &str,
    oid: Option<i32>,
    index: usize,
    t: Option<&Trajectory>,
    points: usize,
) {
    let Some(t) = t else {
        report.push(
            Some(sid),
            oid,
            ProblemKind::MissingTrajectory { trajectory: index },
        );
        return;
    };
    if t.center_x.len() != points || t.center_y.len() != points {
        report.push(
            Some(sid),
            oid,
            ProblemKind::WrongPointCount {
                trajectory: index,
                center_x: t.center_x.len(),
                center_y: t.center_y.len(),
                expected: points,
            },
        );
    }
    for (axis, values) in [("x", &t.center_x), ("y", &t.center_y)] {
        if let Some(point) = values.iter().position(|v| !v.is_finite()) {
            report.push(
                Some(sid),
                oid,
                ProblemKind::NonFiniteValue {
                    trajectory: index,
                    point,
                    axis,
                },
            );
        }
    }
}

fn check_confidences(
    report: &mut ValidationReport,
    sid: &str,
    oid: Option<i32>,
    confidences: &[Option<f32>],
) {
    for (i, c) in confidences.iter().enumerate() {
        match c {
            None => report.push(
                Some(sid),
                oid,
                ProblemKind::MissingConfidence { trajectory: i },
            ),
            Some(v) if !v.is_finite() || *v < 0.0 => report.push(
                Some(sid),
                oid,
                ProblemKind::InvalidConfidence {
                    trajectory: i,
                    value: *v,
                },
            ),
            _ => {}
        }
    }
    if !confidences.is_empty() && confidences.iter().all(|c| c.unwrap_or(0.0) == 0.0) {
        report.push(Some(sid), oid, ProblemKind::AllConfidencesZero);
    }
}

/// Checks one scenario entry's objects against the scenario's requirements.
fn check_scenario(
    report: &mut ValidationReport,
    config: &MotionMetricsConfig,
    submission_type: SubmissionType,
    entry: &ChallengeScenarioPredictions,
    sid: &str,
    req: Option<&ScenarioRequirements>,
) {
    let points = config.trajectory_points();
    let mut predicted: BTreeMap<i32, usize> = BTreeMap::new();
    match &entry.prediction_set {
        None => report.push(Some(sid), None, ProblemKind::NoPredictionSet),
        Some(PredictionSetKind::SinglePredictions(set)) => {
            if submission_type == SubmissionType::InteractionPrediction {
                report.push(
                    Some(sid),
                    None,
                    ProblemKind::WrongPredictionSetKind {
                        expected: "joint_prediction",
                        found: "single_predictions",
                    },
                );
            }
            for (pi, p) in set.predictions.iter().enumerate() {
                report.objects_in_submission += 1;
                let oid = p.object_id;
                match oid {
                    None => report.push(
                        Some(sid),
                        None,
                        ProblemKind::MissingObjectId { prediction: pi },
                    ),
                    Some(id) => *predicted.entry(id).or_default() += 1,
                }
                if p.trajectories.is_empty() {
                    report.push(Some(sid), oid, ProblemKind::NoTrajectories);
                }
                if p.trajectories.len() > config.max_predictions {
                    report.push(
                        Some(sid),
                        oid,
                        ProblemKind::TooManyTrajectories {
                            count: p.trajectories.len(),
                            counted: config.max_predictions,
                        },
                    );
                }
                for (ti, t) in p.trajectories.iter().enumerate() {
                    check_trajectory(report, sid, oid, ti, t.trajectory.as_ref(), points);
                }
                let confidences: Vec<Option<f32>> =
                    p.trajectories.iter().map(|t| t.confidence).collect();
                check_confidences(report, sid, oid, &confidences);
            }
        }
        Some(PredictionSetKind::JointPrediction(j)) => {
            if submission_type == SubmissionType::MotionPrediction {
                report.push(
                    Some(sid),
                    None,
                    ProblemKind::WrongPredictionSetKind {
                        expected: "single_predictions",
                        found: "joint_prediction",
                    },
                );
            }
            let expected_agents = req.map_or(2, |r| r.required_ids.len().max(1));
            let mut ids_of_first: Option<Vec<i32>> = None;
            for (ti, jt) in j.joint_trajectories.iter().enumerate() {
                if jt.trajectories.len() != expected_agents {
                    report.push(
                        Some(sid),
                        None,
                        ProblemKind::WrongAgentCount {
                            trajectory: ti,
                            count: jt.trajectories.len(),
                            expected: expected_agents,
                        },
                    );
                }
                for (ai, a) in jt.trajectories.iter().enumerate() {
                    if a.object_id.is_none() {
                        report.push(
                            Some(sid),
                            None,
                            ProblemKind::MissingObjectId { prediction: ai },
                        );
                    }
                    check_trajectory(report, sid, a.object_id, ti, a.trajectory.as_ref(), points);
                }
                let ids: Vec<i32> = jt.trajectories.iter().filter_map(|a| a.object_id).collect();
                if ids_of_first.is_none() {
                    for id in &ids {
                        *predicted.entry(*id).or_default() += 1;
                    }
                    report.objects_in_submission += ids.len();
                    ids_of_first = Some(ids);
                }
            }
            if j.joint_trajectories.is_empty() {
                report.push(Some(sid), None, ProblemKind::NoTrajectories);
            }
            if j.joint_trajectories.len() > config.max_predictions {
                report.push(
                    Some(sid),
                    None,
                    ProblemKind::TooManyTrajectories {
                        count: j.joint_trajectories.len(),
                        counted: config.max_predictions,
                    },
                );
            }
            let confidences: Vec<Option<f32>> =
                j.joint_trajectories.iter().map(|t| t.confidence).collect();
            check_confidences(report, sid, None, &confidences);
        }
    }
    let Some(req) = req else {
        return;
    };
    for (&id, &count) in &predicted {
        if count > 1 {
            report.push(Some(sid), Some(id), ProblemKind::DuplicateObject { count });
        }
        if !req.required_ids.contains(&id) {
            report.push(
                Some(sid),
                Some(id),
                ProblemKind::UnknownObject {
                    is_track_of_scenario: req.track_ids.contains(&id),
                },
            );
        }
    }
    if entry.prediction_set.is_some() {
        for &id in &req.required_ids {
            if !predicted.contains_key(&id) {
                report.push(Some(sid), Some(id), ProblemKind::MissingObject);
            }
        }
    }
}

/// Validates a submission against the requirements of the ground-truth scenarios.
/// `shards_with_other_header` comes from [`crate::submission::womd_file::LoadedSubmission`].
pub fn validate(
    config: &MotionMetricsConfig,
    requirements: &[ScenarioRequirements],
    submission: &MotionChallengeSubmission,
    shards_with_other_header: &[String],
) -> ValidationReport {
    validate_scoped(
        config,
        requirements,
        submission,
        shards_with_other_header,
        true,
    )
}

/// [`validate`] against one shard of the ground truth (`requirements` of that shard only):
/// the header and the submission's scenarios in the shard are checked; scenarios of the
/// submission outside it are counted in [`ValidationReport::outside_shard`], not reported as
/// unknown (another shard holds them, or none: only the union of the shards can tell).
pub fn validate_shard(
    config: &MotionMetricsConfig,
    requirements: &[ScenarioRequirements],
    submission: &MotionChallengeSubmission,
    shards_with_other_header: &[String],
) -> ValidationReport {
    validate_scoped(
        config,
        requirements,
        submission,
        shards_with_other_header,
        false,
    )
}

/// The checks of [`validate`] that need no ground truth: the header, scenario ids, and every
/// prediction's objects, trajectories, points and confidences (what `merge-submission` checks
/// of each shard before packing them).
pub fn validate_without_ground_truth(
    config: &MotionMetricsConfig,
    submission: &MotionChallengeSubmission,
    shards_with_other_header: &[String],
) -> ValidationReport {
    let mut report = validate_scoped(config, &[], submission, shards_with_other_header, true);
    report
        .problems
        .retain(|p| !matches!(p.kind, ProblemKind::UnknownScenario));
    report
}

fn validate_scoped(
    config: &MotionMetricsConfig,
    requirements: &[ScenarioRequirements],
    submission: &MotionChallengeSubmission,
    shards_with_other_header: &[String],
    whole_ground_truth: bool,
) -> ValidationReport {
    let mut report = ValidationReport::default();
    let submission_type = check_header(&mut report, submission);
    for shard in shards_with_other_header {
        report.push(
            None,
            None,
            ProblemKind::ShardHeaderDiffers {
                shard: shard.clone(),
            },
        );
    }
    let by_id: HashMap<&str, &ScenarioRequirements> = requirements
        .iter()
        .map(|r| (r.scenario_id.as_str(), r))
        .collect();
    let mut entries_per_id: BTreeMap<&str, usize> = BTreeMap::new();
    for (i, entry) in submission.scenario_predictions.iter().enumerate() {
        let Some(sid) = entry.scenario_id.as_deref().filter(|s| !s.is_empty()) else {
            report.push(None, None, ProblemKind::MissingScenarioId { entry: i });
            continue;
        };
        let n = entries_per_id.entry(sid).or_default();
        *n += 1;
        if *n > 1 {
            // Reported once below; the repeated entry's objects are not checked again.
            continue;
        }
        let req = by_id.get(sid).copied();
        if req.is_none() {
            if !whole_ground_truth {
                report.outside_shard += 1;
                continue;
            }
            report.push(Some(sid), None, ProblemKind::UnknownScenario);
        }
        check_scenario(&mut report, config, submission_type, entry, sid, req);
    }
    report.scenarios_in_submission = entries_per_id.len();
    for (sid, n) in &entries_per_id {
        if *n > 1 && (whole_ground_truth || by_id.contains_key(sid)) {
            report.push(
                Some(sid),
                None,
                ProblemKind::DuplicateScenario { entries: *n },
            );
        }
    }
    for r in requirements {
        if !entries_per_id.contains_key(r.scenario_id.as_str()) {
            report.push(
                Some(&r.scenario_id),
                None,
                ProblemKind::ScenarioNotPredicted,
            );
        }
    }
    report
}
