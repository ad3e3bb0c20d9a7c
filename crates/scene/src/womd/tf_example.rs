//! WOMD v1.0 `tf.Example` records (the layout variant A's reference preprocessing reads).
//!
//! [`ExampleScene`] keeps every feature array exactly as stored (dtype and order), because the
//! reference pipelines are defined on those raw arrays; [`ExampleScene::to_scenario`] maps it into
//! the scene model for everything else (metrics, rendering, the other variant).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use prost::Message;

use crate::error::{Result, SceneError};
use crate::scenario::*;
use crate::tfrecord::{Record, RecordReader};

/// `tf.train.Example` wire messages.
mod wire {
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Example {
        #[prost(message, optional, tag = "1")]
        pub features: Option<Features>,
    }
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Features {
        // Sorted, so that encoding is deterministic (keys in byte order).
        #[prost(btree_map = "string, message", tag = "1")]
        pub feature: std::collections::BTreeMap<String, Feature>,
    }
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Feature {
        #[prost(oneof = "Kind", tags = "1, 2, 3")]
        pub kind: Option<Kind>,
    }
    #[derive(Clone, PartialEq, prost::Oneof)]
    pub enum Kind {
        #[prost(message, tag = "1")]
        Bytes(BytesList),
        #[prost(message, tag = "2")]
        Float(FloatList),
        #[prost(message, tag = "3")]
        Int64(Int64List),
    }
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct BytesList {
        #[prost(bytes = "vec", repeated, tag = "1")]
        pub value: Vec<Vec<u8>>,
    }
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct FloatList {
        #[prost(float, repeated, packed = "true", tag = "1")]
        pub value: Vec<f32>,
    }
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Int64List {
        #[prost(int64, repeated, packed = "true", tag = "1")]
        pub value: Vec<i64>,
    }
}

/// The values of one feature key, in their stored dtype.
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureValues {
    Bytes(Vec<Vec<u8>>),
    Float(Vec<f32>),
    Int64(Vec<i64>),
}

impl FeatureValues {
    pub fn len(&self) -> usize {
        match self {
            FeatureValues::Bytes(v) => v.len(),
            FeatureValues::Float(v) => v.len(),
            FeatureValues::Int64(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn dtype(&self) -> &'static str {
        match self {
            FeatureValues::Bytes(_) => "bytes",
            FeatureValues::Float(_) => "float",
            FeatureValues::Int64(_) => "int64",
        }
    }
}

/// Number of agent slots, history/current/future steps and roadgraph samples of the v1.0 layout.
pub const NUM_AGENTS: usize = 128;
pub const PAST_STEPS: usize = 10;
pub const FUTURE_STEPS: usize = 80;
pub const ROADGRAPH_SAMPLES: usize = 20_000;
pub const TRAFFIC_LIGHTS: usize = 16;

/// One WOMD v1.0 tf.Example scene with its raw feature arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct ExampleScene {
    pub scenario_id: String,
    pub features: BTreeMap<String, FeatureValues>,
    /// Where it came from, for error messages.
    pub path: PathBuf,
    pub record: usize,
}

impl ExampleScene {
    /// Decodes one record.
    pub fn decode(path: &Path, record: &Record) -> Result<Self> {
        let ex = wire::Example::decode(record.data.as_slice()).map_err(|e| SceneError::Decode {
            path: path.to_path_buf(),
            record: record.index,
            offset: record.offset,
            message: "tf.train.Example",
            detail: super::fault_text_with(record, &e.to_string(), super::locate::locate_example),
        })?;
        let mut features = BTreeMap::new();
        for (key, f) in ex.features.unwrap_or_default().feature {
            let values = match f.kind {
                Some(wire::Kind::Bytes(b)) => FeatureValues::Bytes(b.value),
                Some(wire::Kind::Float(v)) => FeatureValues::Float(v.value),
                Some(wire::Kind::Int64(v)) => FeatureValues::Int64(v.value),
                // An empty Feature carries no list at all; keep it as an empty float list.
                None => FeatureValues::Float(Vec::new()),
            };
            features.insert(key, values);
        }
        if features.is_empty() {
            return Err(SceneError::Decode {
                path: path.to_path_buf(),
                record: record.index,
                offset: record.offset,
                message: "tf.train.Example",
                detail: "no features (is this a Scenario file?)".into(),
            });
        }
        let scenario_id = match features.get("scenario/id") {
            Some(FeatureValues::Bytes(b)) if !b.is_empty() => {
                String::from_utf8_lossy(&b[0]).into_owned()
            }
            _ => {
                return Err(SceneError::BadRecord {
                    path: path.to_path_buf(),
                    record: record.index,
                    offset: record.offset,
                    what: "tf.Example has no bytes feature `scenario/id` (not a WOMD v1.0 motion example?)".into(),
                });
            }
        };
        Ok(Self {
            scenario_id,
            features,
            path: path.to_path_buf(),
            record: record.index,
        })
    }

    fn error(&self, what: String) -> SceneError {
        SceneError::BadFile {
            path: self.path.clone(),
            what: format!(
                "record {} (scenario {}): {what}",
                self.record, self.scenario_id
            ),
        }
    }

    fn get(&self, key: &str) -> Result<&FeatureValues> {
        self.features
            .get(key)
            .ok_or_else(|| self.error(format!("missing feature `{key}`")))
    }

    /// The float values of `key`.
    pub fn floats(&self, key: &str) -> Result<&[f32]> {
        match self.get(key)? {
            FeatureValues::Float(v) => Ok(v),
            other => Err(self.error(format!(
                "feature `{key}` is {}, expected float",
                other.dtype()
            ))),
        }
    }

    /// The int64 values of `key`.
    pub fn ints(&self, key: &str) -> Result<&[i64]> {
        match self.get(key)? {
            FeatureValues::Int64(v) => Ok(v),
            other => Err(self.error(format!(
                "feature `{key}` is {}, expected int64",
                other.dtype()
            ))),
        }
    }

    /// `key`'s float values, checked to hold exactly `len` entries.
    pub fn floats_len(&self, key: &str, len: usize) -> Result<&[f32]> {
        let v = self.floats(key)?;
        if v.len() != len {
            return Err(self.error(format!(
                "feature `{key}` has {} values, expected {len}",
                v.len()
            )));
        }
        Ok(v)
    }

    /// `key`'s int64 values, checked to hold exactly `len` entries.
    pub fn ints_len(&self, key: &str, len: usize) -> Result<&[i64]> {
        let v = self.ints(key)?;
        if v.len() != len {
            return Err(self.error(format!(
                "feature `{key}` has {} values, expected {len}",
                v.len()
            )));
        }
        Ok(v)
    }

    /// Per-agent, per-step values of `state/{past,current,future}/<field>` concatenated to 91
    /// steps: `out[agent * 91 + step]`.
    pub fn state_steps(&self, field: &str) -> Result<Vec<f32>> {
        let past = self.floats_len(&format!("state/past/{field}"), NUM_AGENTS * PAST_STEPS)?;
        let cur = self.floats_len(&format!("state/current/{field}"), NUM_AGENTS)?;
        let fut = self.floats_len(&format!("state/future/{field}"), NUM_AGENTS * FUTURE_STEPS)?;
        let steps = PAST_STEPS + 1 + FUTURE_STEPS;
        let mut out = Vec::with_capacity(NUM_AGENTS * steps);
        for a in 0..NUM_AGENTS {
            out.extend_from_slice(&past[a * PAST_STEPS..(a + 1) * PAST_STEPS]);
            out.push(cur[a]);
            out.extend_from_slice(&fut[a * FUTURE_STEPS..(a + 1) * FUTURE_STEPS]);
        }
        Ok(out)
    }

    /// Like [`ExampleScene::state_steps`] for int64 fields (`valid`, `timestamp_micros`).
    pub fn state_steps_i64(&self, field: &str) -> Result<Vec<i64>> {
        let past = self.ints_len(&format!("state/past/{field}"), NUM_AGENTS * PAST_STEPS)?;
        let cur = self.ints_len(&format!("state/current/{field}"), NUM_AGENTS)?;
        let fut = self.ints_len(&format!("state/future/{field}"), NUM_AGENTS * FUTURE_STEPS)?;
        let steps = PAST_STEPS + 1 + FUTURE_STEPS;
        let mut out = Vec::with_capacity(NUM_AGENTS * steps);
        for a in 0..NUM_AGENTS {
            out.extend_from_slice(&past[a * PAST_STEPS..(a + 1) * PAST_STEPS]);
            out.push(cur[a]);
            out.extend_from_slice(&fut[a * FUTURE_STEPS..(a + 1) * FUTURE_STEPS]);
        }
        Ok(out)
    }

    /// Maps the example into the scene model.
    ///
    /// - Tracks: agent slots with `state/id >= 0` (the layout pads with id -1), in slot order.
    /// - Timestamps: per step, the largest `timestamp_micros` over agents valid at that step,
    ///   in seconds; steps no agent is valid at get `0.1 * step`.
    /// - Map: valid roadgraph samples grouped into polylines by runs of equal `id` in stored
    ///   order; the v1.0 type decides the feature kind (lane centres 0..3, road lines 6..13,
    ///   road edges 15/16, stop sign 17 at its first sample, crosswalk 18 and speed bump 19 as
    ///   polygons). Other type values are an error naming the sample.
    /// - Signals: valid `traffic_light_state` entries per step, lane = the signal's id.
    pub fn to_scenario(&self) -> Result<Scenario> {
        let steps = PAST_STEPS + 1 + FUTURE_STEPS;
        let x = self.state_steps("x")?;
        let y = self.state_steps("y")?;
        let z = self.state_steps("z")?;
        let length = self.state_steps("length")?;
        let width = self.state_steps("width")?;
        let height = self.state_steps("height")?;
        let yaw = self.state_steps("bbox_yaw")?;
        let vx = self.state_steps("velocity_x")?;
        let vy = self.state_steps("velocity_y")?;
        let valid = self.state_steps_i64("valid")?;
        let ts = self.state_steps_i64("timestamp_micros")?;
        let ids = self.floats_len("state/id", NUM_AGENTS)?;
        let types = self.floats_len("state/type", NUM_AGENTS)?;
        let is_sdc = self.ints_len("state/is_sdc", NUM_AGENTS)?;
        let ttp = self.ints_len("state/tracks_to_predict", NUM_AGENTS)?;
        let ooi = self.ints_len("state/objects_of_interest", NUM_AGENTS)?;
        let difficulty = self.ints_len("state/difficulty_level", NUM_AGENTS)?;

        let mut timestamps = vec![f64::NAN; steps];
        for a in 0..NUM_AGENTS {
            for s in 0..steps {
                if valid[a * steps + s] > 0 {
                    let t = ts[a * steps + s] as f64 * 1e-6;
                    if timestamps[s].is_nan() || t > timestamps[s] {
                        timestamps[s] = t;
                    }
                }
            }
        }
        for (s, t) in timestamps.iter_mut().enumerate() {
            if t.is_nan() {
                *t = 0.1 * s as f64;
            }
        }

        let mut tracks = Vec::new();
        let mut sdc_track_index = None;
        let mut tracks_to_predict = Vec::new();
        let mut objects_of_interest = Vec::new();
        for a in 0..NUM_AGENTS {
            if ids[a] < 0.0 {
                continue;
            }
            let id = ids[a] as i32;
            let object_type = ObjectType::from_i32(types[a] as i32)
                .ok_or_else(|| self.error(format!("state/type[{a}] = {} is not 0..4", types[a])))?;
            let states = (0..steps)
                .map(|s| {
                    let i = a * steps + s;
                    ObjectState {
                        center_x: x[i] as f64,
                        center_y: y[i] as f64,
                        center_z: z[i] as f64,
                        length: length[i],
                        width: width[i],
                        height: height[i],
                        heading: yaw[i] as f64,
                        velocity_x: vx[i] as f64,
                        velocity_y: vy[i] as f64,
                        valid: valid[i] > 0,
                    }
                })
                .collect();
            let index = tracks.len();
            if is_sdc[a] == 1 {
                sdc_track_index = Some(index);
            }
            if ttp[a] == 1 {
                tracks_to_predict.push(RequiredPrediction {
                    track_index: index,
                    difficulty: Difficulty::from_i32(difficulty[a] as i32).ok_or_else(|| {
                        self.error(format!(
                            "state/difficulty_level[{a}] = {} is not 0..2",
                            difficulty[a]
                        ))
                    })?,
                });
            }
            if ooi[a] == 1 {
                objects_of_interest.push(id);
            }
            tracks.push(Track {
                id,
                object_type,
                states,
                av2: None,
            });
        }

        let map_features = self.roadgraph_features()?;
        let dynamic_map_states = self.signal_states(steps)?;
        let scenario = Scenario {
            id: self.scenario_id.clone(),
            source: SourceFormat::WomdTfExample,
            timestamps_seconds: timestamps,
            current_time_index: PAST_STEPS,
            tracks,
            map_features,
            dynamic_map_states,
            sdc_track_index,
            objects_of_interest,
            tracks_to_predict,
            av2: None,
        };
        scenario.validate()?;
        Ok(scenario)
    }

    fn roadgraph_features(&self) -> Result<Vec<MapFeature>> {
        let xyz = self.floats("roadgraph_samples/xyz")?;
        let n = xyz.len() / 3;
        if xyz.len() % 3 != 0 {
            return Err(self.error(format!(
                "roadgraph_samples/xyz has {} values, not a multiple of 3",
                xyz.len()
            )));
        }
        let ids = self.ints_len("roadgraph_samples/id", n)?;
        let types = self.ints_len("roadgraph_samples/type", n)?;
        let valid = self.ints_len("roadgraph_samples/valid", n)?;
        let mut out = Vec::new();
        let mut i = 0;
        while i < n {
            if valid[i] == 0 {
                i += 1;
                continue;
            }
            let (id, ty) = (ids[i], types[i]);
            let start = i;
            while i < n && valid[i] != 0 && ids[i] == id && types[i] == ty {
                i += 1;
            }
            let points: Vec<MapPoint> = (start..i)
                .map(|k| {
                    MapPoint::new(
                        xyz[3 * k] as f64,
                        xyz[3 * k + 1] as f64,
                        xyz[3 * k + 2] as f64,
                    )
                })
                .collect();
            let kind = match ty {
                0..=3 => MapFeatureKind::Lane(LaneCenter {
                    lane_type: LaneType::from_i32(ty as i32).unwrap_or_default(),
                    polyline: points,
                    ..LaneCenter::default()
                }),
                6..=13 => MapFeatureKind::RoadLine(RoadLine {
                    line_type: RoadLineType::from_i32(ty as i32 - 5).unwrap_or_default(),
                    polyline: points,
                }),
                15 | 16 => MapFeatureKind::RoadEdge(RoadEdge {
                    edge_type: RoadEdgeType::from_i32(ty as i32 - 14).unwrap_or_default(),
                    polyline: points,
                }),
                17 => MapFeatureKind::StopSign(StopSign {
                    lanes: Vec::new(),
                    position: points[0],
                }),
                18 => MapFeatureKind::Crosswalk(points),
                19 => MapFeatureKind::SpeedBump(points),
                other => {
                    return Err(self.error(format!(
                        "roadgraph_samples/type[{start}] = {other} is not a v1.0 roadgraph type (0..3, 6..13, 15..19)"
                    )));
                }
            };
            out.push(MapFeature { id, kind });
        }
        Ok(out)
    }

    fn signal_states(&self, steps: usize) -> Result<Vec<DynamicMapState>> {
        let get = |part: &str, field: &str, len: usize| -> Result<Vec<f32>> {
            Ok(self
                .floats_len(&format!("traffic_light_state/{part}/{field}"), len)?
                .to_vec())
        };
        let geti = |part: &str, field: &str, len: usize| -> Result<Vec<i64>> {
            Ok(self
                .ints_len(&format!("traffic_light_state/{part}/{field}"), len)?
                .to_vec())
        };
        // traffic_light_state/<part>/<field> is [steps_in_part, 16], row-major by step.
        let parts = [
            ("past", PAST_STEPS),
            ("current", 1),
            ("future", FUTURE_STEPS),
        ];
        let mut out = Vec::with_capacity(steps);
        let mut any = false;
        for (part, n) in parts {
            let len = n * TRAFFIC_LIGHTS;
            let state = geti(part, "state", len)?;
            let valid = geti(part, "valid", len)?;
            let x = get(part, "x", len)?;
            let y = get(part, "y", len)?;
            let z = get(part, "z", len)?;
            let id = geti(part, "id", len)?;
            for s in 0..n {
                let mut lane_states = Vec::new();
                for k in 0..TRAFFIC_LIGHTS {
                    let i = s * TRAFFIC_LIGHTS + k;
                    if valid[i] == 0 {
                        continue;
                    }
                    any = true;
                    lane_states.push(TrafficSignalLaneState {
                        lane: id[i],
                        state: SignalState::from_i32(state[i] as i32).ok_or_else(|| {
                            self.error(format!(
                                "traffic_light_state/{part}/state[{i}] = {} is not 0..8",
                                state[i]
                            ))
                        })?,
                        stop_point: MapPoint::new(x[i] as f64, y[i] as f64, z[i] as f64),
                    });
                }
                out.push(DynamicMapState { lane_states });
            }
        }
        if !any {
            out.clear();
        }
        Ok(out)
    }
}

/// Streams the examples of one TFRecord file.
pub struct ExampleReader {
    records: RecordReader,
}

impl ExampleReader {
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Ok(Self {
            records: RecordReader::open(path)?,
        })
    }

    /// Read only the records `filter` keeps (a job shard's part of the file).
    pub fn only(mut self, filter: crate::shard::RecordFilter) -> Self {
        self.records = self.records.only(filter);
        self
    }
}

impl Iterator for ExampleReader {
    type Item = Result<ExampleScene>;

    fn next(&mut self) -> Option<Self::Item> {
        let record = match self.records.next()? {
            Ok(r) => r,
            Err(e) => return Some(Err(e)),
        };
        Some(ExampleScene::decode(self.records.path(), &record))
    }
}

/// Reads every example of one TFRecord file.
pub fn read_examples(path: impl AsRef<Path>) -> Result<Vec<ExampleScene>> {
    ExampleReader::open(path)?.collect()
}

impl ExampleScene {
    /// The serialized `tf.train.Example` of these features (the inverse of [`Self::decode`]:
    /// decoding the bytes gives the same features), keys in sorted order, so the same features
    /// always give the same bytes.
    pub fn encode(&self) -> Vec<u8> {
        let feature = self
            .features
            .iter()
            .map(|(key, values)| {
                let kind = match values {
                    FeatureValues::Bytes(v) => {
                        wire::Kind::Bytes(wire::BytesList { value: v.clone() })
                    }
                    FeatureValues::Float(v) => {
                        wire::Kind::Float(wire::FloatList { value: v.clone() })
                    }
                    FeatureValues::Int64(v) => {
                        wire::Kind::Int64(wire::Int64List { value: v.clone() })
                    }
                };
                (key.clone(), wire::Feature { kind: Some(kind) })
            })
            .collect();
        let ex = wire::Example {
            features: Some(wire::Features { feature }),
        };
        prost::Message::encode_to_vec(&ex)
    }

    /// A scene from feature arrays made elsewhere (to be written with [`write_examples`]); the
    /// scenario id is the first value of the bytes feature `scenario/id`.
    pub fn from_features(features: BTreeMap<String, FeatureValues>) -> Result<Self> {
        let scenario_id = match features.get("scenario/id") {
            Some(FeatureValues::Bytes(b)) if !b.is_empty() => {
                String::from_utf8_lossy(&b[0]).into_owned()
            }
            _ => {
                return Err(SceneError::Invalid {
                    scenario: String::new(),
                    what: "tf.Example features need a bytes feature `scenario/id`".into(),
                });
            }
        };
        Ok(Self {
            scenario_id,
            features,
            path: PathBuf::from("<memory>"),
            record: 0,
        })
    }
}

/// Writes `scenes` as `tf.train.Example` records of one TFRecord file.
pub fn write_examples(path: impl AsRef<Path>, scenes: &[ExampleScene]) -> Result<()> {
    let mut w = crate::tfrecord::RecordWriter::create(path)?;
    for s in scenes {
        w.write(&s.encode())?;
    }
    w.finish().map(|_| ())
}

#[cfg(test)]
mod encode_tests {
    use super::*;

    #[test]
    fn encode_decode_round_trip() {
        let mut features = BTreeMap::new();
        features.insert(
            "scenario/id".to_string(),
            FeatureValues::Bytes(vec![b"abc".to_vec()]),
        );
        features.insert(
            "state/current/x".into(),
            FeatureValues::Float(vec![1.5, -2.0]),
        );
        features.insert("state/id".into(), FeatureValues::Int64(vec![7, 8]));
        let scene = ExampleScene::from_features(features).unwrap();
        let record = Record {
            index: 0,
            offset: 0,
            data: scene.encode(),
        };
        let back = ExampleScene::decode(Path::new("mem"), &record).unwrap();
        assert_eq!(back.scenario_id, "abc");
        assert_eq!(back.features, scene.features);
        assert!(ExampleScene::from_features(BTreeMap::new()).is_err());
    }
}
