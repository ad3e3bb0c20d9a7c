//! Reading untrusted parquet files without panics. parquet 60 panics on some malformed files
//! instead of returning an error; the fuzz campaign found two through both parquet readers: a
//! column chunk with a negative start or length (an `assert!` in
//! `ColumnChunkMetaData::byte_range`) and a dictionary-encoded page without a dictionary page
//! (an `expect` in the column decoder). [`check_column_chunks`] refuses the first before any page
//! is read (with a message that says what is wrong); [`without_panics`] turns whatever else the
//! decoder panics on into an error.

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

/// Runs `read` (a parquet decode) and returns `Err(message)` if the parquet crate panics in
/// it, so that a malformed file is an error and never takes the process down.
pub fn without_panics<T>(read: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).map_err(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into());
        format!("the parquet decoder failed on this file: {what}")
    })
}
