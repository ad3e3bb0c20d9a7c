//! Hand-written prost messages of WOMD `motion_submission.proto` (proto2, package
//! `waymo.open_dataset`), from the field table in `docs/womd-format.md`. Scalars are `Option`
//! (proto2 presence) so that "header field not set" can be told from "set to empty".

/// `Trajectory`: 16 points at 2 Hz, 0.5 … 8.0 s after the current step, world frame.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Trajectory {
    #[prost(float, repeated, packed = "true", tag = "2")]
    pub center_x: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub center_y: Vec<f32>,
}

/// `ScoredTrajectory`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredTrajectory {
    #[prost(message, optional, tag = "1")]
    pub trajectory: Option<Trajectory>,
    #[prost(float, optional, tag = "2")]
    pub confidence: Option<f32>,
}

/// `SingleObjectPrediction`: the trajectories of one `tracks_to_predict` object.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SingleObjectPrediction {
    /// `Track.id`, not the track index.
    #[prost(int32, optional, tag = "1")]
    pub object_id: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ScoredTrajectory>,
}

/// `PredictionSet`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PredictionSet {
    #[prost(message, repeated, tag = "1")]
    pub predictions: Vec<SingleObjectPrediction>,
}

/// `ObjectTrajectory` (one agent of a joint trajectory).
#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectTrajectory {
    #[prost(int32, optional, tag = "1")]
    pub object_id: Option<i32>,
    #[prost(message, optional, tag = "2")]
    pub trajectory: Option<Trajectory>,
}

/// `ScoredJointTrajectory`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredJointTrajectory {
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ObjectTrajectory>,
    #[prost(float, optional, tag = "3")]
    pub confidence: Option<f32>,
}

/// `JointPrediction` (interaction challenge).
#[derive(Clone, PartialEq, prost::Message)]
pub struct JointPrediction {
    #[prost(message, repeated, tag = "1")]
    pub joint_trajectories: Vec<ScoredJointTrajectory>,
}

/// The `prediction_set` oneof of `ChallengeScenarioPredictions`.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum PredictionSetKind {
    #[prost(message, tag = "2")]
    SinglePredictions(PredictionSet),
    #[prost(message, tag = "3")]
    JointPrediction(JointPrediction),
}

/// `ChallengeScenarioPredictions`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ChallengeScenarioPredictions {
    #[prost(string, optional, tag = "1")]
    pub scenario_id: Option<String>,
    #[prost(oneof = "PredictionSetKind", tags = "2, 3")]
    pub prediction_set: Option<PredictionSetKind>,
}

/// `MotionChallengeSubmission.SubmissionType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum SubmissionType {
    Unknown = 0,
    MotionPrediction = 1,
    InteractionPrediction = 2,
}

/// `MotionChallengeSubmission`: header fields and one entry per scenario.
#[derive(Clone, PartialEq, prost::Message)]
pub struct MotionChallengeSubmission {
    #[prost(message, repeated, tag = "1")]
    pub scenario_predictions: Vec<ChallengeScenarioPredictions>,
    /// `SubmissionType` as i32 (unknown values are kept, and reported by the validator).
    #[prost(int32, optional, tag = "2")]
    pub submission_type: Option<i32>,
    #[prost(string, optional, tag = "3")]
    pub account_name: Option<String>,
    #[prost(string, optional, tag = "4")]
    pub unique_method_name: Option<String>,
    #[prost(string, repeated, tag = "5")]
    pub authors: Vec<String>,
    #[prost(string, optional, tag = "6")]
    pub affiliation: Option<String>,
    #[prost(string, optional, tag = "7")]
    pub description: Option<String>,
    #[prost(string, optional, tag = "8")]
    pub method_link: Option<String>,
    #[prost(bool, optional, tag = "9")]
    pub uses_lidar_data: Option<bool>,
    #[prost(bool, optional, tag = "10")]
    pub uses_camera_data: Option<bool>,
    #[prost(bool, optional, tag = "11")]
    pub uses_public_model_pretraining: Option<bool>,
    #[prost(string, optional, tag = "12")]
    pub num_model_parameters: Option<String>,
    #[prost(string, repeated, tag = "13")]
    pub public_model_names: Vec<String>,
}
