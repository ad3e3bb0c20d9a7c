//! Inputs the fuzz targets (`fuzz/`) found, kept as regression tests.

use std::path::Path;

/// A parquet file whose column chunk has a negative length (found by the submission target,
/// from a synthetic submission): parquet 60 asserts on it while reading pages; the scenario
/// reader refuses it with an error instead.
#[test]
fn a_parquet_with_a_negative_column_chunk_is_an_error_not_a_panic() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-regressions/negative-column-chunk.parquet");
    let bytes = std::fs::read(&path).unwrap();
    let err = av2::read_scenario_bytes(
        bytes::Bytes::from(bytes),
        b"{}",
        Path::new("scenario.parquet"),
        Path::new("map.json"),
    )
    .unwrap_err();
    assert!(matches!(err, av2::Av2Error::ParquetLayout { .. }), "{err}");
    assert!(err.to_string().contains("column chunk"), "{err}");
}

/// The second parquet finding: a dictionary-encoded page without a dictionary page (an
/// `expect` in parquet 60's column decoder). The scenario reader and the submission reader
/// (`metrics`' test of the same file) return an error.
#[test]
fn a_parquet_page_without_its_dictionary_is_an_error_not_a_panic() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-regressions/dictionary-page-missing.parquet");
    let bytes = std::fs::read(&path).unwrap();
    let err = av2::read_scenario_bytes(
        bytes::Bytes::from(bytes),
        b"{}",
        Path::new("scenario.parquet"),
        Path::new("map.json"),
    )
    .unwrap_err();
    // The scenario reader looks at the schema first: this submission-shaped file is refused
    // for its columns before any page is decoded.
    assert!(err.to_string().contains("scenario.parquet"), "{err}");
}
