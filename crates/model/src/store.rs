//! Host-side named tensors: reading and writing safetensors and Lightning `.ckpt` files.
//!
//! Everything that crosses a file boundary (weights, model inputs, outputs) goes through
//! [`TensorMap`], a plain `name -> (shape, values)` map with no ML dependency in its data.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};

use crate::error::{ModelError, Result};

/// Values of a host tensor. Floating types are widened to `f32`, integer types to `i64`,
/// booleans stay booleans.
#[derive(Debug, Clone, PartialEq)]
pub enum HostData {
    /// f32 / f16 / bf16 / f64 values.
    F32(Vec<f32>),
    /// Any integer type.
    I64(Vec<i64>),
    /// Booleans.
    Bool(Vec<bool>),
}

/// One named tensor on the host, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct HostTensor {
    /// Extents, outermost first; empty for a scalar.
    pub shape: Vec<usize>,
    /// Values.
    pub data: HostData,
}

impl HostTensor {
    /// A float tensor.
    pub fn f32(shape: Vec<usize>, values: Vec<f32>) -> Self {
        Self {
            shape,
            data: HostData::F32(values),
        }
    }
    /// An integer tensor.
    pub fn i64(shape: Vec<usize>, values: Vec<i64>) -> Self {
        Self {
            shape,
            data: HostData::I64(values),
        }
    }
    /// A boolean tensor.
    pub fn bool(shape: Vec<usize>, values: Vec<bool>) -> Self {
        Self {
            shape,
            data: HostData::Bool(values),
        }
    }
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
    /// Values as f32 (integers and booleans converted).
    pub fn to_f32(&self) -> Vec<f32> {
        match &self.data {
            HostData::F32(v) => v.clone(),
            HostData::I64(v) => v.iter().map(|&x| x as f32).collect(),
            HostData::Bool(v) => v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect(),
        }
    }
    /// Values as i64 (floats truncated, booleans 0/1).
    pub fn to_i64(&self) -> Vec<i64> {
        match &self.data {
            HostData::F32(v) => v.iter().map(|&x| x as i64).collect(),
            HostData::I64(v) => v.clone(),
            HostData::Bool(v) => v.iter().map(|&x| x as i64).collect(),
        }
    }
    /// Values as booleans (non-zero = true).
    pub fn to_bool(&self) -> Vec<bool> {
        match &self.data {
            HostData::F32(v) => v.iter().map(|&x| x != 0.0).collect(),
            HostData::I64(v) => v.iter().map(|&x| x != 0).collect(),
            HostData::Bool(v) => v.clone(),
        }
    }
}

/// Named host tensors, sorted by name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TensorMap {
    /// The tensors.
    pub tensors: BTreeMap<String, HostTensor>,
    /// Free-form file metadata (safetensors `__metadata__`).
    pub metadata: BTreeMap<String, String>,
}

fn bytes_to_f32(name: &str, dtype: Dtype, data: &[u8]) -> Result<HostData> {
    let v = match dtype {
        Dtype::F32 => HostData::F32(
            data.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        Dtype::F64 => HostData::F32(
            data.chunks_exact(8)
                .map(|c| {
                    let mut b = [0u8; 8];
                    b.copy_from_slice(c);
                    f64::from_le_bytes(b) as f32
                })
                .collect(),
        ),
        Dtype::F16 => HostData::F32(
            data.chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
        ),
        Dtype::BF16 => HostData::F32(
            data.chunks_exact(2)
                .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
        ),
        Dtype::I64 => HostData::I64(
            data.chunks_exact(8)
                .map(|c| {
                    let mut b = [0u8; 8];
                    b.copy_from_slice(c);
                    i64::from_le_bytes(b)
                })
                .collect(),
        ),
        Dtype::I32 => HostData::I64(
            data.chunks_exact(4)
                .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64)
                .collect(),
        ),
        Dtype::I16 => HostData::I64(
            data.chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]) as i64)
                .collect(),
        ),
        Dtype::I8 => HostData::I64(data.iter().map(|&b| b as i8 as i64).collect()),
        Dtype::U8 => HostData::I64(data.iter().map(|&b| b as i64).collect()),
        Dtype::BOOL => HostData::Bool(data.iter().map(|&b| b != 0).collect()),
        other => {
            return Err(ModelError::Dtype {
                name: name.to_string(),
                dtype: format!("{other:?}"),
            });
        }
    };
    Ok(v)
}

impl TensorMap {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// Insert a tensor.
    pub fn insert(&mut self, name: impl Into<String>, t: HostTensor) {
        self.tensors.insert(name.into(), t);
    }

    /// Look a tensor up.
    pub fn get(&self, name: &str) -> Option<&HostTensor> {
        self.tensors.get(name)
    }

    /// A tensor that must exist, with an expected shape (`None` entries are free).
    pub fn require(&self, name: &str, shape: &[Option<usize>]) -> Result<&HostTensor> {
        let t = self.get(name).ok_or_else(|| ModelError::Input {
            name: name.to_string(),
            message: "missing".into(),
        })?;
        let ok = t.shape.len() == shape.len()
            && t.shape
                .iter()
                .zip(shape)
                .all(|(&a, b)| b.is_none_or(|b| a == b));
        if !ok {
            return Err(ModelError::Input {
                name: name.to_string(),
                message: format!("shape {:?}, expected {:?}", t.shape, shape),
            });
        }
        Ok(t)
    }

    /// Read a safetensors file from memory.
    pub fn from_safetensors_bytes(bytes: &[u8], path: &Path) -> Result<Self> {
        let st_err = |e: safetensors::SafeTensorError| ModelError::Safetensors {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(st_err)?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(st_err)?;
        let mut out = TensorMap::new();
        if let Some(m) = meta.metadata() {
            for (k, v) in m {
                out.metadata.insert(k.clone(), v.clone());
            }
        }
        for (name, view) in st.iter() {
            let data = bytes_to_f32(name, view.dtype(), view.data())?;
            out.insert(
                name,
                HostTensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        Ok(out)
    }

    /// Read a safetensors file.
    pub fn read_safetensors(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_safetensors_bytes(&bytes, path)
    }

    /// Read the `state_dict` of a PyTorch Lightning checkpoint (or a plain `torch.save`d
    /// state dict). With `strip_prefix = Some("model.")` only keys under that prefix are kept,
    /// with the prefix removed (Lightning modules keep the network in `self.model`); the other
    /// entries (data pre-processing buffers, ...) are not model weights and are dropped.
    pub fn read_torch_checkpoint(
        path: impl AsRef<Path>,
        strip_prefix: Option<&str>,
    ) -> Result<Self> {
        let path = path.as_ref();
        let ck_err = |m: String| ModelError::Checkpoint {
            path: path.to_path_buf(),
            message: m,
        };
        let reader = match pytorch_reader::PytorchReader::with_top_level_key(path, "state_dict") {
            Ok(r) => r,
            Err(_) => {
                pytorch_reader::PytorchReader::new(path).map_err(|e| ck_err(e.to_string()))?
            }
        };
        let mut out = TensorMap::new();
        for (name, t) in reader.into_tensors() {
            let key = match strip_prefix {
                Some(p) => match name.strip_prefix(p) {
                    Some(k) => k.to_string(),
                    None => continue,
                },
                None => name.clone(),
            };
            let bytes = t.read().map_err(|e| ck_err(e.to_string()))?;
            let dtype = match t.dtype() {
                pytorch_reader::DType::F32 => Dtype::F32,
                pytorch_reader::DType::F64 => Dtype::F64,
                pytorch_reader::DType::F16 => Dtype::F16,
                pytorch_reader::DType::BF16 => Dtype::BF16,
                pytorch_reader::DType::I64 => Dtype::I64,
                pytorch_reader::DType::I32 => Dtype::I32,
                pytorch_reader::DType::I16 => Dtype::I16,
                pytorch_reader::DType::I8 => Dtype::I8,
                pytorch_reader::DType::U8 => Dtype::U8,
                pytorch_reader::DType::Bool => Dtype::BOOL,
                other => {
                    return Err(ModelError::Dtype {
                        name,
                        dtype: format!("{other:?}"),
                    });
                }
            };
            // The reader yields native-endian bytes; this crate targets little-endian hosts.
            let data = bytes_to_f32(&key, dtype, &bytes)?;
            out.insert(
                key,
                HostTensor {
                    shape: t.shape().to_vec(),
                    data,
                },
            );
        }
        Ok(out)
    }

    /// Serialise to safetensors bytes (f32 / i64 / bool), readable by PyTorch's `safetensors`.
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>> {
        let mut raw: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        for (name, t) in &self.tensors {
            let (dtype, bytes) = match &t.data {
                HostData::F32(v) => (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                HostData::I64(v) => (Dtype::I64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                HostData::Bool(v) => (Dtype::BOOL, v.iter().map(|&b| b as u8).collect()),
            };
            raw.push((name.clone(), dtype, t.shape.clone(), bytes));
        }
        let mut views = Vec::with_capacity(raw.len());
        for (name, dtype, shape, bytes) in &raw {
            let view = TensorView::new(*dtype, shape.clone(), bytes).map_err(|e| {
                ModelError::Safetensors {
                    path: name.into(),
                    message: e.to_string(),
                }
            })?;
            views.push((name.clone(), view));
        }
        let meta: Option<HashMap<String, String>> = if self.metadata.is_empty() {
            None
        } else {
            Some(
                self.metadata
                    .iter()
                    .map(|(k, v)| (k.clone(), v.clone()))
                    .collect(),
            )
        };
        safetensors::serialize(views, meta).map_err(|e| ModelError::Safetensors {
            path: "<memory>".into(),
            message: e.to_string(),
        })
    }

    /// Write a safetensors file.
    pub fn write_safetensors(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let bytes = self.to_safetensors_bytes()?;
        std::fs::write(path, bytes).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Read weights from `.safetensors` or a Lightning/PyTorch checkpoint (`.ckpt`, `.pt`,
    /// `.pth`), chosen by extension. Checkpoints are read with the Lightning `model.` prefix
    /// stripped when their keys carry it.
    pub fn read_weights(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "ckpt" | "pt" | "pth" | "bin" => {
                let with_prefix = Self::read_torch_checkpoint(path, Some("model."))?;
                if with_prefix.tensors.is_empty() {
                    Self::read_torch_checkpoint(path, None)
                } else {
                    Ok(with_prefix)
                }
            }
            _ => Self::read_safetensors(path),
        }
    }
}
