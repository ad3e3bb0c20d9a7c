//! numpy conversions: owned Rust vectors become arrays without a copy; inputs of any numeric
//! dtype and layout are read through `numpy.asarray`-like casting.

use numpy::{AllowTypeChange, Element, PyArray, PyArrayLikeDyn, PyArrayMethods};
use pyo3::prelude::*;

use crate::errors::invalid;

/// `data` as an array of `shape` (row-major; the product of `shape` must equal `data.len()`).
pub fn array<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let flat = PyArray::from_vec(py, data);
    if shape.len() == 1 {
        return Ok(flat.into_any());
    }
    Ok(flat.reshape(shape.to_vec())?.into_any())
}

/// An input array, cast to `T`, as a flat row-major vector with its shape.
pub struct Input<T> {
    pub data: Vec<T>,
    pub shape: Vec<usize>,
}

/// Reads `obj` (any array-like) as `T`, with `name` in errors; `ndim` is checked when given.
pub fn input<'py, T>(obj: &Bound<'py, PyAny>, name: &str, ndim: Option<usize>) -> PyResult<Input<T>>
where
    T: Element + Copy + 'py + for<'a> FromPyObject<'a, 'py>,
{
    let arr: PyArrayLikeDyn<'py, T, AllowTypeChange> = obj.extract().map_err(|e| {
        invalid(format!(
            "{name}: not an array of {}: {e}",
            std::any::type_name::<T>()
        ))
    })?;
    let view = arr.as_array();
    let shape = view.shape().to_vec();
    if let Some(n) = ndim
        && shape.len() != n
    {
        return Err(invalid(format!(
            "{name}: {} dimensions (shape {shape:?}), expected {n}",
            shape.len()
        )));
    }
    let data = match view.as_slice() {
        Some(s) => s.to_vec(),
        None => view.iter().copied().collect(),
    };
    Ok(Input { data, shape })
}
