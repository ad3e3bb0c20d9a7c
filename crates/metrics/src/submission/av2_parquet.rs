//! The Argoverse 2 single-agent submission parquet (one row per mode): `scenario_id`,
//! `track_id`, `probability` (float64), `predicted_trajectory_x` / `_y` (60 float64 each, city
//! frame, timesteps 50…109). The reader accepts what pandas/pyarrow of any age write: Utf8 or
//! LargeUtf8 strings, List or LargeList of float64 (or float32).

use std::path::Path;
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type};
use arrow_array::{Array, ArrayRef, Float64Array, ListArray, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::error::{MetricsError, Result};

/// One submitted mode of one focal track.
#[derive(Debug, Clone, PartialEq)]
pub struct Av2SubmissionRow {
    pub scenario_id: String,
    pub track_id: String,
    pub probability: f64,
    pub predicted_trajectory_x: Vec<f64>,
    pub predicted_trajectory_y: Vec<f64>,
}

/// Writes the rows in the given order.
pub fn write_av2_submission(path: &Path, rows: &[Av2SubmissionRow]) -> Result<()> {
    let strings = |f: fn(&Av2SubmissionRow) -> &str| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let list = |f: fn(&Av2SubmissionRow) -> &Vec<f64>| -> ArrayRef {
        Arc::new(ListArray::from_iter_primitive::<Float64Type, _, _>(
            rows.iter()
                .map(|r| Some(f(r).iter().map(|v| Some(*v)).collect::<Vec<_>>())),
        ))
    };
    let columns: Vec<(&str, ArrayRef)> = vec![
        ("scenario_id", strings(|r| &r.scenario_id)),
        ("track_id", strings(|r| &r.track_id)),
        (
            "probability",
            Arc::new(Float64Array::from(
                rows.iter().map(|r| r.probability).collect::<Vec<_>>(),
            )),
        ),
        (
            "predicted_trajectory_x",
            list(|r| &r.predicted_trajectory_x),
        ),
        (
            "predicted_trajectory_y",
            list(|r| &r.predicted_trajectory_y),
        ),
    ];
    let schema = Arc::new(Schema::new(
        columns
            .iter()
            .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
            .collect::<Vec<_>>(),
    ));
    let batch = RecordBatch::try_new(
        schema.clone(),
        columns.into_iter().map(|(_, a)| a).collect(),
    )
    .map_err(|e| MetricsError::bad_file(path, format!("building the record batch: {e}")))?;
    let file = std::fs::File::create(path).map_err(|e| MetricsError::io(path, e))?;
    let mut writer = ArrowWriter::try_new(file, schema, None)
        .map_err(|e| MetricsError::bad_file(path, format!("parquet writer: {e}")))?;
    writer
        .write(&batch)
        .and_then(|_| writer.close().map(|_| ()))
        .map_err(|e| MetricsError::bad_file(path, format!("writing parquet: {e}")))
}

fn column<'a>(path: &Path, batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef> {
    batch
        .column_by_name(name)
        .ok_or_else(|| MetricsError::bad_file(path, format!("missing column {name:?}")))
}

fn strings(path: &Path, batch: &RecordBatch, name: &str) -> Result<Vec<String>> {
    let a = column(path, batch, name)?;
    let null = |row| MetricsError::bad_file(path, format!("column {name:?} row {row} is null"));
    let get = |i: usize, v: &dyn Fn(usize) -> String| {
        if a.is_null(i) { Err(null(i)) } else { Ok(v(i)) }
    };
    match a.data_type() {
        DataType::Utf8 => {
            let s = a.as_string::<i32>();
            (0..a.len())
                .map(|i| get(i, &|i| s.value(i).to_string()))
                .collect()
        }
        DataType::LargeUtf8 => {
            let s = a.as_string::<i64>();
            (0..a.len())
                .map(|i| get(i, &|i| s.value(i).to_string()))
                .collect()
        }
        DataType::Utf8View => {
            let s = a.as_string_view();
            (0..a.len())
                .map(|i| get(i, &|i| s.value(i).to_string()))
                .collect()
        }
        other => Err(MetricsError::bad_file(
            path,
            format!("column {name:?} has type {other}, expected a string"),
        )),
    }
}

fn float_values(path: &Path, name: &str, values: &ArrayRef) -> Result<Vec<f64>> {
    if values.null_count() > 0 {
        return Err(MetricsError::bad_file(
            path,
            format!("column {name:?} holds a null coordinate"),
        ));
    }
    match values.data_type() {
        DataType::Float64 => Ok(values.as_primitive::<Float64Type>().values().to_vec()),
        DataType::Float32 => Ok(values
            .as_primitive::<Float32Type>()
            .values()
            .iter()
            .map(|v| *v as f64)
            .collect()),
        other => Err(MetricsError::bad_file(
            path,
            format!("column {name:?} holds {other}, expected float64 coordinates"),
        )),
    }
}

fn lists(path: &Path, batch: &RecordBatch, name: &str) -> Result<Vec<Vec<f64>>> {
    let a = column(path, batch, name)?;
    let null = |row| MetricsError::bad_file(path, format!("column {name:?} row {row} is null"));
    match a.data_type() {
        DataType::List(_) => {
            let l = a.as_list::<i32>();
            (0..l.len())
                .map(|i| {
                    if l.is_null(i) {
                        Err(null(i))
                    } else {
                        float_values(path, name, &l.value(i))
                    }
                })
                .collect()
        }
        DataType::LargeList(_) => {
            let l = a.as_list::<i64>();
            (0..l.len())
                .map(|i| {
                    if l.is_null(i) {
                        Err(null(i))
                    } else {
                        float_values(path, name, &l.value(i))
                    }
                })
                .collect()
        }
        other => Err(MetricsError::bad_file(
            path,
            format!("column {name:?} has type {other}, expected a list of float64"),
        )),
    }
}

/// Reads all rows in file order.
pub fn read_av2_submission(path: &Path) -> Result<Vec<Av2SubmissionRow>> {
    let bytes = std::fs::read(path).map_err(|e| MetricsError::io(path, e))?;
    read_av2_submission_bytes(path, bytes::Bytes::from(bytes))
}

/// [`read_av2_submission`] of a file's contents; `path` names the source in errors.
/// A panic of the parquet decoder on a malformed file is an error (`av2::parquet_guard`).
pub fn read_av2_submission_bytes(
    path: &Path,
    bytes: bytes::Bytes,
) -> Result<Vec<Av2SubmissionRow>> {
    av2::parquet_guard::without_panics(|| read_unguarded(path, bytes)).map_err(|what| {
        MetricsError::bad_file(path, format!("not a readable parquet file: {what}"))
    })?
}

fn read_unguarded(path: &Path, bytes: bytes::Bytes) -> Result<Vec<Av2SubmissionRow>> {
    let file_len = bytes.len() as u64;
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes)
        .map_err(|e| MetricsError::bad_file(path, format!("not a readable parquet file: {e}")))?;
    av2::parquet_guard::check_column_chunks(builder.metadata(), file_len).map_err(|what| {
        MetricsError::bad_file(path, format!("not a readable parquet file: {what}"))
    })?;
    let reader = builder
        .build()
        .map_err(|e| MetricsError::bad_file(path, format!("not a readable parquet file: {e}")))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch =
            batch.map_err(|e| MetricsError::bad_file(path, format!("reading parquet: {e}")))?;
        let scenario_ids = strings(path, &batch, "scenario_id")?;
        let track_ids = strings(path, &batch, "track_id")?;
        let p = column(path, &batch, "probability")?;
        let probabilities: Vec<f64> = match p.data_type() {
            DataType::Float64 | DataType::Float32 if p.null_count() == 0 => {
                float_values(path, "probability", p)?
            }
            other => {
                return Err(MetricsError::bad_file(
                    path,
                    format!("column \"probability\" has type {other} (or nulls), expected float64"),
                ));
            }
        };
        let xs = lists(path, &batch, "predicted_trajectory_x")?;
        let ys = lists(path, &batch, "predicted_trajectory_y")?;
        for ((((scenario_id, track_id), probability), x), y) in scenario_ids
            .into_iter()
            .zip(track_ids)
            .zip(probabilities)
            .zip(xs)
            .zip(ys)
        {
            rows.push(Av2SubmissionRow {
                scenario_id,
                track_id,
                probability,
                predicted_trajectory_x: x,
                predicted_trajectory_y: y,
            });
        }
    }
    Ok(rows)
}
