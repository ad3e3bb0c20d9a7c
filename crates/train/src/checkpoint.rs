//! Run folder layout and atomic checkpoints.
//!
//! ```text
//! RUN/config.toml            the TrainConfig (reproduces the run)
//! RUN/data.json              the data sources the run was started with
//! RUN/metrics.jsonl          one JSON object per train log / validation
//! RUN/training-curve.png     written at the end when the render crate is available
//! RUN/checkpoints/last/      model.safetensors, optimizer.bpk, state.json
//! RUN/checkpoints/best/      the same, for the best validation metric
//! ```
//!
//! A checkpoint folder is written as `checkpoints/.NAME.tmp` (every file fsynced, then the
//! folder), then swapped in with renames (`NAME` -> `.NAME.old`, `.NAME.tmp` -> `NAME`,
//! remove `.NAME.old`) and the parent fsynced; a reader that finds only `.NAME.old` (a crash
//! between the two renames) restores it first.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};

use crate::config::SelectMetric;
use crate::data::StreamPosition;
use crate::error::{Result, TrainError};
use crate::net::TrainedNetwork;
use crate::schedule::SchedulerState;
use crate::validate::ValMetrics;

/// `RUN/config.toml`.
pub const CONFIG_FILE: &str = "config.toml";
/// `RUN/data.json`.
pub const DATA_FILE: &str = "data.json";
/// `RUN/metrics.jsonl`.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// `RUN/training-curve.png`.
pub const CURVE_FILE: &str = "training-curve.png";
/// `RUN/checkpoints`.
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// The latest checkpoint.
pub const LAST: &str = "last";
/// The best checkpoint.
pub const BEST: &str = "best";
/// Weights, reference key names.
pub const MODEL_FILE: &str = "model.safetensors";
/// AdamW state (burnpack, keyed by parameter number in visit order).
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";
/// [`CheckpointState`] as JSON.
pub const STATE_FILE: &str = "state.json";

/// Version of [`CheckpointState`].
pub const STATE_FORMAT: u32 = 1;

/// RNG state: every random draw of step `s` comes from the device RNG seeded with
/// `mix(seed, s)`, so (seed, next step) is the whole state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// Run seed.
    pub seed: u64,
    /// The step whose seed comes next.
    pub next_step: u64,
}

/// The best validation value so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestMetric {
    /// Which metric.
    pub metric: SelectMetric,
    /// Its value (lower is better).
    pub value: f64,
    /// Step it was reached at.
    pub step: u64,
}

/// `state.json`: where the run is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// [`STATE_FORMAT`].
    pub format: u32,
    /// `"a"` or `"b"`.
    pub variant: String,
    /// Optimiser steps taken.
    pub step: u64,
    /// Current epoch.
    pub epoch: u64,
    /// Position of the training sample stream.
    pub stream: StreamPosition,
    /// RNG state.
    pub rng: RngState,
    /// Learning-rate scheduler.
    pub scheduler: SchedulerState,
    /// Best validation metric so far.
    pub best: Option<BestMetric>,
    /// The latest validation.
    pub last_val: Option<ValMetrics>,
    /// Training samples consumed.
    pub samples: u64,
    /// Training wall time over all invocations, seconds.
    pub wall_s: f64,
}

/// `RUN/checkpoints/NAME`.
pub fn checkpoint_dir(run: &Path, name: &str) -> PathBuf {
    run.join(CHECKPOINTS_DIR).join(name)
}

fn fsync_file(path: &Path) -> Result<()> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| TrainError::io(path, e))
}

fn fsync_dir(path: &Path) -> Result<()> {
    // Directories can be opened read-only and synced on Unix; elsewhere this is best effort.
    match File::open(path) {
        Ok(f) => f.sync_all().or(Ok(())),
        Err(e) => Err(TrainError::io(path, e)),
    }
}

/// Write `bytes` to `path` atomically (temporary file in the same folder, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = File::create(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| TrainError::io(&tmp, e))?;
    f.sync_all().map_err(|e| TrainError::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| TrainError::io(path, e))?;
    fsync_dir(dir)
}

/// Restore `checkpoints/.NAME.old` if a crash left it in place of `NAME`, and drop a stale
/// `.NAME.tmp`.
pub fn recover(run: &Path, name: &str) -> Result<()> {
    let dir = run.join(CHECKPOINTS_DIR);
    let target = dir.join(name);
    let old = dir.join(format!(".{name}.old"));
    let tmp = dir.join(format!(".{name}.tmp"));
    if !target.exists() && old.exists() {
        std::fs::rename(&old, &target).map_err(|e| TrainError::io(&old, e))?;
    }
    for stale in [old, tmp] {
        if stale.exists() {
            std::fs::remove_dir_all(&stale).map_err(|e| TrainError::io(&stale, e))?;
        }
    }
    Ok(())
}

/// Write checkpoint `NAME` of run `run` atomically.
pub(crate) fn write_checkpoint(
    run: &Path,
    name: &str,
    net: &TrainedNetwork,
    optim: &ModuleOptimizer,
    state: &CheckpointState,
) -> Result<()> {
    let dir = run.join(CHECKPOINTS_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
    let tmp = dir.join(format!(".{name}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    let model_path = tmp.join(MODEL_FILE);
    net.save(&model_path)?;
    fsync_file(&model_path)?;
    let opt_path = tmp.join(OPTIMIZER_FILE);
    let bytes = optim
        .into_bytes()
        .map_err(|e| TrainError::ckpt(&opt_path, format!("cannot serialise the optimizer: {e}")))?;
    write_file_synced(&opt_path, &bytes)?;
    let state_path = tmp.join(STATE_FILE);
    let json = serde_json::to_vec_pretty(state)
        .map_err(|e| TrainError::ckpt(&state_path, e.to_string()))?;
    write_file_synced(&state_path, &json)?;
    fsync_dir(&tmp)?;
    let target = dir.join(name);
    let old = dir.join(format!(".{name}.old"));
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
    }
    if target.exists() {
        std::fs::rename(&target, &old).map_err(|e| TrainError::io(&target, e))?;
    }
    std::fs::rename(&tmp, &target).map_err(|e| TrainError::io(&target, e))?;
    fsync_dir(&dir)?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
    }
    Ok(())
}

fn write_file_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = File::create(path).map_err(|e| TrainError::io(path, e))?;
    f.write_all(bytes).map_err(|e| TrainError::io(path, e))?;
    f.sync_all().map_err(|e| TrainError::io(path, e))
}

/// Read a checkpoint's `state.json`.
pub fn read_state(ckpt: &Path) -> Result<CheckpointState> {
    let p = ckpt.join(STATE_FILE);
    let text = std::fs::read_to_string(&p).map_err(|e| TrainError::io(&p, e))?;
    let s: CheckpointState = serde_json::from_str(&text)
        .map_err(|e| TrainError::ckpt(&p, format!("not a checkpoint state: {e}")))?;
    if s.format != STATE_FORMAT {
        return Err(TrainError::ckpt(
            &p,
            format!(
                "state format {} (this build reads {STATE_FORMAT})",
                s.format
            ),
        ));
    }
    Ok(s)
}

/// Load the optimizer state of a checkpoint into `optim`.
pub(crate) fn read_optimizer(ckpt: &Path, optim: ModuleOptimizer) -> Result<ModuleOptimizer> {
    let p = ckpt.join(OPTIMIZER_FILE);
    if !p.is_file() {
        return Err(TrainError::ckpt(ckpt, format!("missing {OPTIMIZER_FILE}")));
    }
    optim
        .load(&p)
        .map_err(|e| TrainError::ckpt(&p, format!("cannot read the optimizer state: {e}")))
}
