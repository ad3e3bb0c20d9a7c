//! Shared by the fuzz targets that read parquet.

/// Panics inside the parquet crate are caught by the readers (`av2::parquet_guard`) and turned
/// into errors; libFuzzer's hook would still abort on them, so they pass here. A panic anywhere
/// else still aborts, as a finding.
pub fn tolerate_caught_parquet_panics() {
    let abort = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if info.location().is_some_and(|l| l.file().contains("/parquet-")) {
            return;
        }
        abort(info);
    }));
}

