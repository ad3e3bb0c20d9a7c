//! Writers: WOMD `Scenario` and `tf.Example` TFRecords, AV2 scenario folders.

use std::path::PathBuf;

use pyo3::prelude::*;

use crate::errors::PyResultExt;
use crate::scenario::{PyExample, PyScenario};

/// Writes `scenarios` (an iterable of `Scenario`) as one WOMD `Scenario` TFRecord file (each
/// validated first; parent folders are created). Returns the number of records written.
#[pyfunction]
pub fn write_womd(
    py: Python<'_>,
    path: PathBuf,
    scenarios: Vec<PyRef<'_, PyScenario>>,
) -> PyResult<usize> {
    let scenes: Vec<_> = scenarios.iter().map(|s| s.inner.clone()).collect();
    py.detach(|| {
        let mut w = scene::womd::ScenarioWriter::create(&path)?;
        for s in &scenes {
            w.write(s)?;
        }
        let n = w.records();
        w.finish().map(|_| n)
    })
    .py()
}

/// Writes `examples` (an iterable of `Example`) as one WOMD v1.0 `tf.Example` TFRecord file.
/// Returns the number of records written.
#[pyfunction]
pub fn write_examples(
    py: Python<'_>,
    path: PathBuf,
    examples: Vec<PyRef<'_, PyExample>>,
) -> PyResult<usize> {
    let scenes: Vec<_> = examples.iter().map(|e| (*e.inner).clone()).collect();
    let n = scenes.len();
    py.detach(|| scene::womd::tf_example::write_examples(&path, &scenes))
        .py()?;
    Ok(n)
}

/// Writes one scenario as an AV2 scenario folder under `out_dir`
/// (`<out_dir>/<id>/scenario_<id>.parquet` and `log_map_archive_<id>.json`); returns the
/// folder.
#[pyfunction]
pub fn write_av2(
    py: Python<'_>,
    out_dir: PathBuf,
    scenario: PyRef<'_, PyScenario>,
) -> PyResult<PathBuf> {
    let s = scenario.inner.clone();
    py.detach(|| av2::write_scenario_dir(&out_dir, &s)).py()
}
