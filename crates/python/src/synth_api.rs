//! `redmotion.synth`: the synthetic world (intersections with signals or stop signs,
//! crosswalks, IDM traffic, pedestrians, sensor gaps), so that everything runs without a
//! download.

use std::path::PathBuf;

use pyo3::prelude::*;
use rayon::prelude::*;
use synth::{OutputFormat, SynthConfig};

use crate::errors::invalid;
use crate::scenario::PyScenario;

fn format_arg(format: &str) -> PyResult<OutputFormat> {
    match format {
        "womd" => Ok(OutputFormat::Womd),
        "av2" => Ok(OutputFormat::Av2),
        other => Err(invalid(format!(
            "format {other:?}: expected \"womd\" or \"av2\""
        ))),
    }
}

/// Scenarios `start .. start + count` of the synthetic dataset with `seed`, in memory, as
/// `redmotion synth` writes them (`format` "womd": 91 steps; "av2": 110 steps with the AV2
/// facts). Deterministic per (seed, index); generated on all cores.
#[pyfunction]
#[pyo3(signature = (count, seed = 0, format = "womd", start = 0))]
pub fn synth_generate(
    py: Python<'_>,
    count: usize,
    seed: u64,
    format: &str,
    start: u64,
) -> PyResult<Vec<PyScenario>> {
    let format = format_arg(format)?;
    let config = SynthConfig::default();
    let scenes = py
        .detach(|| {
            (start..start + count as u64)
                .into_par_iter()
                .map(|i| synth::dataset_scenario(&config, seed, i, format))
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| invalid(e.to_string()))?;
    Ok(scenes.into_iter().map(PyScenario::new).collect())
}

/// Writes a synthetic dataset under `out_dir` (WOMD shards of `shard_size` scenes, or AV2
/// folders), as `redmotion synth`; returns the files written.
#[pyfunction]
#[pyo3(signature = (out_dir, count, seed = 0, format = "womd", shard_size = 100))]
pub fn synth_write(
    py: Python<'_>,
    out_dir: PathBuf,
    count: usize,
    seed: u64,
    format: &str,
    shard_size: usize,
) -> PyResult<Vec<PathBuf>> {
    let format = format_arg(format)?;
    let config = SynthConfig::default();
    let summary = py
        .detach(|| synth::write_dataset(&config, &out_dir, count, seed, format, shard_size, |_| {}))
        .map_err(|e| invalid(e.to_string()))?;
    Ok(summary.files)
}
