//! Plain n-dimensional arrays (`Vec` + shape) and their safetensors files.
//!
//! Features leave this crate as plain arrays so that the model side can convert them to its own
//! tensor type; the safetensors layout is the one of the reference fixtures (little-endian,
//! uncompressed, string metadata).

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::Path;

use half::f16;
use safetensors::{Dtype, SafeTensors, View};

use crate::error::{FeatureError, Result};

/// The element storage of an [`Array`], one variant per dtype used by the fixtures.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    F16(Vec<f16>),
    F32(Vec<f32>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    Bool(Vec<bool>),
}

/// Rows `r` of a row-major array of `n` rows (every row the same length).
pub(crate) fn take_rows<T: Clone>(v: &[T], n: usize, r: &Range<usize>) -> Vec<T> {
    let stride = v.len() / n.max(1);
    v[r.start * stride..r.end * stride].to_vec()
}

impl ArrayData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            ArrayData::F16(v) => v.len(),
            ArrayData::F32(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::I64(v) => v.len(),
            ArrayData::Bool(v) => v.len(),
        }
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn dtype(&self) -> Dtype {
        match self {
            ArrayData::F16(_) => Dtype::F16,
            ArrayData::F32(_) => Dtype::F32,
            ArrayData::I32(_) => Dtype::I32,
            ArrayData::I64(_) => Dtype::I64,
            ArrayData::Bool(_) => Dtype::BOOL,
        }
    }

    fn to_le_bytes(&self) -> Vec<u8> {
        match self {
            ArrayData::F16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ArrayData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ArrayData::I32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ArrayData::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ArrayData::Bool(v) => v.iter().map(|&b| u8::from(b)).collect(),
        }
    }
}

/// A dense row-major array with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: ArrayData,
}

macro_rules! array_ctor {
    ($name:ident, $variant:ident, $t:ty) => {
        /// Builds an array; panics only on a programming error (shape/product mismatch).
        pub fn $name(shape: &[usize], data: Vec<$t>) -> Array {
            assert_eq!(
                shape.iter().product::<usize>(),
                data.len(),
                "array shape {:?} does not match {} elements",
                shape,
                data.len()
            );
            Array {
                shape: shape.to_vec(),
                data: ArrayData::$variant(data),
            }
        }
    };
}

impl Array {
    array_ctor!(f16, F16, f16);
    array_ctor!(f32, F32, f32);
    array_ctor!(i32, I32, i32);
    array_ctor!(i64, I64, i64);
    array_ctor!(bool, Bool, bool);

    /// The elements as `f32` when the array is F32.
    pub fn as_f32(&self) -> Option<&[f32]> {
        match &self.data {
            ArrayData::F32(v) => Some(v),
            _ => None,
        }
    }
    /// The elements as `f16` when the array is F16.
    pub fn as_f16(&self) -> Option<&[f16]> {
        match &self.data {
            ArrayData::F16(v) => Some(v),
            _ => None,
        }
    }
    /// The elements as `i32` when the array is I32.
    pub fn as_i32(&self) -> Option<&[i32]> {
        match &self.data {
            ArrayData::I32(v) => Some(v),
            _ => None,
        }
    }
    /// The elements as `i64` when the array is I64.
    pub fn as_i64(&self) -> Option<&[i64]> {
        match &self.data {
            ArrayData::I64(v) => Some(v),
            _ => None,
        }
    }
    /// The elements as `bool` when the array is BOOL.
    pub fn as_bool(&self) -> Option<&[bool]> {
        match &self.data {
            ArrayData::Bool(v) => Some(v),
            _ => None,
        }
    }
}

/// Byte view handed to the safetensors serializer.
struct Bytes {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for &Bytes {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// A set of named arrays plus string metadata: the content of one safetensors file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TensorFile {
    pub tensors: BTreeMap<String, Array>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorFile {
    /// Adds (or replaces) a tensor.
    pub fn insert(&mut self, name: impl Into<String>, array: Array) {
        self.tensors.insert(name.into(), array);
    }

    /// The tensor `name`, or an error naming the file.
    pub fn get(&self, path: &Path, name: &str) -> Result<&Array> {
        self.tensors.get(name).ok_or_else(|| FeatureError::Tensor {
            path: path.to_path_buf(),
            what: format!("no tensor named `{name}`"),
        })
    }

    /// Serialises to safetensors bytes.
    pub fn to_bytes(&self, path: &Path) -> Result<Vec<u8>> {
        let views: Vec<(String, Bytes)> = self
            .tensors
            .iter()
            .map(|(k, a)| {
                (
                    k.clone(),
                    Bytes {
                        dtype: a.data.dtype(),
                        shape: a.shape.clone(),
                        bytes: a.data.to_le_bytes(),
                    },
                )
            })
            .collect();
        let meta: HashMap<String, String> = self
            .metadata
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let err = |what: String| FeatureError::Tensor {
            path: path.to_path_buf(),
            what,
        };
        let bytes = safetensors::serialize(
            views.iter().map(|(k, v)| (k.as_str(), v)),
            if meta.is_empty() { None } else { Some(meta) },
        )
        .map_err(|e| err(e.to_string()))?;
        sorted_metadata(bytes).map_err(err)
    }

    /// Writes the file at `path` through a temporary name (a reader never sees half a file).
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes(path)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        std::fs::write(&tmp, bytes)
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                FeatureError::io(path, e)
            })
    }

    /// Reads a safetensors file (all tensors, all metadata).
    pub fn read(path: &Path) -> Result<TensorFile> {
        let bytes = std::fs::read(path).map_err(|e| FeatureError::io(path, e))?;
        Self::from_bytes(path, &bytes)
    }

    /// Parses safetensors bytes; `path` only labels errors.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<TensorFile> {
        let err = |what: String| FeatureError::Tensor {
            path: path.to_path_buf(),
            what,
        };
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| err(e.to_string()))?;
        let st = SafeTensors::deserialize(bytes).map_err(|e| err(e.to_string()))?;
        let mut out = TensorFile::default();
        if let Some(m) = meta.metadata() {
            out.metadata = m.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        }
        for (name, view) in st.iter() {
            let raw = view.data();
            let shape = view.shape().to_vec();
            let data = match view.dtype() {
                Dtype::F16 => ArrayData::F16(
                    raw.chunks_exact(2)
                        .map(|c| f16::from_le_bytes([c[0], c[1]]))
                        .collect(),
                ),
                Dtype::F32 => ArrayData::F32(
                    raw.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                ),
                Dtype::I32 => ArrayData::I32(
                    raw.chunks_exact(4)
                        .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                ),
                Dtype::I64 => ArrayData::I64(
                    raw.chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                        .collect(),
                ),
                Dtype::BOOL => ArrayData::Bool(raw.iter().map(|&b| b != 0).collect()),
                other => {
                    return Err(err(format!(
                        "tensor `{name}` has dtype {other:?}, expected one of F16, F32, I32, I64, BOOL"
                    )));
                }
            };
            out.tensors.insert(name.to_string(), Array { shape, data });
        }
        Ok(out)
    }
}

/// The same safetensors file with its header's keys in sorted order. `safetensors::serialize`
/// takes the metadata as a `HashMap` and writes it in that map's iteration order, which is
/// random per process: the same tensors would give other bytes on every run, and the files of
/// a sharded export would differ from an unsharded one's.
fn sorted_metadata(file: Vec<u8>) -> std::result::Result<Vec<u8>, String> {
    let n = file
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
        .ok_or("safetensors output shorter than its header length")?;
    let header = file
        .get(8..8 + n)
        .ok_or("safetensors header past the end")?;
    let mut value: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| format!("safetensors header: {e}"))?;
    if let Some(meta) = value
        .get_mut("__metadata__")
        .and_then(|m| m.as_object_mut())
    {
        let mut entries: Vec<(String, serde_json::Value)> =
            std::mem::take(meta).into_iter().collect();
        entries.sort_by(|a, b| a.0.cmp(&b.0));
        meta.extend(entries);
    }
    let mut text = serde_json::to_vec(&value).map_err(|e| e.to_string())?;
    // The data must start 8-byte aligned: the format pads the header with spaces.
    text.resize(text.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + text.len() + file.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&file[8 + n..]);
    Ok(out)
}
