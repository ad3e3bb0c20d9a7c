//! The partial state a shard of `evaluate` or `eval` writes with `--state`, and that
//! `merge-metrics` combines: every match and value of the shard (not averages), so that the
//! merged report is bit-identical to one process over all the data.
//!
//! File layout: the magic line `redmotion-shard-state`, a format version (u32, little endian),
//! then the [`ShardState`] in postcard encoding.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use metrics::{Av2Partial, WomdPartial};
use predict::evaluate::EvaluationState;
use scene::shard::Shard;

const MAGIC: &[u8] = b"redmotion-shard-state\n";
const VERSION: u32 = 1;

/// The state of one shard of `eval`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalPartial {
    pub shard: Shard,
    /// The predictor's name and where it was loaded from (shards of one job agree on both).
    pub predictor: String,
    pub checkpoint: PathBuf,
    pub model: EvaluationState,
    /// The constant-velocity baseline's evaluation (with `--baseline`).
    pub baseline: Option<EvaluationState>,
    /// Objects the network could not take, forecast by the constant-velocity fallback.
    pub fallbacks: usize,
}

/// What one shard wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ShardState {
    /// `evaluate --format womd`.
    EvaluateWomd(WomdPartial),
    /// `evaluate --format av2`.
    EvaluateAv2(Av2Partial),
    /// `eval`.
    Eval(Box<EvalPartial>),
}

impl ShardState {
    pub fn shard(&self) -> Shard {
        match self {
            ShardState::EvaluateWomd(p) => p.shard,
            ShardState::EvaluateAv2(p) => p.shard,
            ShardState::Eval(p) => p.shard,
        }
    }

    /// The command (and format) that wrote it.
    pub fn kind(&self) -> &'static str {
        match self {
            ShardState::EvaluateWomd(_) => "evaluate --format womd",
            ShardState::EvaluateAv2(_) => "evaluate --format av2",
            ShardState::Eval(_) => "eval",
        }
    }

    /// Writes the state atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&VERSION.to_le_bytes());
        bytes.extend(postcard::to_stdvec(self).context("encoding the shard state")?);
        crate::sharding::write_bytes_atomically(path, &bytes)
    }

    /// Reads a state written by [`ShardState::write`].
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let Some(rest) = bytes.strip_prefix(MAGIC) else {
            bail!(
                "{}: not a redmotion shard state (written by `evaluate --state` or `eval --state`)",
                path.display()
            );
        };
        let (version, body) = rest.split_at_checked(4).with_context(|| {
            format!(
                "{}: truncated shard state (no format version)",
                path.display()
            )
        })?;
        let version = u32::from_le_bytes(version.try_into().expect("4 bytes"));
        if version != VERSION {
            bail!(
                "{}: shard state format {version}; this redmotion reads format {VERSION}",
                path.display()
            );
        }
        postcard::from_bytes(body)
            .with_context(|| format!("{}: damaged shard state", path.display()))
    }
}

/// Reads the states of one job and checks that they are its shards 0..N-1, each once, written
/// by the same kind of command.
pub fn read_job(paths: &[PathBuf]) -> Result<Vec<ShardState>> {
    if paths.is_empty() {
        bail!("no shard state given");
    }
    let states: Vec<ShardState> = paths
        .iter()
        .map(|p| ShardState::read(p))
        .collect::<Result<_>>()?;
    let first = &states[0];
    let count = first.shard().count;
    let mut owner: Vec<Option<&Path>> = vec![None; count];
    for (state, path) in states.iter().zip(paths) {
        if state.kind() != first.kind() {
            bail!(
                "{} was written by `{}`, {} by `{}`: states of different commands do not merge",
                path.display(),
                state.kind(),
                paths[0].display(),
                first.kind()
            );
        }
        let s = state.shard();
        if s.count != count {
            bail!(
                "{} is shard {s}, {} is of {count} shards: states of different jobs do not merge",
                path.display(),
                paths[0].display()
            );
        }
        if let Some(other) = owner[s.index] {
            bail!(
                "shard {s} given twice: {} and {}",
                other.display(),
                path.display()
            );
        }
        owner[s.index] = Some(path);
    }
    let missing: Vec<String> = owner
        .iter()
        .enumerate()
        .filter(|(_, o)| o.is_none())
        .map(|(i, _)| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "missing shard state(s) {}: the merged metrics would cover only part of the data \
             (rerun the missing shards; finished ones are skipped)",
            missing.join(", ")
        );
    }
    Ok(states)
}
