//! Locating the project's shared, read-only test inputs (`../shared` beside the repository).
//!
//! The real WOMD/AV2 files and the reference fixtures carry non-commercial licences, so they
//! are never copied into the repository; tests read them in place. The rule every test follows:
//! when `../shared` (or the requested file) is missing, a test **fails** if `CI=true` and
//! otherwise **skips** with a printed notice. Use [`shared_file`] or the [`require_shared!`] macro.
//!
//! Also [`mutate::Mutator`]: seeded damage to encoded records, for decoder agreement tests.

pub mod mutate;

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

/// True when running under CI (`CI` set to `true` or `1`, in any case, as CI services set
/// it), where missing shared data is an error.
pub fn in_ci() -> bool {
    ci_value(std::env::var("CI").ok().as_deref())
}

/// Whether a value of `CI` (`None` = unset) means "running under CI".
pub fn ci_value(value: Option<&str>) -> bool {
    value.is_some_and(|v| v.trim().eq_ignore_ascii_case("true") || v.trim() == "1")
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

/// Prefix of every directory [`temp_dir`] makes.
const TEMP_PREFIX: &str = "redmotion-test-";

/// A fresh, empty directory `redmotion-test-{tag}-{pid}-{n}` under the system temp dir, unique
/// per call. Tests leave theirs behind (to inspect after a failure); the first call of a process
/// removes those of test processes that have exited, so they do not pile up run after run.
pub fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    static SWEEP: std::sync::Once = std::sync::Once::new();
    SWEEP.call_once(remove_stale_temp_dirs);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir =
        std::env::temp_dir().join(format!("{TEMP_PREFIX}{}-{}-{}", tag, std::process::id(), n));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

/// The process id in a [`temp_dir`] name (`redmotion-test-{tag}-{pid}-{n}`; tags may hold `-`).
fn temp_dir_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix(TEMP_PREFIX)?;
    let mut parts = rest.rsplitn(3, '-');
    let _n: usize = parts.next()?.parse().ok()?;
    let pid = parts.next()?.parse().ok()?;
    parts.next()?;
    Some(pid)
}

/// Remove the [`temp_dir`]s of processes that no longer run (Linux: no `/proc/{pid}`);
/// elsewhere nothing is removed. Errors are ignored: another process may be sweeping too.
fn remove_stale_temp_dirs() {
    if !cfg!(target_os = "linux") {
        return;
    }
    let own = std::process::id();
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(temp_dir_pid) else {
            continue;
        };
        if pid != own && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The cases of a fixture folder: the stems of its `*.json` files except `except`, sorted
/// (for the checks that every fixture case has a test).
pub fn fixture_cases(dir: &Path, except: &[&str]) -> Vec<String> {
    let mut cases: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .filter_map(|e| {
            let name = e.ok()?.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".json")?;
            (!except.contains(&stem)).then(|| stem.to_string())
        })
        .collect();
    cases.sort();
    cases
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_dir_names_give_their_process() {
        assert_eq!(temp_dir_pid("redmotion-test-cli-demo-30943-0"), Some(30943));
        assert_eq!(temp_dir_pid("redmotion-test-t-7-12"), Some(7));
        assert_eq!(temp_dir_pid("redmotion-test-x-y"), None);
        assert_eq!(temp_dir_pid("other-cli-demo-30943-0"), None);
        let d = temp_dir("sweep-check");
        assert_eq!(
            temp_dir_pid(d.file_name().unwrap().to_str().unwrap()),
            Some(std::process::id())
        );
        // A directory of a process that cannot exist (pid above Linux's pid_max) is swept by
        // the next process; here it is swept explicitly.
        let stale = std::env::temp_dir().join("redmotion-test-sweep-check-4294967295-0");
        std::fs::create_dir_all(&stale).unwrap();
        remove_stale_temp_dirs();
        if cfg!(target_os = "linux") {
            assert!(!stale.exists(), "{} was not swept", stale.display());
        }
        assert!(d.exists(), "this process's own directory must stay");
    }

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
