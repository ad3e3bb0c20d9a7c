//! In-memory predictions in the shape the WOMD metrics consume: per scenario a list of
//! prediction groups (one object for the motion challenge, two for the interaction challenge),
//! each with its joint modes in submission order.

/// The predicted 2 Hz path of one object (world coordinates, float32 as in the submission).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AgentTrajectory {
    /// WOMD `Track.id` (not the track index).
    pub object_id: i32,
    pub center_x: Vec<f32>,
    pub center_y: Vec<f32>,
}

/// One joint mode: a path per agent of the group and one confidence.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointMode {
    pub confidence: f32,
    pub agents: Vec<AgentTrajectory>,
}

/// All modes predicted for one object (or one interacting pair), in submission order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PredictionGroup {
    pub modes: Vec<JointMode>,
}

impl PredictionGroup {
    /// A single-object group from `(confidence, xs, ys)` modes.
    pub fn single(
        object_id: i32,
        modes: impl IntoIterator<Item = (f32, Vec<f32>, Vec<f32>)>,
    ) -> Self {
        Self {
            modes: modes
                .into_iter()
                .map(|(confidence, center_x, center_y)| JointMode {
                    confidence,
                    agents: vec![AgentTrajectory {
                        object_id,
                        center_x,
                        center_y,
                    }],
                })
                .collect(),
        }
    }

    /// The object ids of the group (those of its first mode).
    pub fn object_ids(&self) -> Vec<i32> {
        self.modes
            .first()
            .map(|m| m.agents.iter().map(|a| a.object_id).collect())
            .unwrap_or_default()
    }
}

/// The predictions for one scenario.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScenarioPrediction {
    pub scenario_id: String,
    pub groups: Vec<PredictionGroup>,
}
