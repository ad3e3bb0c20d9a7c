//! Python bindings of the redmotion crates (`import redmotion`): conversions between numpy /
//! Python objects and the Rust types, nothing else. Every number comes from the same library
//! code as the CLI. Built by maturin from `python/pyproject.toml`; the Python package
//! (`python/redmotion`) arranges these functions into `womd`, `av2`, `metrics`, `submission`,
//! `features` and `data`.

mod arrays;
mod errors;
mod features_api;
mod metrics_api;
mod reading;
mod scenario;
mod submission_api;
mod synth_api;
mod writing;

use pyo3::prelude::*;

/// mimalloc for the Rust side of the module (Python's own objects keep Python's allocator): the
/// scene decoders allocate many small vectors on several threads at once.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[pymodule]
fn _redmotion(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("RedmotionError", py.get_type::<errors::RedmotionError>())?;
    m.add(
        "InvalidSubmissionError",
        py.get_type::<errors::InvalidSubmissionError>(),
    )?;
    m.add("STATE_FIELDS", scenario::STATE_FIELDS.to_vec())?;
    m.add(
        "MAP_FEATURE_TYPES",
        scenario::MAP_FEATURE_TYPES
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>(),
    )?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<scenario::PyTrack>()?;
    m.add_class::<scenario::PyMapFeature>()?;
    m.add_class::<scenario::PyExample>()?;
    m.add_function(wrap_pyfunction!(scenario::_scenario_from_state, m)?)?;
    m.add_class::<reading::ScenarioIterator>()?;
    m.add_class::<reading::ExampleIterator>()?;
    m.add_function(wrap_pyfunction!(reading::read_womd, m)?)?;
    m.add_function(wrap_pyfunction!(reading::read_examples, m)?)?;
    m.add_function(wrap_pyfunction!(reading::read_av2, m)?)?;
    m.add_function(wrap_pyfunction!(reading::list_shards, m)?)?;
    m.add_function(wrap_pyfunction!(reading::list_av2_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(writing::write_womd, m)?)?;
    m.add_function(wrap_pyfunction!(writing::write_examples, m)?)?;
    m.add_function(wrap_pyfunction!(writing::write_av2, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::motion_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::breakdown_names, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::serialize_config, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_api::evaluate, m)?)?;
    m.add_class::<metrics_api::Evaluator>()?;
    m.add_function(wrap_pyfunction!(submission_api::write_womd_submission, m)?)?;
    m.add_function(wrap_pyfunction!(submission_api::read_womd_submission, m)?)?;
    m.add_function(wrap_pyfunction!(
        submission_api::write_av2_submission_file,
        m
    )?)?;
    m.add_function(wrap_pyfunction!(
        submission_api::read_av2_submission_file,
        m
    )?)?;
    m.add_function(wrap_pyfunction!(submission_api::validate, m)?)?;
    m.add_function(wrap_pyfunction!(features_api::variant_a, m)?)?;
    m.add_function(wrap_pyfunction!(features_api::variant_b, m)?)?;
    m.add_function(wrap_pyfunction!(synth_api::synth_generate, m)?)?;
    m.add_function(wrap_pyfunction!(synth_api::synth_write, m)?)?;
    Ok(())
}
