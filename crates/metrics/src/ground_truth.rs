//! Ground truth as the official op sees it: every track of the scenario, each state's fields
//! taken as stored whether or not the state is valid, and cast to `float32` (the op's tensors are
//! float32 although the Scenario proto stores centres as doubles).

use scene::{ObjectType, Scenario, Track};

/// One state of a track, in the op's float32 precision.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GtState {
    pub x: f32,
    pub y: f32,
    pub length: f32,
    pub width: f32,
    pub heading: f32,
    pub velocity_x: f32,
    pub velocity_y: f32,
    pub valid: bool,
}

impl GtState {
    /// Casts a scene state (f64 centres) to the op's precision.
    pub fn from_scene(s: &scene::ObjectState) -> Self {
        Self {
            x: s.center_x as f32,
            y: s.center_y as f32,
            length: s.length,
            width: s.width,
            heading: s.heading as f32,
            velocity_x: s.velocity_x as f32,
            velocity_y: s.velocity_y as f32,
            valid: s.valid,
        }
    }

    /// Speed ‖(vx, vy)‖ in m/s.
    pub fn speed(&self) -> f64 {
        (self.velocity_x as f64).hypot(self.velocity_y as f64)
    }
}

/// One track in the op's precision.
#[derive(Debug, Clone, PartialEq)]
pub struct GtTrack {
    pub id: i32,
    pub object_type: ObjectType,
    pub states: Vec<GtState>,
}

impl GtTrack {
    pub fn from_scene(t: &Track) -> Self {
        Self {
            id: t.id,
            object_type: t.object_type,
            states: t.states.iter().map(GtState::from_scene).collect(),
        }
    }
}

/// The ground truth of one scenario for the WOMD metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct GtScenario {
    pub scenario_id: String,
    pub tracks: Vec<GtTrack>,
    /// Track indices of `tracks_to_predict`, in scenario order.
    pub tracks_to_predict: Vec<usize>,
}

impl GtScenario {
    pub fn from_scene(s: &Scenario) -> Self {
        Self {
            scenario_id: s.id.clone(),
            tracks: s.tracks.iter().map(GtTrack::from_scene).collect(),
            tracks_to_predict: s.tracks_to_predict.iter().map(|r| r.track_index).collect(),
        }
    }

    /// The index of the `tracks_to_predict` track with id `id`.
    pub fn predicted_track_by_id(&self, id: i32) -> Option<usize> {
        self.tracks_to_predict
            .iter()
            .copied()
            .find(|&i| self.tracks.get(i).is_some_and(|t| t.id == id))
    }
}

/// The parts of a WOMD `Scenario` proto the metrics read. Decoding only these fields lets prost
/// skip the map features and signal states (most of a record's bytes) without parsing them.
#[derive(Clone, PartialEq, prost::Message)]
struct ScenarioTracksProto {
    #[prost(message, repeated, tag = "2")]
    tracks: Vec<scene::womd::proto::Track>,
    #[prost(string, optional, tag = "5")]
    scenario_id: Option<String>,
    #[prost(message, repeated, tag = "11")]
    tracks_to_predict: Vec<scene::womd::proto::RequiredPrediction>,
}

impl GtScenario {
    /// Decodes the ground truth of one WOMD `Scenario` record of the file at `path` (which
    /// names it in errors). Unset fields take the proto2 defaults, as the official op sees them.
    pub fn decode_record(
        path: &std::path::Path,
        record: &scene::tfrecord::Record,
    ) -> crate::Result<Self> {
        use crate::MetricsError;
        let p = <ScenarioTracksProto as prost::Message>::decode(record.data.as_slice()).map_err(
            |e| {
                // The same message as the full reader's: file, record, its start, and the
                // field path and byte of the fault (not this reader's internal message names).
                MetricsError::from(scene::SceneError::Decode {
                    path: path.to_path_buf(),
                    record: record.index,
                    offset: record.offset,
                    message: "waymo.open_dataset.Scenario",
                    detail: scene::womd::fault_text(record, &e.to_string()),
                })
            },
        )?;
        let scenario_id = p.scenario_id.unwrap_or_default();
        let err = |what: String| MetricsError::GroundTruth {
            scenario_id: scenario_id.clone(),
            what,
        };
        let tracks = p
            .tracks
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let ty = t.object_type.unwrap_or(0);
                Ok(GtTrack {
                    id: t.id.unwrap_or(0),
                    object_type: ObjectType::from_i32(ty)
                        .ok_or_else(|| err(format!("track {i}: unknown object_type {ty}")))?,
                    states: t
                        .states
                        .iter()
                        .map(|s| GtState {
                            x: s.center_x.unwrap_or(0.0) as f32,
                            y: s.center_y.unwrap_or(0.0) as f32,
                            length: s.length.unwrap_or(0.0),
                            width: s.width.unwrap_or(0.0),
                            heading: s.heading.unwrap_or(0.0),
                            velocity_x: s.velocity_x.unwrap_or(0.0),
                            velocity_y: s.velocity_y.unwrap_or(0.0),
                            valid: s.valid.unwrap_or(false),
                        })
                        .collect(),
                })
            })
            .collect::<crate::Result<Vec<_>>>()?;
        let tracks_to_predict = p
            .tracks_to_predict
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let idx = r.track_index.unwrap_or(0);
                usize::try_from(idx)
                    .ok()
                    .filter(|&k| k < tracks.len())
                    .ok_or_else(|| {
                        err(format!(
                            "tracks_to_predict[{i}].track_index {idx} outside 0..{}",
                            tracks.len()
                        ))
                    })
            })
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(Self {
            scenario_id,
            tracks,
            tracks_to_predict,
        })
    }

    /// `Track.id` of each tracks_to_predict entry.
    pub fn required_ids(&self) -> Vec<i32> {
        self.tracks_to_predict
            .iter()
            .map(|&i| self.tracks[i].id)
            .collect()
    }
}
