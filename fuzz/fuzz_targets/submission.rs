//! Fuzzes the submission readers and the validator: any byte string as a WOMD `.binproto`, a
//! `.tar.gz` of shards (detected by the gzip magic), or an AV2 submission parquet must give a
//! submission or a typed error, never a panic, an abort or an unbounded allocation.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

#[path = "parquet_panics.rs"]
mod parquet_panics;

fuzz_target!(init: parquet_panics::tolerate_caught_parquet_panics(), |data: &[u8]| {
    let config = metrics::MotionMetricsConfig::challenge();
    if let Ok(loaded) =
        metrics::submission::womd_file::read_submission_bytes(Path::new("<fuzz>"), data)
    {
        let _ = metrics::validate::validate_without_ground_truth(
            &config,
            &loaded.submission,
            &loaded.shards_with_other_header,
        );
        let _ = metrics::submission::womd_file::predictions_from_submission(&loaded.submission);
    }
    let _ = metrics::submission::av2_parquet::read_av2_submission_bytes(
        Path::new("<fuzz>"),
        bytes::Bytes::copy_from_slice(data),
    );
});
