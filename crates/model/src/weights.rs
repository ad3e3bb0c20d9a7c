//! Weight import/export by the reference (PyTorch `state_dict`) key names.
//!
//! Every block lists its parameters once, in its [`Named::visit`] implementation, with the
//! exact reference key suffix. That single listing is *the* mapping table: loading, saving and
//! key enumeration all walk it. Linear weights are kept transposed (`[in, out]`) on the burn
//! side and in PyTorch order (`[out, in]`) in files.

use std::collections::BTreeSet;

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};

use crate::error::{Result, WeightMismatch};
use crate::store::{HostData, HostTensor, TensorMap};

/// How a parameter is stored in the checkpoint relative to burn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Layout {
    /// Same shape on both sides.
    Plain,
    /// A 2-D weight that is `[out, in]` in the file and `[in, out]` in burn.
    Transposed,
}

/// Walks the parameters and buffers of a block.
pub(crate) trait ParamVisitor {
    /// A trainable float parameter.
    fn param<const D: usize>(&mut self, key: &str, p: &mut Param<Tensor<D>>, layout: Layout);
    /// A non-trainable float buffer kept on the host (BatchNorm statistics, RoPE tables).
    fn buffer(&mut self, key: &str, shape: &[usize], values: &mut Vec<f32>);
    /// A non-trainable integer scalar buffer (`num_batches_tracked`).
    fn int_scalar(&mut self, key: &str, value: &mut i64);
}

/// A block whose parameters carry reference names.
pub(crate) trait Named {
    /// Visit every parameter, with `prefix` (already ending in `.` or empty) prepended.
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V);
}

/// `prefix + name`, with a `.` between when the prefix is not empty.
pub(crate) fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

fn transpose2(values: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut out = vec![0.0; values.len()];
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = values[r * cols + c];
        }
    }
    out
}

/// Loads parameters from a [`TensorMap`], recording every problem.
pub(crate) struct Loader<'a> {
    map: &'a TensorMap,
    device: Device,
    used: BTreeSet<String>,
    pub(crate) problems: WeightMismatch,
}

impl<'a> Loader<'a> {
    pub(crate) fn new(map: &'a TensorMap, device: &Device) -> Self {
        Self {
            map,
            device: device.clone(),
            used: BTreeSet::new(),
            problems: WeightMismatch::default(),
        }
    }

    /// Finish: keys never visited are "unexpected"; any problem is an error.
    pub(crate) fn finish(mut self) -> Result<()> {
        for k in self.map.tensors.keys() {
            if !self.used.contains(k) {
                self.problems.unexpected.push(k.clone());
            }
        }
        if self.problems.is_empty() {
            Ok(())
        } else {
            Err(self.problems.into())
        }
    }

    fn fetch(&mut self, key: &str, want: &[usize]) -> Option<&'a HostTensor> {
        let map: &'a TensorMap = self.map;
        match map.get(key) {
            None => {
                self.problems.missing.push(key.to_string());
                None
            }
            Some(t) => {
                self.used.insert(key.to_string());
                // A 0-d buffer may be stored as shape [] or [1].
                let same = t.shape == want || (want.is_empty() && t.numel() == 1);
                if !same {
                    self.problems.mis_shaped.push((
                        key.to_string(),
                        want.to_vec(),
                        t.shape.clone(),
                    ));
                    None
                } else {
                    Some(t)
                }
            }
        }
    }
}

impl ParamVisitor for Loader<'_> {
    fn param<const D: usize>(&mut self, key: &str, p: &mut Param<Tensor<D>>, layout: Layout) {
        let dims = p.lazy_shape().dims::<D>();
        let file_shape: Vec<usize> = match layout {
            Layout::Plain => dims.to_vec(),
            Layout::Transposed => dims.iter().rev().copied().collect(),
        };
        let Some(t) = self.fetch(key, &file_shape) else {
            return;
        };
        let mut values = t.to_f32();
        if layout == Layout::Transposed && D == 2 {
            values = transpose2(&values, file_shape[0], file_shape[1]);
        }
        let tensor = Tensor::<D>::from_data(TensorData::new(values, dims), &self.device);
        *p = Param::from_tensor(tensor);
    }

    fn buffer(&mut self, key: &str, shape: &[usize], values: &mut Vec<f32>) {
        if let Some(t) = self.fetch(key, shape) {
            *values = t.to_f32();
        }
    }

    fn int_scalar(&mut self, key: &str, value: &mut i64) {
        if let Some(t) = self.fetch(key, &[]) {
            *value = t.to_i64().first().copied().unwrap_or(0);
        }
    }
}

/// Collects parameters into a [`TensorMap`] under the reference names.
pub(crate) struct Exporter {
    pub(crate) map: TensorMap,
}

impl ParamVisitor for Exporter {
    fn param<const D: usize>(&mut self, key: &str, p: &mut Param<Tensor<D>>, layout: Layout) {
        let t = p.val();
        let dims = t.dims();
        let values: Vec<f32> = crate::to_vec(t);
        let (shape, values) = match layout {
            Layout::Transposed if D == 2 => (
                vec![dims[1], dims[0]],
                transpose2(&values, dims[0], dims[1]),
            ),
            _ => (dims.to_vec(), values),
        };
        self.map.insert(key, HostTensor::f32(shape, values));
    }

    fn buffer(&mut self, key: &str, shape: &[usize], values: &mut Vec<f32>) {
        self.map
            .insert(key, HostTensor::f32(shape.to_vec(), values.clone()));
    }

    fn int_scalar(&mut self, key: &str, value: &mut i64) {
        self.map.insert(
            key,
            HostTensor {
                shape: vec![],
                data: HostData::I64(vec![*value]),
            },
        );
    }
}

/// Lists `(key, file shape)` of every parameter and buffer.
pub(crate) struct KeyLister {
    pub(crate) keys: Vec<(String, Vec<usize>)>,
}

impl ParamVisitor for KeyLister {
    fn param<const D: usize>(&mut self, key: &str, p: &mut Param<Tensor<D>>, layout: Layout) {
        let dims = p.lazy_shape().dims::<D>();
        let shape = match layout {
            Layout::Plain => dims.to_vec(),
            Layout::Transposed => dims.iter().rev().copied().collect(),
        };
        self.keys.push((key.to_string(), shape));
    }
    fn buffer(&mut self, key: &str, shape: &[usize], _values: &mut Vec<f32>) {
        self.keys.push((key.to_string(), shape.to_vec()));
    }
    fn int_scalar(&mut self, key: &str, _value: &mut i64) {
        self.keys.push((key.to_string(), vec![]));
    }
}

/// Load `map` into `block`; every missing/unexpected/mis-shaped key is reported at once.
pub(crate) fn load_into<N: Named>(block: &mut N, map: &TensorMap, device: &Device) -> Result<()> {
    let mut loader = Loader::new(map, device);
    block.visit_named("", &mut loader);
    loader.finish()
}

/// Export `block` under its reference names.
pub(crate) fn export<N: Named>(block: &mut N) -> TensorMap {
    let mut ex = Exporter {
        map: TensorMap::new(),
    };
    block.visit_named("", &mut ex);
    ex.map
}

/// `(key, shape)` of every tensor `block` reads and writes.
pub(crate) fn list_keys<N: Named>(block: &mut N) -> Vec<(String, Vec<usize>)> {
    let mut l = KeyLister { keys: Vec::new() };
    block.visit_named("", &mut l);
    l.keys
}

/// Collects the gradients of every parameter under the reference names (file layout).
pub(crate) struct GradExporter<'g> {
    pub(crate) grads: &'g burn::tensor::Gradients,
    pub(crate) map: TensorMap,
}

impl ParamVisitor for GradExporter<'_> {
    fn param<const D: usize>(&mut self, key: &str, p: &mut Param<Tensor<D>>, layout: Layout) {
        let Some(g) = p.val().grad(self.grads) else {
            return;
        };
        let dims = g.dims();
        let values: Vec<f32> = crate::to_vec(g);
        let (shape, values) = match layout {
            Layout::Transposed if D == 2 => (
                vec![dims[1], dims[0]],
                transpose2(&values, dims[0], dims[1]),
            ),
            _ => (dims.to_vec(), values),
        };
        self.map.insert(key, HostTensor::f32(shape, values));
    }
    fn buffer(&mut self, _key: &str, _shape: &[usize], _values: &mut Vec<f32>) {}
    fn int_scalar(&mut self, _key: &str, _value: &mut i64) {}
}

/// Gradients of `block`'s parameters (those that received one) under the reference names.
pub(crate) fn export_grads<N: Named>(block: &mut N, grads: &burn::tensor::Gradients) -> TensorMap {
    let mut ex = GradExporter {
        grads,
        map: TensorMap::new(),
    };
    block.visit_named("", &mut ex);
    ex.map
}

/// The weight I/O methods both networks share (written once): `from_tensors`, `load`,
/// `to_tensors`, `save`, `keys`, `grads`, as inherent methods of `$model` built by
/// `$model::new(&$config, device)`.
macro_rules! impl_weight_io {
    ($model:ident, $config:ident) => {
        impl $model {
            /// Build the model and load weights from a [`TensorMap`] with the reference key
            /// names (missing, unexpected or mis-shaped keys are an error listing them).
            pub fn from_tensors(
                config: &$config,
                map: &$crate::store::TensorMap,
                device: &burn::tensor::Device,
            ) -> $crate::error::Result<Self> {
                let mut m = Self::new(config, device)?;
                $crate::weights::load_into(&mut m, map, device)?;
                Ok(m)
            }

            /// Load weights from a safetensors or Lightning `.ckpt` file.
            pub fn load(
                config: &$config,
                path: impl AsRef<std::path::Path>,
                device: &burn::tensor::Device,
            ) -> $crate::error::Result<Self> {
                Self::from_tensors(
                    config,
                    &$crate::store::TensorMap::read_weights(path)?,
                    device,
                )
            }

            /// All weights under the reference key names.
            pub fn to_tensors(&self) -> $crate::store::TensorMap {
                $crate::weights::export(&mut self.clone())
            }

            /// Save as safetensors under the reference key names (PyTorch-loadable).
            pub fn save(&self, path: impl AsRef<std::path::Path>) -> $crate::error::Result<()> {
                self.to_tensors().write_safetensors(path)
            }

            /// `(key, shape)` of every tensor in this model's state dict.
            pub fn keys(&self) -> Vec<(String, Vec<usize>)> {
                $crate::weights::list_keys(&mut self.clone())
            }

            /// Gradients of every parameter that received one, under the reference key names.
            pub fn grads(&self, grads: &burn::tensor::Gradients) -> $crate::store::TensorMap {
                $crate::weights::export_grads(&mut self.clone(), grads)
            }
        }
    };
}
pub(crate) use impl_weight_io;
