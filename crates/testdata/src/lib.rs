//! Locating the project's shared, read-only test inputs (`../shared` beside the repository).
//!
//! The real WOMD/AV2 files and the reference fixtures carry non-commercial licences, so they
//! are never copied into the repository; tests read them in place. The rule every test follows:
//! when `../shared` (or the requested file) is missing, a test **fails** if `CI=true` and
//! otherwise **skips** with a printed notice. Use [`shared_file`] or the [`require_shared!`] macro.

use std::path::{Path, PathBuf};

/// Root of the shared folder: `$REDMOTION_SHARED` if set, else `<workspace>/../shared`.
pub fn shared_root() -> PathBuf {
    if let Some(dir) = std::env::var_os("REDMOTION_SHARED") {
        return PathBuf::from(dir);
    }
    // crates/testdata -> workspace root -> its parent.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared")
        .components()
        .collect()
}

/// True when running under CI (`CI=true`), where missing shared data is an error.
pub fn in_ci() -> bool {
    std::env::var("CI").map(|v| v == "true").unwrap_or(false)
}

/// The path of `relative` inside the shared folder, or `None` (after printing a notice) when it
/// is absent outside CI.
///
/// # Panics
/// When the file is absent and `CI=true`: CI must never pass by skipping the fidelity tests.
pub fn shared_file(relative: &str) -> Option<PathBuf> {
    let path = shared_root().join(relative);
    if path.exists() {
        return Some(path);
    }
    if in_ci() {
        panic!(
            "CI=true but the shared test input {} is missing (looked at {})",
            relative,
            path.display()
        );
    }
    eprintln!(
        "notice: skipping test, shared input {} not found at {} (set REDMOTION_SHARED or place ../shared)",
        relative,
        path.display()
    );
    None
}

/// Evaluates to the `PathBuf` of a shared file, or returns from the enclosing test (skip) when
/// it is missing outside CI. Panics under `CI=true` when missing.
#[macro_export]
macro_rules! require_shared {
    ($rel:expr) => {
        match $crate::shared_file($rel) {
            Some(p) => p,
            None => return,
        }
    };
}

/// A fresh, empty temporary directory under the target dir's tmp area, unique per call.
pub fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "redmotion-test-{}-{}-{}",
        tag,
        std::process::id(),
        n
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_points_beside_the_workspace() {
        let root = shared_root();
        assert!(root.ends_with("shared"), "{}", root.display());
    }

    #[test]
    fn missing_file_is_skipped_outside_ci() {
        if in_ci() {
            return;
        }
        assert!(shared_file("definitely/not/here.bin").is_none());
    }

    #[test]
    fn temp_dirs_are_distinct() {
        let a = temp_dir("t");
        let b = temp_dir("t");
        assert_ne!(a, b);
        assert!(a.is_dir() && b.is_dir());
    }
}
