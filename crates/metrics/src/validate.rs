//! The submission validator: every problem the official server would reject (or silently
//! mis-score), each reported with its scenario id and object id, as a typed list of errors and
//! warnings so that a CLI can exit non-zero on any error.

use std::collections::{BTreeMap, HashMap, HashSet};

use crate::config::MotionMetricsConfig;
pub use crate::problems::{Problem, ProblemKind, Severity, ValidationReport};
use crate::submission::proto::{
    ChallengeScenarioPredictions, MotionChallengeSubmission, PredictionSetKind, SubmissionType,
    Trajectory,
};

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
