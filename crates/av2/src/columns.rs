//! Typed, null-checked access to the arrow columns of a scenario parquet.
//!
//! The AV2 files are written by several tools (fastparquet, pyarrow, our writer), which disagree
//! on physical details: strings come as `Utf8`, `LargeUtf8`, `Utf8View`, dictionary-encoded
//! strings, or un-annotated `Binary`; integers as any width; floats as 32 or 64 bit. Each accessor
//! accepts every lossless variant of its AV2 type and nothing else, and reports nulls and bad
//! UTF-8 with the column name and the row.

use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type, UInt32Type, UInt64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;

use crate::error::{Av2Error, Result};

/// The AV2 column types, as named in error messages.
pub(crate) const STRING: &str = "a string (utf8, large_utf8, utf8_view, dictionary of strings)";
pub(crate) const INTEGER: &str = "an integer (int64)";
pub(crate) const UNSIGNED: &str = "an unsigned integer (uint64)";
pub(crate) const FLOAT: &str = "a float (float64)";
pub(crate) const BOOLEAN: &str = "a boolean";

/// Can a column of `dt` be read as the AV2 type named by `expected`?
pub(crate) fn type_accepted(expected: &'static str, dt: &DataType) -> bool {
    match expected {
        STRING => match dt {
            DataType::Utf8
            | DataType::LargeUtf8
            | DataType::Utf8View
            | DataType::Binary
            | DataType::LargeBinary => true,
            DataType::Dictionary(_, v) => {
                matches!(**v, DataType::Utf8 | DataType::LargeUtf8)
            }
            _ => false,
        },
        INTEGER | UNSIGNED => matches!(
            dt,
            DataType::Int64 | DataType::Int32 | DataType::UInt64 | DataType::UInt32
        ),
        FLOAT => matches!(dt, DataType::Float64 | DataType::Float32),
        BOOLEAN => matches!(dt, DataType::Boolean),
        _ => false,
    }
}

/// Where a value came from, for error messages: file, column, and the row's index in the file.
#[derive(Clone, Copy)]
pub(crate) struct Ctx<'a> {
    pub path: &'a Path,
    pub column: &'static str,
    /// File row index of this batch's first row.
    pub row0: usize,
}

impl Ctx<'_> {
    pub fn null(&self, i: usize) -> Av2Error {
        Av2Error::NullValue {
            path: self.path.to_path_buf(),
            column: self.column,
            row: self.row0 + i,
        }
    }

    pub fn bad(&self, i: usize, what: impl Into<String>) -> Av2Error {
        Av2Error::BadValue {
            path: self.path.to_path_buf(),
            column: self.column,
            row: self.row0 + i,
            what: what.into(),
        }
    }
}

fn column<'b>(batch: &'b RecordBatch, ctx: &Ctx) -> Result<&'b ArrayRef> {
    batch
        .column_by_name(ctx.column)
        .ok_or_else(|| Av2Error::MissingColumn {
            path: ctx.path.to_path_buf(),
            column: ctx.column,
        })
}

fn wrong_type(ctx: &Ctx, expected: &'static str, dt: &DataType) -> Av2Error {
    Av2Error::ColumnType {
        path: ctx.path.to_path_buf(),
        column: ctx.column,
        expected,
        found: dt.to_string(),
    }
}

/// A string column of one batch.
pub(crate) struct StrColumn<'b> {
    ctx: Ctx<'b>,
    array: &'b dyn Array,
    kind: StrKind<'b>,
}

enum StrKind<'b> {
    Utf8(&'b arrow_array::StringArray),
    LargeUtf8(&'b arrow_array::LargeStringArray),
    View(&'b arrow_array::StringViewArray),
    Binary(&'b arrow_array::BinaryArray),
    LargeBinary(&'b arrow_array::LargeBinaryArray),
    /// Dictionary: per-row index into the dictionary values (a plain string column).
    Dict(Vec<usize>, Box<StrColumn<'b>>),
}

impl<'b> StrColumn<'b> {
    /// An error for row `i` of this column.
    pub fn bad(&self, i: usize, what: impl Into<String>) -> Av2Error {
        self.ctx.bad(i, what)
    }

    pub fn new(batch: &'b RecordBatch, ctx: Ctx<'b>) -> Result<Self> {
        let array = column(batch, &ctx)?;
        Self::of(array.as_ref(), ctx)
    }

    fn of(array: &'b dyn Array, ctx: Ctx<'b>) -> Result<Self> {
        let kind = match array.data_type() {
            DataType::Utf8 => StrKind::Utf8(array.as_string::<i32>()),
            DataType::LargeUtf8 => StrKind::LargeUtf8(array.as_string::<i64>()),
            DataType::Utf8View => StrKind::View(array.as_string_view()),
            DataType::Binary => StrKind::Binary(array.as_binary::<i32>()),
            DataType::LargeBinary => StrKind::LargeBinary(array.as_binary::<i64>()),
            DataType::Dictionary(_, v) if matches!(**v, DataType::Utf8 | DataType::LargeUtf8) => {
                let dict = array
                    .as_any_dictionary_opt()
                    .ok_or_else(|| wrong_type(&ctx, STRING, array.data_type()))?;
                let values = Self::of(dict.values().as_ref(), Ctx { row0: 0, ..ctx })?;
                StrKind::Dict(dict.normalized_keys(), Box::new(values))
            }
            dt => return Err(wrong_type(&ctx, STRING, dt)),
        };
        Ok(StrColumn { ctx, array, kind })
    }

    /// Row `i` of the batch; an error for a null or invalid UTF-8.
    pub fn get(&self, i: usize) -> Result<&'b str> {
        if self.array.is_null(i) {
            return Err(self.ctx.null(i));
        }
        let bytes_to_str = |b: &'b [u8]| {
            std::str::from_utf8(b).map_err(|e| self.ctx.bad(i, format!("not UTF-8: {e}")))
        };
        match &self.kind {
            StrKind::Utf8(a) => Ok(a.value(i)),
            StrKind::LargeUtf8(a) => Ok(a.value(i)),
            StrKind::View(a) => Ok(a.value(i)),
            StrKind::Binary(a) => bytes_to_str(a.value(i)),
            StrKind::LargeBinary(a) => bytes_to_str(a.value(i)),
            StrKind::Dict(keys, values) => values
                .get(keys[i])
                .map_err(|_| self.ctx.bad(i, "dictionary value is null or not UTF-8")),
        }
    }
}

/// An integer column of one batch, widened to `i128` so that `int64` and `uint64` both fit.
pub(crate) struct IntColumn<'b> {
    ctx: Ctx<'b>,
    kind: IntKind<'b>,
}

enum IntKind<'b> {
    I64(&'b arrow_array::Int64Array),
    I32(&'b arrow_array::Int32Array),
    U64(&'b arrow_array::UInt64Array),
    U32(&'b arrow_array::UInt32Array),
}

impl<'b> IntColumn<'b> {
    /// An error for row `i` of this column.
    pub fn bad(&self, i: usize, what: impl Into<String>) -> Av2Error {
        self.ctx.bad(i, what)
    }

    pub fn new(batch: &'b RecordBatch, ctx: Ctx<'b>, expected: &'static str) -> Result<Self> {
        let array = column(batch, &ctx)?;
        let kind = match array.data_type() {
            DataType::Int64 => IntKind::I64(array.as_primitive::<Int64Type>()),
            DataType::Int32 => IntKind::I32(array.as_primitive::<Int32Type>()),
            DataType::UInt64 => IntKind::U64(array.as_primitive::<UInt64Type>()),
            DataType::UInt32 => IntKind::U32(array.as_primitive::<UInt32Type>()),
            dt => return Err(wrong_type(&ctx, expected, dt)),
        };
        Ok(IntColumn { ctx, kind })
    }

    pub fn get(&self, i: usize) -> Result<i128> {
        let (null, v) = match &self.kind {
            IntKind::I64(a) => (a.is_null(i), a.value(i) as i128),
            IntKind::I32(a) => (a.is_null(i), a.value(i) as i128),
            IntKind::U64(a) => (a.is_null(i), a.value(i) as i128),
            IntKind::U32(a) => (a.is_null(i), a.value(i) as i128),
        };
        if null { Err(self.ctx.null(i)) } else { Ok(v) }
    }

    /// Row `i`, required to lie in `lo..hi`.
    pub fn get_in(&self, i: usize, lo: i128, hi: i128) -> Result<i128> {
        let v = self.get(i)?;
        if v < lo || v >= hi {
            return Err(self
                .ctx
                .bad(i, format!("value {v} outside the valid range {lo}..{hi}")));
        }
        Ok(v)
    }
}

/// A float column of one batch; values must be finite.
pub(crate) struct FloatColumn<'b> {
    ctx: Ctx<'b>,
    kind: FloatKind<'b>,
}

enum FloatKind<'b> {
    F64(&'b arrow_array::Float64Array),
    F32(&'b arrow_array::Float32Array),
}

impl<'b> FloatColumn<'b> {
    /// An error for row `i` of this column.
    pub fn bad(&self, i: usize, what: impl Into<String>) -> Av2Error {
        self.ctx.bad(i, what)
    }

    pub fn new(batch: &'b RecordBatch, ctx: Ctx<'b>) -> Result<Self> {
        let array = column(batch, &ctx)?;
        let kind = match array.data_type() {
            DataType::Float64 => FloatKind::F64(array.as_primitive::<Float64Type>()),
            DataType::Float32 => FloatKind::F32(array.as_primitive::<Float32Type>()),
            dt => return Err(wrong_type(&ctx, FLOAT, dt)),
        };
        Ok(FloatColumn { ctx, kind })
    }

    /// Row `i`; an error for a null, NaN or infinity.
    pub fn get(&self, i: usize) -> Result<f64> {
        let (null, v) = match &self.kind {
            FloatKind::F64(a) => (a.is_null(i), a.value(i)),
            FloatKind::F32(a) => (a.is_null(i), a.value(i) as f64),
        };
        if null {
            return Err(self.ctx.null(i));
        }
        if !v.is_finite() {
            return Err(self.ctx.bad(i, format!("{v} is not a finite number")));
        }
        Ok(v)
    }
}

/// A boolean column of one batch.
pub(crate) struct BoolColumn<'b> {
    ctx: Ctx<'b>,
    array: &'b arrow_array::BooleanArray,
}

impl<'b> BoolColumn<'b> {
    pub fn new(batch: &'b RecordBatch, ctx: Ctx<'b>) -> Result<Self> {
        let array = column(batch, &ctx)?;
        match array.data_type() {
            DataType::Boolean => Ok(BoolColumn {
                ctx,
                array: array.as_boolean(),
            }),
            dt => Err(wrong_type(&ctx, BOOLEAN, dt)),
        }
    }

    pub fn get(&self, i: usize) -> Result<bool> {
        if self.array.is_null(i) {
            Err(self.ctx.null(i))
        } else {
            Ok(self.array.value(i))
        }
    }
}
