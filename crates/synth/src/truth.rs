//! Ground-truth motion of every simulated agent, before the sensor model turns it into tracks.

use crate::geometry::Vec2;
use scene::ObjectType;

/// Where an agent is at one step, in the local map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    pub pos: Vec2,
    /// Heading to use while the agent is not moving (lane direction, or where it faces).
    pub heading_hint: f64,
}

/// One agent's true trajectory over the recorded steps (`None` before it appears and after it
/// leaves the map).
#[derive(Debug, Clone)]
pub(crate) struct AgentTruth {
    /// Spawn serial of a simulated driver (`None` for pedestrians and parked cars).
    pub driver_uid: Option<usize>,
    pub object_type: ObjectType,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub poses: Vec<Option<Pose>>,
    /// The self-driving car: always perceived, the centre of the sensor range.
    pub is_sdc: bool,
    /// Parked from start to end (never a useful prediction target).
    pub parked: bool,
}
