//! Loading a trained (or imported) network for evaluation and prediction.

use std::path::{Path, PathBuf};

use model::baseline::{BaselineConfig, BaselineModel};
use model::{ModelAConfig, ModelBConfig, ModelConfig, RedMotionA, RedMotionB};

use crate::checkpoint::{BEST, CONFIG_FILE, LAST, MODEL_FILE, checkpoint_dir, recover};
use crate::config::TrainConfig;
use crate::error::{Result, TrainError};

/// A network with its configuration, on the CPU device without autodiff.
#[derive(Debug, Clone)]
// One value per run (not stored in bulk), so the size difference of the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum LoadedModel {
    /// Variant A.
    A {
        /// The network.
        model: RedMotionA,
        /// Its configuration.
        config: ModelAConfig,
        /// The weights file it came from.
        source: PathBuf,
    },
    /// Variant B.
    B {
        /// The network.
        model: RedMotionB,
        /// Its configuration.
        config: ModelBConfig,
        /// The weights file it came from.
        source: PathBuf,
    },
    /// The RedMotion baseline.
    Baseline {
        /// The network.
        model: BaselineModel,
        /// Its configuration.
        config: BaselineConfig,
        /// The weights file it came from.
        source: PathBuf,
    },
}

impl LoadedModel {
    /// The configuration as the tagged [`ModelConfig`].
    pub fn model_config(&self) -> ModelConfig {
        match self {
            LoadedModel::A { config, .. } => ModelConfig::A(config.clone()),
            LoadedModel::B { config, .. } => ModelConfig::B(config.clone()),
            LoadedModel::Baseline { config, .. } => ModelConfig::Baseline(config.clone()),
        }
    }

    /// The weights file.
    pub fn source(&self) -> &Path {
        match self {
            LoadedModel::A { source, .. }
            | LoadedModel::B { source, .. }
            | LoadedModel::Baseline { source, .. } => source,
        }
    }
}

/// Load a run folder (its `best` checkpoint, else `last`), or one checkpoint folder, using the
/// run's `config.toml`. For a bare reference weights file use [`load_model`] with a config.
pub fn load_run_model(path: &Path) -> Result<LoadedModel> {
    load_model(path, None)
}

/// The weights file behind `path` (a run folder: best, else last checkpoint; a checkpoint
/// folder; or a file) and the run configuration beside it, when there is one.
pub fn resolve_weights(path: &Path) -> Result<(PathBuf, Option<PathBuf>)> {
    let found = if path.is_dir() {
        if path.join(CONFIG_FILE).is_file() {
            for name in [BEST, LAST] {
                recover(path, name)?;
            }
            let best = checkpoint_dir(path, BEST).join(MODEL_FILE);
            let last = checkpoint_dir(path, LAST).join(MODEL_FILE);
            let w = if best.is_file() {
                best
            } else if last.is_file() {
                last
            } else {
                return Err(TrainError::ckpt(
                    path,
                    "run folder without a checkpoint (checkpoints/best or checkpoints/last)",
                ));
            };
            (w, Some(path.join(CONFIG_FILE)))
        } else if path.join(MODEL_FILE).is_file() {
            let cfg = path
                .parent()
                .and_then(|p| p.parent())
                .map(|run| run.join(CONFIG_FILE))
                .filter(|p| p.is_file());
            (path.join(MODEL_FILE), cfg)
        } else {
            return Err(TrainError::ckpt(
                path,
                format!(
                    "neither a run folder ({CONFIG_FILE}) nor a checkpoint folder ({MODEL_FILE})"
                ),
            ));
        }
    } else if path.is_file() {
        (path.to_path_buf(), None)
    } else {
        return Err(TrainError::ckpt(path, "no such file or folder"));
    };
    Ok(found)
}

/// Load a network from a run folder, a checkpoint folder (`RUN/checkpoints/NAME`), or a
/// weights file (`.safetensors` with the reference key names, or a Lightning `.ckpt`).
/// `config` overrides the run's model configuration and is required for a bare weights file
/// (e.g. `ModelConfig::preset("paper-a")` for imported reference weights).
pub fn load_model(path: &Path, config: Option<&ModelConfig>) -> Result<LoadedModel> {
    let (weights, run_config) = resolve_weights(path)?;
    let model_config = match (config, run_config) {
        (Some(c), _) => c.clone(),
        (None, Some(p)) => {
            let text = std::fs::read_to_string(&p).map_err(|e| TrainError::io(&p, e))?;
            TrainConfig::from_toml(&text)
                .map_err(|e| TrainError::ckpt(&p, e.to_string()))?
                .model
        }
        (None, None) => {
            return Err(TrainError::ckpt(
                &weights,
                "a weights file needs a model configuration (a preset such as paper-a or \
                 tra-dec-b, or a model TOML)",
            ));
        }
    };
    let device = model::cpu();
    Ok(match model_config {
        ModelConfig::A(c) => LoadedModel::A {
            model: RedMotionA::load(&c, &weights, &device)?,
            config: c,
            source: weights,
        },
        ModelConfig::B(c) => LoadedModel::B {
            model: RedMotionB::load(&c, &weights, &device)?,
            config: c,
            source: weights,
        },
        ModelConfig::Baseline(c) => LoadedModel::Baseline {
            model: BaselineModel::load(&c, &weights, &device)?,
            config: c,
            source: weights,
        },
    })
}

/// What [`init_from`] copied.
#[derive(Debug, Clone, PartialEq)]
pub struct InitReport {
    /// The weights file read.
    pub source: PathBuf,
    /// Tensors taken from it.
    pub copied: usize,
    /// Motion-head tensors left at their fresh initialisation.
    pub head_kept: usize,
    /// Tensors of the network that the file lacks (left fresh).
    pub missing: Vec<String>,
    /// Tensors of the file that the network lacks (ignored).
    pub unused: Vec<String>,
}

impl std::fmt::Display for InitReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "initialised from {}: {} tensors copied, {} motion-head tensors fresh",
            self.source.display(),
            self.copied,
            self.head_kept
        )?;
        if !self.missing.is_empty() {
            write!(
                f,
                ", {} not in the file (fresh: {})",
                self.missing.len(),
                self.missing.join(", ")
            )?;
        }
        if !self.unused.is_empty() {
            write!(
                f,
                ", {} of the file unused ({})",
                self.unused.len(),
                self.unused.join(", ")
            )?;
        }
        Ok(())
    }
}

/// Key prefix of the motion head, the part fine-tuning never takes from pre-training.
pub const MOTION_HEAD_PREFIX: &str = "motion_head";

/// Copy every tensor of the pre-trained weights at `from` (see [`resolve_weights`]) into `net`
/// except the motion head (`motion_head.*`), like the reference's non-strict
/// `load_state_dict` for fine-tuning. Tensors the file lacks stay freshly initialised and are
/// reported; a tensor of another shape, or a file that shares no tensor with the network, is
/// an error.
pub fn init_from(
    net: crate::net::TrainedNetwork,
    config: &ModelConfig,
    from: &Path,
    device: &model::Device,
) -> Result<(crate::net::TrainedNetwork, InitReport)> {
    use crate::net::TrainedNetwork;
    let (weights, _) = resolve_weights(from)?;
    let file = model::TensorMap::read_weights(&weights)?;
    let mut map = match &net {
        TrainedNetwork::A(m) => m.to_tensors(),
        TrainedNetwork::B(m) => m.to_tensors(),
        TrainedNetwork::Baseline(m) => m.to_tensors(),
    };
    let mut report = InitReport {
        source: weights.clone(),
        copied: 0,
        head_kept: 0,
        missing: Vec::new(),
        unused: Vec::new(),
    };
    let mut mismatched = Vec::new();
    for (key, fresh) in map.tensors.iter_mut() {
        if key.starts_with(MOTION_HEAD_PREFIX) {
            report.head_kept += 1;
            continue;
        }
        match file.get(key) {
            Some(t) if t.shape == fresh.shape => {
                *fresh = t.clone();
                report.copied += 1;
            }
            Some(t) => mismatched.push(format!(
                "{key}: file {:?}, network {:?}",
                t.shape, fresh.shape
            )),
            None => report.missing.push(key.clone()),
        }
    }
    report.unused = file
        .tensors
        .keys()
        .filter(|k| !k.starts_with(MOTION_HEAD_PREFIX) && !map.tensors.contains_key(*k))
        .cloned()
        .collect();
    if !mismatched.is_empty() {
        return Err(TrainError::ckpt(
            &weights,
            format!(
                "tensors of another shape than the network's: {}",
                mismatched.join("; ")
            ),
        ));
    }
    if report.copied == 0 {
        return Err(TrainError::ckpt(
            &weights,
            "shares no tensor with the network (another variant or model size?)",
        ));
    }
    let net = match config {
        ModelConfig::A(c) => TrainedNetwork::A(crate::net::renumber(RedMotionA::from_tensors(
            c, &map, device,
        )?)),
        ModelConfig::B(c) => TrainedNetwork::B(crate::net::renumber(RedMotionB::from_tensors(
            c, &map, device,
        )?)),
        ModelConfig::Baseline(c) => TrainedNetwork::Baseline(crate::net::renumber(
            BaselineModel::from_tensors(c, &map, device)?,
        )),
    };
    Ok((net, report))
}
