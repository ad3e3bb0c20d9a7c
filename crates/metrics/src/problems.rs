//! What the submission validator reports: each problem with its severity, scenario and object,
//! and the report that collects them (a leaf module, so that errors can carry a report).

use std::fmt;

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

    pub(crate) fn push(
        &mut self,
        scenario_id: Option<&str>,
        object_id: Option<i32>,
        kind: ProblemKind,
    ) {
        self.problems.push(Problem {
            severity: kind.severity(),
            scenario_id: scenario_id.map(str::to_string),
            object_id,
            kind,
        });
    }
}
