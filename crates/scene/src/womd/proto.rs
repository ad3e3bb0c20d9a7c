//! Hand-written prost messages of the WOMD `scenario.proto` and `map.proto` (proto2,
//! package `waymo.open_dataset`), from the field table in `docs/womd-format.md`.
//!
//! Every scalar is `Option<T>` (proto2 presence), so that decoding and re-encoding a record
//! reproduces its bytes. Enums are carried as `i32` and checked when converting to the scene
//! model. Repeated scalars that the `.proto` leaves unpacked are declared `packed = "false"`;
//! prost's decoder accepts both encodings either way. Unknown fields (e.g. the lidar/camera
//! fields 12/13, or field 3 of some files) are skipped by prost.

/// `waymo.open_dataset.ObjectState`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectState {
    #[prost(double, optional, tag = "2")]
    pub center_x: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub center_y: Option<f64>,
    #[prost(double, optional, tag = "4")]
    pub center_z: Option<f64>,
    #[prost(float, optional, tag = "5")]
    pub length: Option<f32>,
    #[prost(float, optional, tag = "6")]
    pub width: Option<f32>,
    #[prost(float, optional, tag = "7")]
    pub height: Option<f32>,
    #[prost(float, optional, tag = "8")]
    pub heading: Option<f32>,
    #[prost(float, optional, tag = "9")]
    pub velocity_x: Option<f32>,
    #[prost(float, optional, tag = "10")]
    pub velocity_y: Option<f32>,
    #[prost(bool, optional, tag = "11")]
    pub valid: Option<bool>,
}

/// `waymo.open_dataset.Track`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Track {
    #[prost(int32, optional, tag = "1")]
    pub id: Option<i32>,
    /// `Track.ObjectType`.
    #[prost(int32, optional, tag = "2")]
    pub object_type: Option<i32>,
    #[prost(message, repeated, tag = "3")]
    pub states: Vec<ObjectState>,
}

/// `waymo.open_dataset.MapPoint`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct MapPoint {
    #[prost(double, optional, tag = "1")]
    pub x: Option<f64>,
    #[prost(double, optional, tag = "2")]
    pub y: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub z: Option<f64>,
}

/// `waymo.open_dataset.TrafficSignalLaneState`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TrafficSignalLaneState {
    #[prost(int64, optional, tag = "1")]
    pub lane: Option<i64>,
    /// `TrafficSignalLaneState.State`.
    #[prost(int32, optional, tag = "2")]
    pub state: Option<i32>,
    #[prost(message, optional, tag = "3")]
    pub stop_point: Option<MapPoint>,
}

/// `waymo.open_dataset.DynamicMapState`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct DynamicMapState {
    #[prost(message, repeated, tag = "1")]
    pub lane_states: Vec<TrafficSignalLaneState>,
}

/// `waymo.open_dataset.RequiredPrediction`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct RequiredPrediction {
    #[prost(int32, optional, tag = "1")]
    pub track_index: Option<i32>,
    /// `RequiredPrediction.DifficultyLevel`.
    #[prost(int32, optional, tag = "2")]
    pub difficulty: Option<i32>,
}

/// `waymo.open_dataset.Scenario` (without the lidar/camera fields 12 and 13, which are skipped).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Scenario {
    #[prost(double, repeated, packed = "false", tag = "1")]
    pub timestamps_seconds: Vec<f64>,
    #[prost(message, repeated, tag = "2")]
    pub tracks: Vec<Track>,
    #[prost(int32, repeated, packed = "false", tag = "4")]
    pub objects_of_interest: Vec<i32>,
    #[prost(string, optional, tag = "5")]
    pub scenario_id: Option<String>,
    #[prost(int32, optional, tag = "6")]
    pub sdc_track_index: Option<i32>,
    #[prost(message, repeated, tag = "7")]
    pub dynamic_map_states: Vec<DynamicMapState>,
    #[prost(message, repeated, tag = "8")]
    pub map_features: Vec<MapFeature>,
    #[prost(int32, optional, tag = "10")]
    pub current_time_index: Option<i32>,
    #[prost(message, repeated, tag = "11")]
    pub tracks_to_predict: Vec<RequiredPrediction>,
}

/// `waymo.open_dataset.MapFeature`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct MapFeature {
    #[prost(int64, optional, tag = "1")]
    pub id: Option<i64>,
    #[prost(oneof = "FeatureData", tags = "3, 4, 5, 7, 8, 9, 10")]
    pub feature_data: Option<FeatureData>,
}

/// The `MapFeature.feature_data` oneof.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum FeatureData {
    #[prost(message, tag = "3")]
    Lane(LaneCenter),
    #[prost(message, tag = "4")]
    RoadLine(RoadLine),
    #[prost(message, tag = "5")]
    RoadEdge(RoadEdge),
    #[prost(message, tag = "7")]
    StopSign(StopSign),
    #[prost(message, tag = "8")]
    Crosswalk(Polygon),
    #[prost(message, tag = "9")]
    SpeedBump(Polygon),
    #[prost(message, tag = "10")]
    Driveway(Polygon),
}

/// `waymo.open_dataset.BoundarySegment`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct BoundarySegment {
    #[prost(int32, optional, tag = "1")]
    pub lane_start_index: Option<i32>,
    #[prost(int32, optional, tag = "2")]
    pub lane_end_index: Option<i32>,
    #[prost(int64, optional, tag = "3")]
    pub boundary_feature_id: Option<i64>,
    /// `RoadLine.RoadLineType`.
    #[prost(int32, optional, tag = "4")]
    pub boundary_type: Option<i32>,
}

/// `waymo.open_dataset.LaneNeighbor`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct LaneNeighbor {
    #[prost(int64, optional, tag = "1")]
    pub feature_id: Option<i64>,
    #[prost(int32, optional, tag = "2")]
    pub self_start_index: Option<i32>,
    #[prost(int32, optional, tag = "3")]
    pub self_end_index: Option<i32>,
    #[prost(int32, optional, tag = "4")]
    pub neighbor_start_index: Option<i32>,
    #[prost(int32, optional, tag = "5")]
    pub neighbor_end_index: Option<i32>,
    #[prost(message, repeated, tag = "6")]
    pub boundaries: Vec<BoundarySegment>,
}

/// `waymo.open_dataset.LaneCenter`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct LaneCenter {
    #[prost(double, optional, tag = "1")]
    pub speed_limit_mph: Option<f64>,
    /// `LaneCenter.LaneType`.
    #[prost(int32, optional, tag = "2")]
    pub r#type: Option<i32>,
    #[prost(bool, optional, tag = "3")]
    pub interpolating: Option<bool>,
    #[prost(message, repeated, tag = "8")]
    pub polyline: Vec<MapPoint>,
    #[prost(int64, repeated, packed = "true", tag = "9")]
    pub entry_lanes: Vec<i64>,
    #[prost(int64, repeated, packed = "true", tag = "10")]
    pub exit_lanes: Vec<i64>,
    #[prost(message, repeated, tag = "11")]
    pub left_neighbors: Vec<LaneNeighbor>,
    #[prost(message, repeated, tag = "12")]
    pub right_neighbors: Vec<LaneNeighbor>,
    #[prost(message, repeated, tag = "13")]
    pub left_boundaries: Vec<BoundarySegment>,
    #[prost(message, repeated, tag = "14")]
    pub right_boundaries: Vec<BoundarySegment>,
}

/// `waymo.open_dataset.RoadLine` and `RoadEdge` (same wire layout: type = 1, polyline = 2).
#[derive(Clone, PartialEq, prost::Message)]
pub struct RoadLine {
    #[prost(int32, optional, tag = "1")]
    pub r#type: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<MapPoint>,
}

/// `waymo.open_dataset.RoadEdge`.
pub type RoadEdge = RoadLine;

/// `waymo.open_dataset.StopSign`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct StopSign {
    #[prost(int64, repeated, packed = "false", tag = "1")]
    pub lane: Vec<i64>,
    #[prost(message, optional, tag = "2")]
    pub position: Option<MapPoint>,
}

/// `Crosswalk`, `SpeedBump` and `Driveway` (same wire layout: polygon = 1).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Polygon {
    #[prost(message, repeated, tag = "1")]
    pub polygon: Vec<MapPoint>,
}
