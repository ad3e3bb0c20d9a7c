//! Inputs the fuzz targets (`fuzz/`) found, kept as regression tests.

use std::path::Path;

/// The submission target's finding: an AV2 submission parquet whose column chunk has a
/// negative length made parquet 60 panic while reading pages; it is an error now.
#[test]
fn a_submission_parquet_with_a_negative_column_chunk_is_an_error() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../av2/tests/fuzz-regressions/negative-column-chunk.parquet");
    let bytes = std::fs::read(&path).unwrap();
    let err = metrics::submission::av2_parquet::read_av2_submission_bytes(
        Path::new("sub.parquet"),
        bytes::Bytes::from(bytes),
    )
    .unwrap_err();
    assert!(err.to_string().contains("column chunk"), "{err}");
}

/// The second parquet finding: a dictionary-encoded page without its dictionary page made
/// parquet 60 panic (`Decoder for dict should have been set`); it is an error now.
#[test]
fn a_submission_parquet_page_without_its_dictionary_is_an_error() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../av2/tests/fuzz-regressions/dictionary-page-missing.parquet");
    let bytes = std::fs::read(&path).unwrap();
    let err = metrics::submission::av2_parquet::read_av2_submission_bytes(
        Path::new("sub.parquet"),
        bytes::Bytes::from(bytes),
    )
    .unwrap_err();
    assert!(err.to_string().contains("parquet decoder failed"), "{err}");
}
