//! One test per problem class of the submission validator: each problem is found, carries the
//! scenario id and object id, and has the right severity.

mod common;

use metrics::submission::proto::{MotionChallengeSubmission, PredictionSetKind, SubmissionType};
use metrics::submission::womd_file::{SubmissionHeader, build_submission, write_binproto};
use metrics::validate::{ScenarioRequirements, validate};
use metrics::{MotionMetricsConfig, ProblemKind, Severity, ValidationReport, validate_submission};

fn header() -> SubmissionHeader {
    SubmissionHeader {
        account_name: "me@example.org".into(),
        unique_method_name: "m".into(),
        authors: vec!["A".into()],
        affiliation: "X".into(),
        description: "d".into(),
        method_link: "https://example.invalid".into(),
        num_model_parameters: "1".into(),
        ..Default::default()
    }
}

fn setup() -> (Vec<ScenarioRequirements>, MotionChallengeSubmission) {
    let scenarios: Vec<_> = ["a", "b"].iter().map(|id| common::scenario(id)).collect();
    let preds: Vec<_> = scenarios.iter().map(common::predictions).collect();
    let reqs = scenarios
        .iter()
        .map(ScenarioRequirements::from_scenario)
        .collect();
    (reqs, build_submission(&header(), &preds))
}

fn check(reqs: &[ScenarioRequirements], s: &MotionChallengeSubmission) -> ValidationReport {
    validate(&MotionMetricsConfig::challenge(), reqs, s, &[])
}

/// Asserts exactly one problem matching `pred`, at the given place and severity.
fn expect(
    r: &ValidationReport,
    pred: impl Fn(&ProblemKind) -> bool,
    scenario: Option<&str>,
    object: Option<i32>,
    severity: Severity,
) {
    let found: Vec<_> = r.problems.iter().filter(|p| pred(&p.kind)).collect();
    assert_eq!(found.len(), 1, "problems: {}", r.to_text());
    let p = found[0];
    assert_eq!(p.scenario_id.as_deref(), scenario, "{p}");
    assert_eq!(p.object_id, object, "{p}");
    assert_eq!(p.severity, severity, "{p}");
    assert_eq!(
        r.is_valid(),
        severity == Severity::Warning && r.error_count() == 0
    );
}

fn singles(
    s: &mut MotionChallengeSubmission,
    scenario: usize,
) -> &mut metrics::submission::proto::PredictionSet {
    match s.scenario_predictions[scenario].prediction_set.as_mut() {
        Some(PredictionSetKind::SinglePredictions(p)) => p,
        _ => panic!("single predictions expected"),
    }
}

#[test]
fn a_complete_submission_has_no_problem() {
    let (reqs, s) = setup();
    let r = check(&reqs, &s);
    assert!(r.problems.is_empty(), "{}", r.to_text());
    assert_eq!(r.scenarios_in_submission, 2);
    assert_eq!(r.objects_in_submission, 4);
}

#[test]
fn missing_header_fields() {
    let (reqs, mut s) = setup();
    s.account_name = None;
    s.authors.clear();
    s.method_link = None;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::HeaderFieldMissing {
                field: "account_name",
            }
        },
        None,
        None,
        Severity::Error,
    );
    expect(
        &r,
        |k| *k == ProblemKind::HeaderFieldMissing { field: "authors" },
        None,
        None,
        Severity::Error,
    );
    expect(
        &r,
        |k| {
            *k == ProblemKind::HeaderFieldRecommended {
                field: "method_link",
            }
        },
        None,
        None,
        Severity::Warning,
    );
}

#[test]
fn fields_the_proto_now_requires_are_errors() {
    let (reqs, mut s) = setup();
    s.num_model_parameters = None;
    s.uses_lidar_data = None;
    s.uses_camera_data = None;
    s.uses_public_model_pretraining = None;
    let r = check(&reqs, &s);
    for field in [
        "num_model_parameters",
        "uses_lidar_data",
        "uses_camera_data",
        "uses_public_model_pretraining",
    ] {
        expect(
            &r,
            |k| *k == ProblemKind::HeaderFieldMissing { field },
            None,
            None,
            Severity::Error,
        );
    }
    assert_eq!(r.error_count(), 4, "{}", r.to_text());
}

#[test]
fn parameter_counts_follow_the_proto_form() {
    use metrics::validate::{format_parameter_count, is_parameter_count};
    for ok in ["0", "200K", "6379K", "7M", "1b", "6379371"] {
        assert!(is_parameter_count(ok), "{ok}");
    }
    for bad in ["", "K", "6.38M", "6379KK", "about 6M", "-5", "6 M"] {
        assert!(!is_parameter_count(bad), "{bad}");
    }
    assert_eq!(format_parameter_count(0), "0");
    assert_eq!(format_parameter_count(9_999), "9999");
    assert_eq!(format_parameter_count(6_379_371), "6379K");
    assert_eq!(format_parameter_count(6_379_500), "6380K");
    let (reqs, mut s) = setup();
    s.num_model_parameters = Some("6.38M".into());
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| matches!(k, ProblemKind::MalformedParameterCount { value } if value == "6.38M"),
        None,
        None,
        Severity::Error,
    );
}

#[test]
fn invalid_submission_type() {
    let (reqs, mut s) = setup();
    s.submission_type = Some(7);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| matches!(k, ProblemKind::InvalidSubmissionType { value: Some(7) }),
        None,
        None,
        Severity::Error,
    );
}

#[test]
fn differing_shard_headers() {
    let (reqs, s) = setup();
    let r = validate(
        &MotionMetricsConfig::challenge(),
        &reqs,
        &s,
        &["part-00001".into()],
    );
    expect(
        &r,
        |k| matches!(k, ProblemKind::ShardHeaderDiffers { .. }),
        None,
        None,
        Severity::Warning,
    );
}

#[test]
fn missing_scenario_id() {
    let (reqs, mut s) = setup();
    s.scenario_predictions[1].scenario_id = None;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::MissingScenarioId { entry: 1 },
        None,
        None,
        Severity::Error,
    );
    // And scenario b is then not predicted.
    expect(
        &r,
        |k| *k == ProblemKind::ScenarioNotPredicted,
        Some("b"),
        None,
        Severity::Warning,
    );
}

#[test]
fn unknown_scenario() {
    let (reqs, mut s) = setup();
    s.scenario_predictions[0].scenario_id = Some("zzz".into());
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::UnknownScenario,
        Some("zzz"),
        None,
        Severity::Error,
    );
}

#[test]
fn duplicate_scenario() {
    let (reqs, mut s) = setup();
    let dup = s.scenario_predictions[0].clone();
    s.scenario_predictions.push(dup);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::DuplicateScenario { entries: 2 },
        Some("a"),
        None,
        Severity::Error,
    );
}

#[test]
fn scenario_without_predictions_is_a_warning() {
    let (reqs, mut s) = setup();
    s.scenario_predictions.remove(1);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::ScenarioNotPredicted,
        Some("b"),
        None,
        Severity::Warning,
    );
    assert!(r.is_valid());
}

#[test]
fn no_prediction_set() {
    let (reqs, mut s) = setup();
    s.scenario_predictions[0].prediction_set = None;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::NoPredictionSet,
        Some("a"),
        None,
        Severity::Error,
    );
}

#[test]
fn single_predictions_in_an_interaction_submission() {
    let (reqs, mut s) = setup();
    s.submission_type = Some(SubmissionType::InteractionPrediction as i32);
    let r = check(&reqs, &s);
    let found = r
        .problems
        .iter()
        .filter(|p| matches!(p.kind, ProblemKind::WrongPredictionSetKind { .. }))
        .count();
    assert_eq!(found, 2, "{}", r.to_text());
}

#[test]
fn missing_object_id() {
    let (reqs, mut s) = setup();
    singles(&mut s, 0).predictions[1].object_id = None;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::MissingObjectId { prediction: 1 },
        Some("a"),
        None,
        Severity::Error,
    );
    expect(
        &r,
        |k| *k == ProblemKind::MissingObject,
        Some("a"),
        Some(11),
        Severity::Error,
    );
}

#[test]
fn missing_object() {
    let (reqs, mut s) = setup();
    singles(&mut s, 1).predictions.remove(0);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::MissingObject,
        Some("b"),
        Some(10),
        Severity::Error,
    );
}

#[test]
fn duplicate_object() {
    let (reqs, mut s) = setup();
    let p = singles(&mut s, 0);
    let dup = p.predictions[0].clone();
    p.predictions.push(dup);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::DuplicateObject { count: 2 },
        Some("a"),
        Some(10),
        Severity::Error,
    );
}

#[test]
fn unknown_objects_say_whether_they_are_tracks() {
    let (reqs, mut s) = setup();
    let p = singles(&mut s, 0);
    let mut other = p.predictions[0].clone();
    other.object_id = Some(12);
    let mut bogus = p.predictions[0].clone();
    bogus.object_id = Some(999);
    p.predictions.push(other);
    p.predictions.push(bogus);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::UnknownObject {
                is_track_of_scenario: true,
            }
        },
        Some("a"),
        Some(12),
        Severity::Error,
    );
    expect(
        &r,
        |k| {
            *k == ProblemKind::UnknownObject {
                is_track_of_scenario: false,
            }
        },
        Some("a"),
        Some(999),
        Severity::Error,
    );
}

#[test]
fn no_trajectories() {
    let (reqs, mut s) = setup();
    singles(&mut s, 0).predictions[0].trajectories.clear();
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::NoTrajectories,
        Some("a"),
        Some(10),
        Severity::Error,
    );
}

#[test]
fn missing_trajectory_message() {
    let (reqs, mut s) = setup();
    singles(&mut s, 0).predictions[1].trajectories[2].trajectory = None;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| *k == ProblemKind::MissingTrajectory { trajectory: 2 },
        Some("a"),
        Some(11),
        Severity::Error,
    );
}

#[test]
fn wrong_point_count() {
    let (reqs, mut s) = setup();
    let t = singles(&mut s, 1).predictions[0].trajectories[3]
        .trajectory
        .as_mut()
        .unwrap();
    t.center_x.pop();
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::WrongPointCount {
                trajectory: 3,
                center_x: 15,
                center_y: 16,
                expected: 16,
            }
        },
        Some("b"),
        Some(10),
        Severity::Error,
    );
}

#[test]
fn too_many_trajectories_is_a_warning() {
    let (reqs, mut s) = setup();
    let p = &mut singles(&mut s, 0).predictions[0];
    let extra = p.trajectories[0].clone();
    p.trajectories.push(extra.clone());
    p.trajectories.push(extra);
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::TooManyTrajectories {
                count: 8,
                counted: 6,
            }
        },
        Some("a"),
        Some(10),
        Severity::Warning,
    );
    assert!(r.is_valid());
}

#[test]
fn non_finite_values() {
    let (reqs, mut s) = setup();
    let t = singles(&mut s, 0).predictions[0].trajectories[1]
        .trajectory
        .as_mut()
        .unwrap();
    t.center_y[7] = f32::NAN;
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::NonFiniteValue {
                trajectory: 1,
                point: 7,
                axis: "y",
            }
        },
        Some("a"),
        Some(10),
        Severity::Error,
    );
}

#[test]
fn invalid_missing_and_all_zero_confidences() {
    let (reqs, mut s) = setup();
    singles(&mut s, 0).predictions[0].trajectories[4].confidence = Some(-0.5);
    singles(&mut s, 0).predictions[1].trajectories[0].confidence = None;
    for t in &mut singles(&mut s, 1).predictions[1].trajectories {
        t.confidence = Some(0.0);
    }
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| matches!(k, ProblemKind::InvalidConfidence { trajectory: 4, .. }),
        Some("a"),
        Some(10),
        Severity::Error,
    );
    expect(
        &r,
        |k| *k == ProblemKind::MissingConfidence { trajectory: 0 },
        Some("a"),
        Some(11),
        Severity::Warning,
    );
    expect(
        &r,
        |k| *k == ProblemKind::AllConfidencesZero,
        Some("b"),
        Some(11),
        Severity::Warning,
    );
}

#[test]
fn joint_predictions_with_the_wrong_agent_count() {
    use metrics::submission::proto::{
        JointPrediction, ObjectTrajectory, ScoredJointTrajectory, Trajectory,
    };
    let (reqs, mut s) = setup();
    s.submission_type = Some(SubmissionType::InteractionPrediction as i32);
    let traj = |id| ObjectTrajectory {
        object_id: Some(id),
        trajectory: Some(Trajectory {
            center_x: vec![0.0; 16],
            center_y: vec![0.0; 16],
        }),
    };
    for (i, e) in s.scenario_predictions.iter_mut().enumerate() {
        let agents = if i == 0 {
            vec![traj(10)]
        } else {
            vec![traj(10), traj(11)]
        };
        e.prediction_set = Some(PredictionSetKind::JointPrediction(JointPrediction {
            joint_trajectories: vec![ScoredJointTrajectory {
                trajectories: agents,
                confidence: Some(1.0),
            }],
        }));
    }
    let r = check(&reqs, &s);
    expect(
        &r,
        |k| {
            *k == ProblemKind::WrongAgentCount {
                trajectory: 0,
                count: 1,
                expected: 2,
            }
        },
        Some("a"),
        None,
        Severity::Error,
    );
    expect(
        &r,
        |k| *k == ProblemKind::MissingObject,
        Some("a"),
        Some(11),
        Severity::Error,
    );
}

#[test]
fn file_level_validation_and_fixture_submissions() {
    // Through files: a scenario shard and a binproto with one missing object.
    let dir = testdata::temp_dir("metrics-validate");
    let scenarios: Vec<_> = ["a", "b"].iter().map(|id| common::scenario(id)).collect();
    let shard = dir.join("gt.tfrecord");
    scene::womd::write_scenarios(&shard, &scenarios).unwrap();
    let mut preds: Vec<_> = scenarios.iter().map(common::predictions).collect();
    preds[1].groups.remove(1);
    let bin = dir.join("sub.bin");
    write_binproto(&bin, &build_submission(&header(), &preds)).unwrap();
    let r = validate_submission(&[shard], &bin, &MotionMetricsConfig::challenge()).unwrap();
    expect(
        &r,
        |k| *k == ProblemKind::MissingObject,
        Some("b"),
        Some(11),
        Severity::Error,
    );
    assert!(
        r.to_text().contains("scenario b: object 11"),
        "{}",
        r.to_text()
    );

    // The official fixture submissions are valid (warnings only).
    let Some(sub) = testdata::shared_file("fixtures/womd-metrics/real_cv.binproto") else {
        return;
    };
    let files = [
        testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord"),
        testdata::require_shared!("data/womd/womd_scenario_input.tfrecord"),
    ];
    let r = validate_submission(&files, &sub, &MotionMetricsConfig::challenge()).unwrap();
    assert!(r.is_valid(), "{}", r.to_text());
    assert_eq!(r.objects_in_submission, 7);
}
