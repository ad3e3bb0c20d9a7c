//! `redmotion.submission`: WOMD challenge submissions (`.binproto`, `.tar.gz`) and AV2
//! submission parquets from numpy predictions, reading them back, and the validator.

use std::path::PathBuf;

use metrics::submission::av2_parquet::{
    Av2SubmissionRow, read_av2_submission, write_av2_submission,
};
use metrics::submission::proto::SubmissionType;
use metrics::submission::womd_file::{
    SubmissionHeader, build_submission, predictions_from_submission, read_submission,
    write_binproto, write_tar_gz,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{Input, array, input};
use crate::errors::{PyResultExt, invalid};
use crate::metrics_api::{config_arg, scenario_prediction};
use crate::reading::paths_arg;

fn item<'py>(d: &Bound<'py, PyAny>, key: &str, what: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)
        .map_err(|_| invalid(format!("{what}: missing key {key:?}")))
}

/// Writes a WOMD `MotionChallengeSubmission`.
///
/// `predictions`: an iterable of dicts, one per scenario, with `scenario_id` (str),
/// `object_ids` [N] (track ids), `trajectories` [N, K, 16, 2] (world x, y at 2 Hz, steps
/// 15, 20, ..., 90 of the 10 Hz grid) and `scores` [N, K]. The path decides the form: `.tar.gz`
/// is the upload archive (one shard `motion_submission.binproto-00000-of-00001`), anything
/// else one serialized message. The header fields are those of the proto; the server needs
/// `account_name`, `unique_method_name`, `authors`, `affiliation` and `num_model_parameters`
/// (e.g. "6379K"). Returns the number of scenarios written.
#[pyfunction]
#[pyo3(signature = (path, predictions, *, account_name = String::new(), unique_method_name = String::new(),
    authors = Vec::new(), affiliation = String::new(), description = String::new(),
    method_link = String::new(), uses_lidar_data = false, uses_camera_data = false,
    uses_public_model_pretraining = false, public_model_names = Vec::new(),
    num_model_parameters = String::new(), submission_type = "motion_prediction", shards = 1))]
#[allow(clippy::too_many_arguments)]
pub fn write_womd_submission(
    py: Python<'_>,
    path: PathBuf,
    predictions: &Bound<'_, PyAny>,
    account_name: String,
    unique_method_name: String,
    authors: Vec<String>,
    affiliation: String,
    description: String,
    method_link: String,
    uses_lidar_data: bool,
    uses_camera_data: bool,
    uses_public_model_pretraining: bool,
    public_model_names: Vec<String>,
    num_model_parameters: String,
    submission_type: &str,
    shards: usize,
) -> PyResult<usize> {
    let submission_type = match submission_type {
        "motion_prediction" => SubmissionType::MotionPrediction,
        "interaction_prediction" => SubmissionType::InteractionPrediction,
        other => {
            return Err(invalid(format!(
                "submission_type {other:?}: expected \"motion_prediction\" or \"interaction_prediction\""
            )));
        }
    };
    let header = SubmissionHeader {
        submission_type,
        account_name,
        unique_method_name,
        authors,
        affiliation,
        description,
        method_link,
        uses_lidar_data,
        uses_camera_data,
        uses_public_model_pretraining,
        public_model_names,
        num_model_parameters,
    };
    let mut scenarios = Vec::new();
    for (i, p) in predictions.try_iter()?.enumerate() {
        let p = p?;
        let what = format!("predictions[{i}]");
        let id: String = item(&p, "scenario_id", &what)?.extract()?;
        scenarios.push(scenario_prediction(
            &id,
            &item(&p, "object_ids", &what)?,
            &item(&p, "trajectories", &what)?,
            &item(&p, "scores", &what)?,
        )?);
    }
    let n = scenarios.len();
    let tar = path.to_string_lossy().ends_with(".tar.gz");
    py.detach(|| {
        if tar {
            write_tar_gz(
                &path,
                &header,
                &scenarios,
                "motion_submission.binproto",
                shards,
            )
        } else {
            write_binproto(&path, &build_submission(&header, &scenarios))
        }
    })
    .py()?;
    Ok(n)
}

/// Reads a WOMD submission (`.binproto`/`.bin`/`.tar.gz`): `(header, predictions)` with the
/// header fields as a dict and one dict per scenario as `write_womd_submission` takes them
/// (single-object predictions; trajectories [N, K, T, 2], scores [N, K]).
#[pyfunction]
pub fn read_womd_submission<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<(Bound<'py, PyDict>, Vec<Bound<'py, PyDict>>)> {
    let (loaded, predictions) = py
        .detach(|| {
            let loaded = read_submission(&path)?;
            let p = predictions_from_submission(&loaded.submission)?;
            Ok::<_, metrics::MetricsError>((loaded, p))
        })
        .py()?;
    let h = SubmissionHeader::from_submission(&loaded.submission);
    let header = PyDict::new(py);
    header.set_item(
        "submission_type",
        match h.submission_type {
            SubmissionType::MotionPrediction => "motion_prediction",
            SubmissionType::InteractionPrediction => "interaction_prediction",
            SubmissionType::Unknown => "unknown",
        },
    )?;
    header.set_item("account_name", h.account_name)?;
    header.set_item("unique_method_name", h.unique_method_name)?;
    header.set_item("authors", h.authors)?;
    header.set_item("affiliation", h.affiliation)?;
    header.set_item("description", h.description)?;
    header.set_item("method_link", h.method_link)?;
    header.set_item("uses_lidar_data", h.uses_lidar_data)?;
    header.set_item("uses_camera_data", h.uses_camera_data)?;
    header.set_item(
        "uses_public_model_pretraining",
        h.uses_public_model_pretraining,
    )?;
    header.set_item("public_model_names", h.public_model_names)?;
    header.set_item("num_model_parameters", h.num_model_parameters)?;
    let mut out = Vec::with_capacity(predictions.len());
    for p in predictions {
        let n = p.groups.len();
        let k = p.groups.iter().map(|g| g.modes.len()).max().unwrap_or(0);
        let t = p
            .groups
            .iter()
            .flat_map(|g| g.modes.iter())
            .flat_map(|m| m.agents.iter())
            .map(|a| a.center_x.len())
            .max()
            .unwrap_or(0);
        let mut ids = Vec::with_capacity(n);
        let mut traj = vec![f32::NAN; n * k * t * 2];
        let mut scores = vec![f32::NAN; n * k];
        for (i, g) in p.groups.iter().enumerate() {
            if g.modes.first().is_some_and(|m| m.agents.len() != 1) {
                return Err(invalid(format!(
                    "{}: scenario {}: a joint (interaction) prediction; only single-object \
                     predictions are read as arrays",
                    path.display(),
                    p.scenario_id
                )));
            }
            ids.push(g.object_ids().first().copied().unwrap_or(-1) as i64);
            for (m, mode) in g.modes.iter().enumerate() {
                scores[i * k + m] = mode.confidence;
                let a = &mode.agents[0];
                for (s, (&x, &y)) in a.center_x.iter().zip(&a.center_y).enumerate() {
                    let base = ((i * k + m) * t + s) * 2;
                    traj[base] = x;
                    traj[base + 1] = y;
                }
            }
        }
        let d = PyDict::new(py);
        d.set_item("scenario_id", &p.scenario_id)?;
        d.set_item("object_ids", array(py, ids, &[n])?)?;
        d.set_item("trajectories", array(py, traj, &[n, k, t, 2])?)?;
        d.set_item("scores", array(py, scores, &[n, k])?)?;
        out.push(d);
    }
    Ok((header, out))
}

/// Every problem of a WOMD submission against the ground truth, as `redmotion
/// validate-submission` reports them: a dict with `valid` (no errors), `problems` (dicts with
/// `severity`, `scenario_id`, `object_id`, `header` and `message`), `scenarios_in_submission`,
/// `objects_in_submission` and `text` (the CLI's report).
#[pyfunction]
#[pyo3(signature = (scenarios, submission, config = None))]
pub fn validate<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    submission: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let paths = paths_arg(scenarios)?;
    let config = config_arg(config)?;
    let report = py
        .detach(|| metrics::validate_submission(&paths, &submission, &config))
        .py()?;
    let d = PyDict::new(py);
    d.set_item("valid", report.is_valid())?;
    let problems = report
        .problems
        .iter()
        .map(|p| {
            let e = PyDict::new(py);
            e.set_item(
                "severity",
                match p.severity {
                    metrics::Severity::Error => "error",
                    metrics::Severity::Warning => "warning",
                },
            )?;
            e.set_item("scenario_id", p.scenario_id.clone())?;
            e.set_item("object_id", p.object_id)?;
            e.set_item("header", p.kind.is_header())?;
            e.set_item("message", p.to_string())?;
            Ok(e)
        })
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("problems", problems)?;
    d.set_item("scenarios_in_submission", report.scenarios_in_submission)?;
    d.set_item("objects_in_submission", report.objects_in_submission)?;
    d.set_item("text", report.to_text())?;
    Ok(d)
}

/// Writes an AV2 motion-forecasting submission parquet.
///
/// `predictions`: an iterable of dicts with `scenario_id`, `track_ids` (list of str, the focal
/// tracks), `trajectories` [N, K, 60, 2] and `probabilities` [N, K]. Returns the rows written.
#[pyfunction]
pub fn write_av2_submission_file(
    py: Python<'_>,
    path: PathBuf,
    predictions: &Bound<'_, PyAny>,
) -> PyResult<usize> {
    let mut rows = Vec::new();
    for (i, p) in predictions.try_iter()?.enumerate() {
        let p = p?;
        let what = format!("predictions[{i}]");
        let scenario_id: String = item(&p, "scenario_id", &what)?.extract()?;
        let track_ids: Vec<String> = item(&p, "track_ids", &what)?.extract()?;
        let traj: Input<f64> = input(&item(&p, "trajectories", &what)?, "trajectories", Some(4))?;
        let prob: Input<f64> = input(&item(&p, "probabilities", &what)?, "probabilities", Some(2))?;
        let n = track_ids.len();
        let (k, t) = (traj.shape[1], traj.shape[2]);
        if traj.shape[0] != n || traj.shape[3] != 2 || prob.shape != [n, k] {
            return Err(invalid(format!(
                "{what} (scenario {scenario_id}): trajectories {:?} and probabilities {:?} do not \
                 fit {n} tracks (expected [{n}, K, T, 2] and [{n}, K])",
                traj.shape, prob.shape
            )));
        }
        for (j, track) in track_ids.iter().enumerate() {
            for m in 0..k {
                let base = (j * k + m) * t * 2;
                let xy = &traj.data[base..base + t * 2];
                rows.push(Av2SubmissionRow {
                    scenario_id: scenario_id.clone(),
                    track_id: track.clone(),
                    probability: prob.data[j * k + m],
                    predicted_trajectory_x: xy.iter().step_by(2).copied().collect(),
                    predicted_trajectory_y: xy.iter().skip(1).step_by(2).copied().collect(),
                });
            }
        }
    }
    let n = rows.len();
    py.detach(|| write_av2_submission(&path, &rows)).py()?;
    Ok(n)
}

/// Reads an AV2 submission parquet: a list of row dicts (`scenario_id`, `track_id`,
/// `probability`, `trajectory` [T, 2]).
#[pyfunction]
pub fn read_av2_submission_file<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let rows = py.detach(|| read_av2_submission(&path)).py()?;
    rows.into_iter()
        .map(|r| {
            let d = PyDict::new(py);
            d.set_item("scenario_id", r.scenario_id)?;
            d.set_item("track_id", r.track_id)?;
            d.set_item("probability", r.probability)?;
            let t = r.predicted_trajectory_x.len();
            let xy: Vec<f64> = r
                .predicted_trajectory_x
                .iter()
                .zip(&r.predicted_trajectory_y)
                .flat_map(|(&x, &y)| [x, y])
                .collect();
            d.set_item("trajectory", array(py, xy, &[t, 2])?)?;
            Ok(d)
        })
        .collect()
}
