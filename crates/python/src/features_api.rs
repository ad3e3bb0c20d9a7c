//! `redmotion.features`: the model inputs of both RedMotion variants as dicts of numpy arrays,
//! under the names of the reference fixtures (the tensors `redmotion features` writes).

use features::a::example::ExampleArrays;
use features::a::sample::{AOptions, a_samples};
use features::b::pack::{PackOptions, pack_scenario};
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::tensor::{ArrayData, TensorFile};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::array;
use crate::errors::PyResultExt;
use crate::scenario::PyScenario;

fn tensors<'py>(py: Python<'py>, f: TensorFile) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, a) in f.tensors {
        let shape = a.shape;
        let value = match a.data {
            ArrayData::F16(v) => array(py, v, &shape)?,
            ArrayData::F32(v) => array(py, v, &shape)?,
            ArrayData::I32(v) => array(py, v, &shape)?,
            ArrayData::I64(v) => array(py, v, &shape)?,
            ArrayData::Bool(v) => array(py, v, &shape)?,
        };
        d.set_item(name, value)?;
    }
    Ok(d)
}

/// Variant A (mlp-dec) inputs of every target of a scene: `{object_id: {name: array}}` with
/// the tensors of `redmotion features --variant a` (`agent_obj<id>.safetensors`). A scene read
/// with `read_examples(...).to_scenario()` uses the stored tf.Example arrays, as the reference
/// does. `augment_seed` adds the Road Barlow Twins view B, drawn per (seed, scenario, sample).
#[pyfunction]
#[pyo3(signature = (scenario, augment_seed = None))]
pub fn variant_a<'py>(
    py: Python<'py>,
    scenario: PyRef<'_, PyScenario>,
    augment_seed: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (s, ex) = (scenario.inner.clone(), scenario.example.clone());
    let options = AOptions {
        augment_seed,
        ..Default::default()
    };
    let files = py
        .detach(|| -> features::Result<Vec<(i64, TensorFile)>> {
            let arrays = match &ex {
                Some(e) => ExampleArrays::from_example(e)?,
                None => ExampleArrays::from_scenario(&s)?,
            };
            Ok(a_samples(&arrays, &options)?
                .iter()
                .map(|x| {
                    (
                        x.stage1.object_id as i64,
                        x.to_tensor_file(options.tokens.max_len),
                    )
                })
                .collect())
        })
        .py()?;
    let d = PyDict::new(py);
    for (id, f) in files {
        d.set_item(id, tensors(py, f)?)?;
    }
    Ok(d)
}

/// Variant B (tra-dec) inputs of a scene: `{"packed": {...}, "inputs": {...}}`, the tensors of
/// `redmotion features --variant b` (`<id>.packed.safetensors`: the HPTR scene packing;
/// `<id>.inputs.safetensors`: 8 targets, 48 others, 128 polylines, 24 lights per step, also
/// under the network's argument names).
#[pyfunction]
pub fn variant_b<'py>(
    py: Python<'py>,
    scenario: PyRef<'_, PyScenario>,
) -> PyResult<Bound<'py, PyDict>> {
    let s = scenario.inner.clone();
    let (packed, inputs) = py
        .detach(|| -> features::Result<(TensorFile, TensorFile)> {
            let packed = pack_scenario(&s, &PackOptions::default())?;
            let inputs = preprocess(&packed, &PreprocessOptions::default());
            Ok((packed.to_tensor_file(), inputs.scene_file(0)))
        })
        .py()?;
    let d = PyDict::new(py);
    d.set_item("packed", tensors(py, packed)?)?;
    d.set_item("inputs", tensors(py, inputs)?)?;
    Ok(d)
}
