//! A check of a parquet file's column-chunk layout before its pages are read. parquet 60
//! asserts (panics) on a column chunk with a negative start or length instead of returning an
//! error (`ColumnChunkMetaData::byte_range`); the fuzz campaign found it through both parquet
//! readers. A reader of untrusted files checks the layout here first.

use parquet::file::metadata::ParquetMetaData;

/// `Err(what)` when a column chunk of `meta` starts before the file, has a negative length, or
/// ends past `file_len` bytes.
pub fn check_column_chunks(meta: &ParquetMetaData, file_len: u64) -> Result<(), String> {
    for (g, group) in meta.row_groups().iter().enumerate() {
        for (c, column) in group.columns().iter().enumerate() {
            let start = column
                .dictionary_page_offset()
                .unwrap_or_else(|| column.data_page_offset());
            let len = column.compressed_size();
            let end = start.checked_add(len);
            let fits = start >= 0
                && len >= 0
                && end.is_some_and(|e| u64::try_from(e).is_ok_and(|e| e <= file_len));
            if !fits {
                return Err(format!(
                    "row group {g}, column {c} ({}): column chunk at byte {start} with length {len} \
                     does not lie within the file's {file_len} bytes",
                    column.column_path()
                ));
            }
        }
    }
    Ok(())
}
