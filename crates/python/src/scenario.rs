//! `Scenario`, `Track`, `MapFeature` and `Example`: Python views of the Rust scene model.
//! Nothing is converted until it is asked for; arrays are built on access.

use std::sync::Arc;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use scene::womd::tf_example::{ExampleScene, FeatureValues};
use scene::{MapFeatureType, Scenario};

use crate::arrays::array;
use crate::errors::{PyResultExt, invalid};

/// The per-step state fields, in the order of `Track.states` and `Scenario.to_arrays()["states"]`.
pub const STATE_FIELDS: [&str; 9] = [
    "center_x",
    "center_y",
    "center_z",
    "length",
    "width",
    "height",
    "heading",
    "velocity_x",
    "velocity_y",
];

/// Map feature type codes of `to_arrays()["map_feature_type"]` (index into this list).
pub const MAP_FEATURE_TYPES: [MapFeatureType; 8] = [
    MapFeatureType::Lane,
    MapFeatureType::RoadLine,
    MapFeatureType::RoadEdge,
    MapFeatureType::StopSign,
    MapFeatureType::Crosswalk,
    MapFeatureType::SpeedBump,
    MapFeatureType::Driveway,
    MapFeatureType::DrivableArea,
];

fn state_row(s: &scene::ObjectState) -> [f64; 9] {
    [
        s.center_x,
        s.center_y,
        s.center_z,
        s.length as f64,
        s.width as f64,
        s.height as f64,
        s.heading,
        s.velocity_x,
        s.velocity_y,
    ]
}

/// A Python object from anything serde can write, through the `json` module (for the
/// type-specific attributes, where speed does not matter).
fn json_value<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| invalid(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// What `__reduce__` returns: the rebuilding function and its arguments.
type Reduced<'py> = (
    Bound<'py, PyAny>,
    (Bound<'py, PyBytes>, Option<Bound<'py, PyBytes>>),
);

/// One scenario: tracks over a time grid, the static map, per-step signal states (WOMD
/// `Scenario`, or an AV2 / tf.Example / synthetic scene mapped into the same model).
#[pyclass(frozen, name = "Scenario", module = "redmotion._redmotion")]
pub struct PyScenario {
    pub inner: Arc<Scenario>,
    /// The tf.Example it was read from, when it was (variant A features read it directly, as
    /// the reference does).
    pub example: Option<Arc<ExampleScene>>,
}

impl PyScenario {
    pub fn new(s: Scenario) -> Self {
        Self {
            inner: Arc::new(s),
            example: None,
        }
    }
}

#[pymethods]
impl PyScenario {
    /// The scenario id (`Scenario.scenario_id`).
    #[getter]
    fn scenario_id(&self) -> &str {
        &self.inner.id
    }

    /// Where the scene came from: "womd_scenario", "womd_tf_example", "av2" or "synthetic".
    #[getter]
    fn source(&self) -> &'static str {
        match self.inner.source {
            scene::SourceFormat::WomdScenario => "womd_scenario",
            scene::SourceFormat::WomdTfExample => "womd_tf_example",
            scene::SourceFormat::Av2 => "av2",
            scene::SourceFormat::Synthetic => "synthetic",
        }
    }

    /// float64 [steps]: seconds of each step.
    #[getter]
    fn timestamps_seconds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = self.inner.timestamps_seconds.clone();
        let n = t.len();
        array(py, t, &[n])
    }

    /// The index of the current ("now") step (WOMD 10, AV2 49).
    #[getter]
    fn current_time_index(&self) -> usize {
        self.inner.current_time_index
    }

    /// Index into `tracks` of the self-driving car, or None.
    #[getter]
    fn sdc_track_index(&self) -> Option<usize> {
        self.inner.sdc_track_index
    }

    /// Track ids of the objects of interest.
    #[getter]
    fn objects_of_interest(&self) -> Vec<i32> {
        self.inner.objects_of_interest.clone()
    }

    /// int64 [n]: indices into `tracks` of the objects to predict.
    #[getter]
    fn tracks_to_predict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<i64> = self
            .inner
            .tracks_to_predict
            .iter()
            .map(|r| r.track_index as i64)
            .collect();
        let n = v.len();
        array(py, v, &[n])
    }

    /// int64 [n]: difficulty (0 none, 1 level 1, 2 level 2) of each object to predict.
    #[getter]
    fn tracks_to_predict_difficulty<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<i64> = self
            .inner
            .tracks_to_predict
            .iter()
            .map(|r| r.difficulty as i64)
            .collect();
        let n = v.len();
        array(py, v, &[n])
    }

    /// The tracks, in scenario order.
    #[getter]
    fn tracks(&self) -> Vec<PyTrack> {
        (0..self.inner.tracks.len())
            .map(|index| PyTrack {
                scenario: self.inner.clone(),
                index,
            })
            .collect()
    }

    /// The static map features, in scenario order.
    #[getter]
    fn map_features(&self) -> Vec<PyMapFeature> {
        (0..self.inner.map_features.len())
            .map(|index| PyMapFeature {
                scenario: self.inner.clone(),
                index,
            })
            .collect()
    }

    /// Per step, the list of signal states: dicts with `lane` (feature id), `state` (the
    /// `TrafficSignalLaneState.State` name) and `stop_point` ({x, y, z}).
    #[getter]
    fn dynamic_map_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let steps: Vec<&Vec<scene::TrafficSignalLaneState>> = self
            .inner
            .dynamic_map_states
            .iter()
            .map(|d| &d.lane_states)
            .collect();
        json_value(py, &steps)
    }

    /// AV2 scenario attributes (city, map id, focal track, ...) or None.
    #[getter]
    fn av2<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner
            .av2
            .as_ref()
            .map(|a| json_value(py, a))
            .transpose()
    }

    /// The dense tensors PyTorch code expects. `dtype` ("float32" or "float64") is that of the
    /// float arrays. Keys: `object_id` [A], `object_type` [A], `states` [A, T, 9] (fields of
    /// `STATE_FIELDS`), `valid` [A, T], `timestamps_seconds` [T], `current_time_index`,
    /// `sdc_track_index` (-1 if none), `tracks_to_predict` [P], `tracks_to_predict_difficulty`
    /// [P], `objects_of_interest` [O]; the map as `map_feature_id` [F], `map_feature_type` [F]
    /// (codes of `MAP_FEATURE_TYPES`), `map_polyline_offsets` [F + 1] (feature f owns points
    /// offsets[f]..offsets[f + 1]), `map_points` [N, 3]; signals as `traffic_light_lane_id`
    /// [T, L], `traffic_light_state` [T, L], `traffic_light_stop_point` [T, L, 3] and
    /// `traffic_light_valid` [T, L] (L = most signals at one step).
    #[pyo3(signature = (dtype = "float32"))]
    fn to_arrays<'py>(&self, py: Python<'py>, dtype: &str) -> PyResult<Bound<'py, PyDict>> {
        let wide = match dtype {
            "float32" => false,
            "float64" => true,
            other => {
                return Err(invalid(format!(
                    "dtype {other:?}: expected \"float32\" or \"float64\""
                )));
            }
        };
        let floats = |v: Vec<f64>, shape: &[usize]| -> PyResult<Bound<'py, PyAny>> {
            if wide {
                array(py, v, shape)
            } else {
                array(py, v.into_iter().map(|x| x as f32).collect(), shape)
            }
        };
        let s = &*self.inner;
        let (a, t) = (s.tracks.len(), s.num_steps());
        let d = PyDict::new(py);
        d.set_item("scenario_id", &s.id)?;
        let ids: Vec<i64> = s.tracks.iter().map(|tr| tr.id as i64).collect();
        d.set_item("object_id", array(py, ids, &[a])?)?;
        let types: Vec<i64> = s.tracks.iter().map(|tr| tr.object_type as i64).collect();
        d.set_item("object_type", array(py, types, &[a])?)?;
        let mut states = Vec::with_capacity(a * t * 9);
        let mut valid = Vec::with_capacity(a * t);
        for tr in &s.tracks {
            if tr.states.len() != t {
                return Err(invalid(format!(
                    "scenario {}: track {} has {} states for {t} timestamps",
                    s.id,
                    tr.id,
                    tr.states.len()
                )));
            }
            for st in &tr.states {
                states.extend_from_slice(&state_row(st));
                valid.push(st.valid);
            }
        }
        d.set_item("states", floats(states, &[a, t, 9])?)?;
        d.set_item("valid", array(py, valid, &[a, t])?)?;
        d.set_item(
            "timestamps_seconds",
            array(py, s.timestamps_seconds.clone(), &[t])?,
        )?;
        d.set_item("current_time_index", s.current_time_index)?;
        d.set_item(
            "sdc_track_index",
            s.sdc_track_index.map_or(-1, |i| i as i64),
        )?;
        let ttp: Vec<i64> = s
            .tracks_to_predict
            .iter()
            .map(|r| r.track_index as i64)
            .collect();
        let difficulty: Vec<i64> = s
            .tracks_to_predict
            .iter()
            .map(|r| r.difficulty as i64)
            .collect();
        let p = ttp.len();
        d.set_item("tracks_to_predict", array(py, ttp, &[p])?)?;
        d.set_item("tracks_to_predict_difficulty", array(py, difficulty, &[p])?)?;
        let ooi: Vec<i64> = s.objects_of_interest.iter().map(|&i| i as i64).collect();
        let o = ooi.len();
        d.set_item("objects_of_interest", array(py, ooi, &[o])?)?;

        let f = s.map_features.len();
        let mut feature_id = Vec::with_capacity(f);
        let mut feature_type = Vec::with_capacity(f);
        let mut offsets = Vec::with_capacity(f + 1);
        let mut points = Vec::new();
        offsets.push(0i64);
        for m in &s.map_features {
            feature_id.push(m.id);
            let ty = m.kind.feature_type();
            feature_type.push(MAP_FEATURE_TYPES.iter().position(|&x| x == ty).unwrap_or(0) as i64);
            for q in m.kind.points() {
                points.extend_from_slice(&[q.x, q.y, q.z]);
            }
            offsets.push((points.len() / 3) as i64);
        }
        let n = points.len() / 3;
        d.set_item("map_feature_id", array(py, feature_id, &[f])?)?;
        d.set_item("map_feature_type", array(py, feature_type, &[f])?)?;
        d.set_item("map_polyline_offsets", array(py, offsets, &[f + 1])?)?;
        d.set_item("map_points", floats(points, &[n, 3])?)?;

        let steps = s.dynamic_map_states.len();
        let l = s
            .dynamic_map_states
            .iter()
            .map(|x| x.lane_states.len())
            .max()
            .unwrap_or(0);
        let mut lane = vec![-1i64; steps * l];
        let mut state = vec![0i64; steps * l];
        let mut stop = vec![0f64; steps * l * 3];
        let mut lvalid = vec![false; steps * l];
        for (ti, dm) in s.dynamic_map_states.iter().enumerate() {
            for (li, ls) in dm.lane_states.iter().enumerate() {
                let i = ti * l + li;
                lane[i] = ls.lane;
                state[i] = ls.state as i64;
                stop[i * 3..i * 3 + 3].copy_from_slice(&[
                    ls.stop_point.x,
                    ls.stop_point.y,
                    ls.stop_point.z,
                ]);
                lvalid[i] = true;
            }
        }
        d.set_item("traffic_light_lane_id", array(py, lane, &[steps, l])?)?;
        d.set_item("traffic_light_state", array(py, state, &[steps, l])?)?;
        d.set_item("traffic_light_stop_point", floats(stop, &[steps, l, 3])?)?;
        d.set_item("traffic_light_valid", array(py, lvalid, &[steps, l])?)?;
        Ok(d)
    }

    /// The scenario as a serialized WOMD `Scenario` proto (one TFRecord payload).
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &scene::womd::encode_scenario(&self.inner))
    }

    /// A scenario from a serialized WOMD `Scenario` proto.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<PyScenario> {
        let record = scene::tfrecord::Record {
            index: 0,
            offset: 0,
            data: data.to_vec(),
        };
        let s = scene::womd::decode_scenario(std::path::Path::new("<bytes>"), &record).py()?;
        Ok(PyScenario::new(s))
    }

    /// Pickling (DataLoader workers, multiprocessing): the whole scene model, losslessly.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let state = postcard::to_stdvec(&*self.inner).map_err(|e| invalid(e.to_string()))?;
        let example = self.example.as_ref().map(|e| PyBytes::new(py, &e.encode()));
        let module = py.import("redmotion._redmotion")?;
        Ok((
            module.getattr("_scenario_from_state")?,
            (PyBytes::new(py, &state), example),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(id={:?}, source={}, tracks={}, map_features={}, steps={}, tracks_to_predict={})",
            self.inner.id,
            self.source(),
            self.inner.tracks.len(),
            self.inner.map_features.len(),
            self.inner.num_steps(),
            self.inner.tracks_to_predict.len()
        )
    }
}

/// Rebuilds a pickled `Scenario` (see `Scenario.__reduce__`).
#[pyfunction]
#[pyo3(signature = (state, example = None))]
pub fn _scenario_from_state(state: &[u8], example: Option<&[u8]>) -> PyResult<PyScenario> {
    let s: Scenario =
        postcard::from_bytes(state).map_err(|e| invalid(format!("bad pickled Scenario: {e}")))?;
    let example = example
        .map(|bytes| {
            let record = scene::tfrecord::Record {
                index: 0,
                offset: 0,
                data: bytes.to_vec(),
            };
            ExampleScene::decode(std::path::Path::new("<pickle>"), &record).py()
        })
        .transpose()?;
    Ok(PyScenario {
        inner: Arc::new(s),
        example: example.map(Arc::new),
    })
}

/// One track of a scenario.
#[pyclass(frozen, name = "Track", module = "redmotion._redmotion")]
pub struct PyTrack {
    scenario: Arc<Scenario>,
    index: usize,
}

impl PyTrack {
    fn track(&self) -> &scene::Track {
        &self.scenario.tracks[self.index]
    }

    fn field<'py>(
        &self,
        py: Python<'py>,
        f: fn(&scene::ObjectState) -> f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self.track().states.iter().map(f).collect();
        let n = v.len();
        array(py, v, &[n])
    }
}

#[pymethods]
impl PyTrack {
    /// The WOMD track id (AV2: a number assigned per scenario; see `av2` for the string id).
    #[getter]
    fn id(&self) -> i32 {
        self.track().id
    }

    /// WOMD object type: 0 unset, 1 vehicle, 2 pedestrian, 3 cyclist, 4 other.
    #[getter]
    fn object_type(&self) -> i32 {
        self.track().object_type as i32
    }

    /// "vehicle", "pedestrian", "cyclist", "other" or "unset".
    #[getter]
    fn object_type_name(&self) -> &'static str {
        self.track().object_type.name()
    }

    /// float64 [steps, 9]: the states, fields in `STATE_FIELDS` order.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = self.track();
        let v: Vec<f64> = t.states.iter().flat_map(state_row).collect();
        array(py, v, &[t.states.len(), 9])
    }

    /// bool [steps]: which states are valid.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<bool> = self.track().states.iter().map(|s| s.valid).collect();
        let n = v.len();
        array(py, v, &[n])
    }

    /// float64 [steps]
    #[getter]
    fn center_x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.center_x)
    }
    /// float64 [steps]
    #[getter]
    fn center_y<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.center_y)
    }
    /// float64 [steps]
    #[getter]
    fn center_z<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.center_z)
    }
    /// float64 [steps]
    #[getter]
    fn length<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.length as f64)
    }
    /// float64 [steps]
    #[getter]
    fn width<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.width as f64)
    }
    /// float64 [steps]
    #[getter]
    fn height<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.height as f64)
    }
    /// float64 [steps], radians
    #[getter]
    fn heading<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.heading)
    }
    /// float64 [steps], m/s
    #[getter]
    fn velocity_x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.velocity_x)
    }
    /// float64 [steps], m/s
    #[getter]
    fn velocity_y<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, |s| s.velocity_y)
    }

    /// AV2 track facts (string id, AV2 object type, category) or None.
    #[getter]
    fn av2<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.track()
            .av2
            .as_ref()
            .map(|a| json_value(py, a))
            .transpose()
    }

    fn __repr__(&self) -> String {
        let t = self.track();
        format!(
            "Track(id={}, type={}, valid_states={}/{})",
            t.id,
            t.object_type.name(),
            t.valid_count(),
            t.states.len()
        )
    }
}

/// One static map feature.
#[pyclass(frozen, name = "MapFeature", module = "redmotion._redmotion")]
pub struct PyMapFeature {
    scenario: Arc<Scenario>,
    index: usize,
}

impl PyMapFeature {
    fn feature(&self) -> &scene::MapFeature {
        &self.scenario.map_features[self.index]
    }
}

#[pymethods]
impl PyMapFeature {
    /// The WOMD map feature id.
    #[getter]
    fn id(&self) -> i64 {
        self.feature().id
    }

    /// "lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway" or
    /// "drivable_area" (AV2).
    #[getter]
    fn r#type(&self) -> &'static str {
        self.feature().kind.feature_type().name()
    }

    /// float64 [points, 3]: the polyline or polygon (a stop sign: its position).
    #[getter]
    fn polyline<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pts = self.feature().kind.points();
        let v: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        array(py, v, &[pts.len(), 3])
    }

    /// Every field of the feature (lane type, speed limit, neighbours, controlled lanes, ...)
    /// as a dict, keyed by the variant name.
    #[getter]
    fn attributes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, &self.feature().kind)
    }

    fn __repr__(&self) -> String {
        let f = self.feature();
        format!(
            "MapFeature(id={}, type={}, points={})",
            f.id,
            f.kind.feature_type().name(),
            f.kind.points().len()
        )
    }
}

/// One WOMD v1.0 `tf.Example` scene: its raw feature arrays.
#[pyclass(frozen, name = "Example", module = "redmotion._redmotion")]
pub struct PyExample {
    pub inner: Arc<ExampleScene>,
}

#[pymethods]
impl PyExample {
    /// Creates an example from feature arrays (`{"scenario/id": [b"..."], "state/current/x":
    /// float array, ...}`): float arrays become float lists, integer arrays int64 lists, bytes
    /// and str lists bytes lists.
    #[new]
    fn new(features: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut map = std::collections::BTreeMap::new();
        for (k, v) in features.iter() {
            let key: String = k.extract()?;
            map.insert(key.clone(), feature_values(&key, &v)?);
        }
        Ok(Self {
            inner: Arc::new(ExampleScene::from_features(map).py()?),
        })
    }

    #[getter]
    fn scenario_id(&self) -> &str {
        &self.inner.scenario_id
    }

    /// {key: numpy array (float32 / int64) or list of bytes}, as stored.
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.inner.features {
            match v {
                FeatureValues::Float(x) => d.set_item(k, array(py, x.clone(), &[x.len()])?)?,
                FeatureValues::Int64(x) => d.set_item(k, array(py, x.clone(), &[x.len()])?)?,
                FeatureValues::Bytes(x) => {
                    let list: Vec<Bound<'py, PyBytes>> =
                        x.iter().map(|b| PyBytes::new(py, b)).collect();
                    d.set_item(k, list)?
                }
            }
        }
        Ok(d)
    }

    /// The scene model of this example (as the CLI converts it), keeping the example for
    /// variant-A features.
    fn to_scenario(&self) -> PyResult<PyScenario> {
        Ok(PyScenario {
            inner: Arc::new(self.inner.to_scenario().py()?),
            example: Some(self.inner.clone()),
        })
    }

    /// The serialized `tf.train.Example`.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.encode())
    }

    fn __repr__(&self) -> String {
        format!(
            "Example(id={:?}, features={})",
            self.inner.scenario_id,
            self.inner.features.len()
        )
    }
}

fn feature_values(key: &str, v: &Bound<'_, PyAny>) -> PyResult<FeatureValues> {
    if let Ok(list) = v.extract::<Vec<Vec<u8>>>() {
        return Ok(FeatureValues::Bytes(list));
    }
    if let Ok(list) = v.extract::<Vec<String>>() {
        return Ok(FeatureValues::Bytes(
            list.into_iter().map(String::into_bytes).collect(),
        ));
    }
    let kind: String = v
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract())
        .unwrap_or_else(|_| "f".into());
    if matches!(kind.as_str(), "i" | "u" | "b") {
        Ok(FeatureValues::Int64(
            crate::arrays::input::<i64>(v, key, None)?.data,
        ))
    } else {
        Ok(FeatureValues::Float(
            crate::arrays::input::<f32>(v, key, None)?.data,
        ))
    }
}
