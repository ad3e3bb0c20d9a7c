//! Loading a trained (or imported) network for evaluation and prediction.

use std::path::{Path, PathBuf};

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
}

impl LoadedModel {
    /// The configuration as the tagged [`ModelConfig`].
    pub fn model_config(&self) -> ModelConfig {
        match self {
            LoadedModel::A { config, .. } => ModelConfig::A(config.clone()),
            LoadedModel::B { config, .. } => ModelConfig::B(config.clone()),
        }
    }

    /// The weights file.
    pub fn source(&self) -> &Path {
        match self {
            LoadedModel::A { source, .. } | LoadedModel::B { source, .. } => source,
        }
    }
}

/// Load a run folder (its `best` checkpoint, else `last`), or one checkpoint folder, using the
/// run's `config.toml`. For a bare reference weights file use [`load_model`] with a config.
pub fn load_run_model(path: &Path) -> Result<LoadedModel> {
    load_model(path, None)
}

/// Load a network from a run folder, a checkpoint folder (`RUN/checkpoints/NAME`), or a
/// weights file (`.safetensors` with the reference key names, or a Lightning `.ckpt`).
/// `config` overrides the run's model configuration and is required for a bare weights file
/// (e.g. `ModelConfig::preset("paper-a")` for imported reference weights).
pub fn load_model(path: &Path, config: Option<&ModelConfig>) -> Result<LoadedModel> {
    let (weights, run_config) = if path.is_dir() {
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
    })
}
