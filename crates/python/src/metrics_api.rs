//! `redmotion.metrics`: the official `motion_metrics` op's interface on numpy arrays, file-level
//! evaluation (WOMD and AV2) and a mergeable `Evaluator` for training loops.

use std::path::PathBuf;
use std::sync::Mutex;

use metrics::op::{OpInputs, OpShape};
use metrics::womd::WomdAccumulator;
use metrics::{MotionMetricsConfig, PredictionGroup, ScenarioPrediction, WomdReport};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyTuple};

use crate::arrays::{Input, array, input};
use crate::errors::{PyResultExt, invalid};
use crate::reading::paths_arg;
use crate::scenario::PyScenario;

/// `config` as given from Python: None (the challenge config), a serialized
/// `MotionMetricsConfig` (bytes, what MTR/HPTR pass), its text form (str), or a protobuf
/// message with `SerializeToString()`.
pub fn config_arg(config: Option<&Bound<'_, PyAny>>) -> PyResult<MotionMetricsConfig> {
    let Some(c) = config else {
        return Ok(MotionMetricsConfig::challenge());
    };
    if c.is_none() {
        return Ok(MotionMetricsConfig::challenge());
    }
    if let Ok(b) = c.cast::<PyBytes>() {
        return MotionMetricsConfig::from_proto_bytes(b.as_bytes()).py();
    }
    if let Ok(text) = c.extract::<String>() {
        return MotionMetricsConfig::from_textproto(&text).py();
    }
    if let Ok(bytes) = c.call_method0("SerializeToString") {
        let b: Vec<u8> = bytes.extract()?;
        return MotionMetricsConfig::from_proto_bytes(&b).py();
    }
    Err(invalid(
        "config: expected None, a serialized MotionMetricsConfig (bytes), its text format (str) \
         or a MotionMetricsConfig message",
    ))
}

static MOTION_METRICS: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// The namedtuple type of `motion_metrics`' result.
fn result_type(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    MOTION_METRICS
        .get_or_try_init(py, || {
            let t = py.import("collections")?.call_method1(
                "namedtuple",
                (
                    "MotionMetrics",
                    [
                        "min_ade",
                        "min_fde",
                        "miss_rate",
                        "overlap_rate",
                        "mean_average_precision",
                        "soft_mean_average_precision",
                    ],
                ),
            )?;
            t.setattr("__module__", "redmotion.metrics")?;
            Ok::<_, PyErr>(t.unbind())
        })
        .map(|t| t.bind(py))
}

/// The op's arguments read from Python (owned, so that the GIL can be released).
struct OwnedInputs {
    shape: OpShape,
    trajectory: Vec<f32>,
    score: Vec<f32>,
    gt: Vec<f32>,
    gt_valid: Vec<bool>,
    indices: Vec<i64>,
    mask: Vec<bool>,
    object_type: Vec<i64>,
    object_id: Option<Vec<i64>>,
    scenario_id: Option<Vec<String>>,
}

impl OwnedInputs {
    #[allow(clippy::too_many_arguments)]
    fn read(
        prediction_trajectory: &Bound<'_, PyAny>,
        prediction_score: &Bound<'_, PyAny>,
        ground_truth_trajectory: &Bound<'_, PyAny>,
        ground_truth_is_valid: &Bound<'_, PyAny>,
        prediction_ground_truth_indices: &Bound<'_, PyAny>,
        prediction_ground_truth_indices_mask: &Bound<'_, PyAny>,
        object_type: &Bound<'_, PyAny>,
        object_id: Option<&Bound<'_, PyAny>>,
        scenario_id: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let traj: Input<f32> = input(prediction_trajectory, "prediction_trajectory", Some(6))?;
        let score: Input<f32> = input(prediction_score, "prediction_score", Some(3))?;
        let gt: Input<f32> = input(ground_truth_trajectory, "ground_truth_trajectory", Some(4))?;
        let gt_valid: Input<bool> = input(ground_truth_is_valid, "ground_truth_is_valid", Some(3))?;
        let indices: Input<i64> = input(
            prediction_ground_truth_indices,
            "prediction_ground_truth_indices",
            Some(3),
        )?;
        let mask: Input<bool> = input(
            prediction_ground_truth_indices_mask,
            "prediction_ground_truth_indices_mask",
            Some(3),
        )?;
        let object_type: Input<i64> = input(object_type, "object_type", Some(2))?;
        let object_id = object_id
            .filter(|o| !o.is_none())
            .map(|o| input::<i64>(o, "object_id", Some(2)).map(|i| i.data))
            .transpose()?;
        let scenario_id = scenario_id
            .filter(|o| !o.is_none())
            .map(|o| {
                o.try_iter()?
                    .map(|item| {
                        let item = item?;
                        match item.extract::<Vec<u8>>() {
                            Ok(b) if item.cast::<PyBytes>().is_ok() => {
                                Ok(String::from_utf8_lossy(&b).into_owned())
                            }
                            _ => Ok(item.str()?.to_string()),
                        }
                    })
                    .collect::<PyResult<Vec<String>>>()
            })
            .transpose()?;
        let t = &traj.shape;
        if gt.shape[3] != 7 {
            return Err(invalid(format!(
                "ground_truth_trajectory: shape {:?}, expected [B, A, T, 7] (x, y, length, width, \
                 heading, vx, vy)",
                gt.shape
            )));
        }
        if t[5] != 2 {
            return Err(invalid(format!(
                "prediction_trajectory: shape {t:?}, expected [B, M, K, N, T, 2]"
            )));
        }
        let shape = OpShape {
            batch: t[0],
            predictions: t[1],
            modes: t[2],
            agents_per_prediction: t[3],
            prediction_steps: t[4],
            objects: gt.shape[1],
            track_steps: gt.shape[2],
        };
        Ok(Self {
            shape,
            trajectory: traj.data,
            score: score.data,
            gt: gt.data,
            gt_valid: gt_valid.data,
            indices: indices.data,
            mask: mask.data,
            object_type: object_type.data,
            object_id,
            scenario_id,
        })
    }

    fn view(&self) -> OpInputs<'_> {
        OpInputs {
            shape: self.shape,
            prediction_trajectory: &self.trajectory,
            prediction_score: &self.score,
            ground_truth_trajectory: &self.gt,
            ground_truth_is_valid: &self.gt_valid,
            prediction_ground_truth_indices: &self.indices,
            prediction_ground_truth_indices_mask: &self.mask,
            object_type: &self.object_type,
            object_id: self.object_id.as_deref(),
            scenario_id: self.scenario_id.as_deref(),
        }
    }
}

/// Drop-in for `waymo_open_dataset.metrics.ops.py_metrics_ops.motion_metrics`: the same
/// arguments, shapes and outputs, on numpy arrays (any numeric dtype; cast as the op's float32,
/// int64 and bool) and without TensorFlow.
///
/// prediction_trajectory [B, M, K, N, T, 2], prediction_score [B, M, K],
/// ground_truth_trajectory [B, A, TG, 7] (x, y, length, width, heading, vx, vy),
/// ground_truth_is_valid [B, A, TG], prediction_ground_truth_indices [B, M, N],
/// prediction_ground_truth_indices_mask [B, M, N], object_type [B, A], object_id [B, A]
/// (default: the agent index), scenario_id [B] (error messages only), config: None (the
/// challenge config), the serialized `MotionMetricsConfig` bytes, or its text format.
///
/// Returns `MotionMetrics(min_ade, min_fde, miss_rate, overlap_rate, mean_average_precision,
/// soft_mean_average_precision)`, each float32 [breakdowns] in `breakdown_names(config)` order,
/// -1 where a breakdown has no objects (as the op returns it). The first five are the op's
/// outputs, so `result[i][j]` indexing works as with the op.
#[pyfunction]
#[pyo3(signature = (prediction_trajectory, prediction_score, ground_truth_trajectory,
    ground_truth_is_valid, prediction_ground_truth_indices, prediction_ground_truth_indices_mask,
    object_type, object_id = None, scenario_id = None, config = None))]
#[allow(clippy::too_many_arguments)]
pub fn motion_metrics<'py>(
    py: Python<'py>,
    prediction_trajectory: &Bound<'py, PyAny>,
    prediction_score: &Bound<'py, PyAny>,
    ground_truth_trajectory: &Bound<'py, PyAny>,
    ground_truth_is_valid: &Bound<'py, PyAny>,
    prediction_ground_truth_indices: &Bound<'py, PyAny>,
    prediction_ground_truth_indices_mask: &Bound<'py, PyAny>,
    object_type: &Bound<'py, PyAny>,
    object_id: Option<&Bound<'py, PyAny>>,
    scenario_id: Option<&Bound<'py, PyAny>>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let config = config_arg(config)?;
    let inputs = OwnedInputs::read(
        prediction_trajectory,
        prediction_score,
        ground_truth_trajectory,
        ground_truth_is_valid,
        prediction_ground_truth_indices,
        prediction_ground_truth_indices_mask,
        object_type,
        object_id,
        scenario_id,
    )?;
    let out = py
        .detach(|| metrics::op::motion_metrics(&config, &inputs.view()))
        .py()?;
    op_result(py, out)
}

fn op_result(py: Python<'_>, out: metrics::op::OpOutputs) -> PyResult<Bound<'_, PyAny>> {
    let n = out.min_ade.len();
    let fields = [
        array(py, out.min_ade, &[n])?,
        array(py, out.min_fde, &[n])?,
        array(py, out.miss_rate, &[n])?,
        array(py, out.overlap_rate, &[n])?,
        array(py, out.mean_average_precision, &[n])?,
        array(py, out.soft_mean_average_precision, &[n])?,
    ];
    result_type(py)?.call1(PyTuple::new(py, fields)?)
}

/// `config_util_py.get_breakdown_names_from_motion_config`: the breakdown names of
/// `motion_metrics`' outputs (`TYPE_VEHICLE_5`, ...; `config` as in `motion_metrics`).
#[pyfunction]
#[pyo3(signature = (config = None))]
pub fn breakdown_names(config: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    Ok(metrics::op::breakdown_names(&config_arg(config)?))
}

/// The serialized `MotionMetricsConfig` of `config` (None: the challenge config), as bytes.
#[pyfunction]
#[pyo3(signature = (config = None))]
pub fn serialize_config<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyBytes>> {
    Ok(PyBytes::new(py, &config_arg(config)?.to_proto_bytes()))
}

fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

/// The metrics of a submission file: WOMD (`.binproto`/`.bin`/`.tar.gz` against Scenario
/// shards) or AV2 (`.parquet` against scenario folders), returning the same dict as
/// `redmotion evaluate --json`. `format`: "womd", "av2" or None (AV2 for a `.parquet`
/// submission). A WOMD submission goes through `validate` first: errors in its predictions
/// raise `InvalidSubmissionError` (its `problems` attribute lists them) unless
/// `allow_invalid=True`, which scores it as the official op does.
#[pyfunction]
#[pyo3(signature = (scenarios, submission, format = None, config = None, allow_invalid = false))]
pub fn evaluate<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    submission: PathBuf,
    format: Option<&str>,
    config: Option<&Bound<'py, PyAny>>,
    allow_invalid: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let paths = paths_arg(scenarios)?;
    let av2 = match format {
        Some("womd") => false,
        Some("av2") => true,
        None => submission.extension().is_some_and(|e| e == "parquet"),
        Some(other) => {
            return Err(invalid(format!(
                "format {other:?}: expected \"womd\", \"av2\" or None"
            )));
        }
    };
    let json = if av2 {
        py.detach(|| -> Result<_, metrics::MetricsError> {
            let dirs = av2::find_scenario_dirs(&paths)?;
            Ok(metrics::evaluate_av2(&dirs, &submission)?.to_json())
        })
        .py()?
    } else {
        let config = config_arg(config)?;
        py.detach(|| {
            metrics::evaluate_womd_validated(&paths, &submission, &config, allow_invalid)
                .map(|e| e.report.to_json())
        })
        .py()?
    };
    json_to_py(py, &json)
}

/// Incremental WOMD metrics for a training or evaluation loop, mergeable across threads,
/// processes and data-parallel workers: the state holds every match list, so merging and then
/// computing mAP equals one pass over all the data (no averaging of averages). Picklable
/// (`torch.distributed.all_gather_object` works), or use `to_bytes`/`from_bytes`.
#[pyclass(name = "Evaluator", module = "redmotion._redmotion")]
pub struct Evaluator {
    acc: Mutex<WomdAccumulator>,
}

impl Evaluator {
    fn with<T>(&self, f: impl FnOnce(&mut WomdAccumulator) -> T) -> PyResult<T> {
        let mut guard = self
            .acc
            .lock()
            .map_err(|_| invalid("evaluator state poisoned by an earlier panic"))?;
        Ok(f(&mut guard))
    }
}

#[pymethods]
impl Evaluator {
    /// `config` as in `motion_metrics` (None: the challenge config).
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let config = config_arg(config)?;
        config.validate().py()?;
        Ok(Self {
            acc: Mutex::new(WomdAccumulator::new(config)),
        })
    }

    /// Adds the predictions for one scenario: `object_ids` [N] (track ids of objects to
    /// predict), `trajectories` [N, K, T, 2] (world x, y at the config's prediction steps:
    /// 16 points at 2 Hz in the challenge), `scores` [N, K].
    fn add(
        &self,
        py: Python<'_>,
        scenario: PyRef<'_, PyScenario>,
        object_ids: &Bound<'_, PyAny>,
        trajectories: &Bound<'_, PyAny>,
        scores: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let prediction = scenario_prediction(&scenario.inner.id, object_ids, trajectories, scores)?;
        let s = scenario.inner.clone();
        let gt = py.detach(|| metrics::ground_truth::GtScenario::from_scene(&s));
        self.with(|acc| acc.add_scenario(&gt, &prediction))?.py()
    }

    /// Adds a batch in `motion_metrics`' argument form (same names and shapes).
    #[pyo3(signature = (prediction_trajectory, prediction_score, ground_truth_trajectory,
        ground_truth_is_valid, prediction_ground_truth_indices,
        prediction_ground_truth_indices_mask, object_type, object_id = None, scenario_id = None))]
    #[allow(clippy::too_many_arguments)]
    fn add_batch(
        &self,
        py: Python<'_>,
        prediction_trajectory: &Bound<'_, PyAny>,
        prediction_score: &Bound<'_, PyAny>,
        ground_truth_trajectory: &Bound<'_, PyAny>,
        ground_truth_is_valid: &Bound<'_, PyAny>,
        prediction_ground_truth_indices: &Bound<'_, PyAny>,
        prediction_ground_truth_indices_mask: &Bound<'_, PyAny>,
        object_type: &Bound<'_, PyAny>,
        object_id: Option<&Bound<'_, PyAny>>,
        scenario_id: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let inputs = OwnedInputs::read(
            prediction_trajectory,
            prediction_score,
            ground_truth_trajectory,
            ground_truth_is_valid,
            prediction_ground_truth_indices,
            prediction_ground_truth_indices_mask,
            object_type,
            object_id,
            scenario_id,
        )?;
        let config = self.with(|acc| acc.config.clone())?;
        let mut part = WomdAccumulator::new(config);
        py.detach(|| metrics::op::accumulate(&mut part, &inputs.view()))
            .py()?;
        self.with(|acc| acc.merge(&part))
    }

    /// Merges another evaluator's state into this one (same config).
    fn merge(&self, other: PyRef<'_, Evaluator>) -> PyResult<()> {
        if std::ptr::eq(self, &*other) {
            return Err(invalid("an evaluator cannot be merged into itself"));
        }
        let theirs = other.with(|acc| acc.clone())?;
        self.with(|acc| {
            if !acc.can_merge(&theirs) {
                return Err(invalid("cannot merge evaluators with different configs"));
            }
            acc.merge(&theirs);
            Ok(())
        })?
    }

    /// The metrics so far: the dict of `redmotion evaluate --json` (per breakdown and mean).
    fn result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = self.with(|acc| WomdReport::from_accumulator(acc).to_json())?;
        json_to_py(py, &json)
    }

    /// The metrics so far in `motion_metrics`' output form.
    fn op_result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let out = self.with(|acc| metrics::op::outputs(acc))?;
        op_result(py, out)
    }

    /// Scenarios added so far.
    #[getter]
    fn scenarios(&self) -> PyResult<usize> {
        self.with(|acc| acc.scenarios)
    }

    /// Forgets everything added.
    fn reset(&self) -> PyResult<()> {
        self.with(|acc| *acc = WomdAccumulator::new(acc.config.clone()))
    }

    /// The state as bytes (config, counts, every match list).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = self.with(|acc| acc.to_bytes())?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// An evaluator from `to_bytes` output.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        Ok(Self {
            acc: Mutex::new(WomdAccumulator::from_bytes(data).py()?),
        })
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let py = slf.py();
        let bytes = slf.borrow().to_bytes(py)?;
        Ok((slf.get_type().getattr("from_bytes")?, (bytes,)))
    }

    fn __repr__(&self) -> PyResult<String> {
        self.with(|acc| {
            format!(
                "Evaluator(scenarios={}, objects={})",
                acc.scenarios,
                acc.objects_by_type.values().sum::<usize>()
            )
        })
    }
}

/// One scenario's predictions from numpy: `object_ids` [N], `trajectories` [N, K, T, 2],
/// `scores` [N, K].
pub fn scenario_prediction(
    scenario_id: &str,
    object_ids: &Bound<'_, PyAny>,
    trajectories: &Bound<'_, PyAny>,
    scores: &Bound<'_, PyAny>,
) -> PyResult<ScenarioPrediction> {
    let ids: Input<i64> = input(object_ids, "object_ids", Some(1))?;
    let traj: Input<f32> = input(trajectories, "trajectories", Some(4))?;
    let scores: Input<f32> = input(scores, "scores", Some(2))?;
    let n = ids.shape[0];
    let (k, t) = (traj.shape[1], traj.shape[2]);
    if traj.shape[0] != n || traj.shape[3] != 2 {
        return Err(invalid(format!(
            "scenario {scenario_id}: trajectories has shape {:?}, expected [{n}, K, T, 2]",
            traj.shape
        )));
    }
    if scores.shape != [n, k] {
        return Err(invalid(format!(
            "scenario {scenario_id}: scores has shape {:?}, expected [{n}, {k}]",
            scores.shape
        )));
    }
    let groups = (0..n)
        .map(|i| {
            let id = i32::try_from(ids.data[i]).map_err(|_| {
                invalid(format!(
                    "scenario {scenario_id}: object id {} does not fit int32",
                    ids.data[i]
                ))
            })?;
            Ok(PredictionGroup::single(
                id,
                (0..k).map(|m| {
                    let base = (i * k + m) * t * 2;
                    let xy = &traj.data[base..base + t * 2];
                    (
                        scores.data[i * k + m],
                        xy.iter().step_by(2).copied().collect(),
                        xy.iter().skip(1).step_by(2).copied().collect(),
                    )
                }),
            ))
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok(ScenarioPrediction {
        scenario_id: scenario_id.to_string(),
        groups,
    })
}
