//! Turning `--checkpoint` (a training run, a checkpoint folder, or reference weights) into a
//! [`predict::Predictor`], and reading `--data` into scenes chunk by chunk.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use features::a::tokens::TokenOptions;
use scene::Scenario;

use crate::datasets::{Input, for_each_scenario};

/// The arguments of every command that runs a trained or imported network on scenes.
#[derive(clap::Args, Debug)]
pub struct NetworkArgs {
    /// A training run folder, a checkpoint folder, or a reference weights file.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Model configuration for a bare weights file: `paper-a`, `tra-dec-b` or a model TOML.
    #[arg(long)]
    pub model: Option<String>,
    /// Scenes: WOMD Scenario / tf.Example shards (files, directories, globs) or AV2 folders.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Samples per forward.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// Device: cpu, cuda:N, vulkan:N or vulkan:cpu (Vulkan's software CPU adapter; GPU kinds
    /// need a build with `--features model/cuda` or `model/vulkan`); default
    /// $REDMOTION_DEVICE, else cpu.
    #[arg(long)]
    pub device: Option<model::device::DeviceSpec>,
    /// Float type of the network: f32 (the reference's), bf16 or f16 (weights, inputs and
    /// activations; outputs read back as f32). Reduced precision is for GPUs; on the CPU it
    /// is slower than f32.
    #[arg(long, default_value = "f32")]
    pub precision: model::precision::Precision,
}

impl NetworkArgs {
    /// The predictor of `--checkpoint` (see [`load_predictor`]).
    pub fn load(&self) -> Result<Box<dyn predict::Predictor>> {
        load_predictor(
            &self.checkpoint,
            self.model.as_deref(),
            self.batch_size,
            device_or_env(self.device)?,
            self.precision,
        )
    }
}

/// `--device` when given, else [`model::device::DEVICE_ENV`], else the CPU.
pub fn device_or_env(
    device: Option<model::device::DeviceSpec>,
) -> Result<model::device::DeviceSpec> {
    match device {
        Some(d) => Ok(d),
        None => Ok(model::device::DeviceSpec::from_env()?),
    }
}

/// A network loaded from `path`. `preset` names the model configuration of a bare weights file
/// (`paper-a`, `tra-dec-b`, or a model TOML path).
pub fn load_predictor(
    path: &Path,
    preset: Option<&str>,
    batch_size: usize,
    device: model::device::DeviceSpec,
    precision: model::precision::Precision,
) -> Result<Box<dyn predict::Predictor>> {
    use burn::module::Module;
    use model::precision::cast_float_params;
    // First: the device's default float type can only be set before its first tensor.
    let dev = model::precision::device_in(device, precision)?;
    let config = match preset {
        Some(p) if Path::new(p).is_file() => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {p}"))?;
            Some(model::ModelConfig::from_toml(&text)?)
        }
        Some(p) => Some(model::ModelConfig::preset(p)?),
        None => None,
    };
    let loaded = train::load_model(path, config.as_ref())
        .with_context(|| format!("loading the network from {}", path.display()))?;
    // Token options as the run trained with them; the reference's for imported weights.
    let tokens = run_token_options(path)?.unwrap_or_default();
    match loaded {
        train::LoadedModel::A { model, .. } => Ok(Box::new(predict::ModelAPredictor::new(
            cast_float_params(model.to_device(&dev), precision),
            tokens,
            batch_size,
            dev,
        ))),
        train::LoadedModel::Baseline { model, .. } => {
            Ok(Box::new(predict::ModelAPredictor::with_network(
                predict::model_a::ANetwork::Baseline(cast_float_params(
                    model.to_device(&dev),
                    precision,
                )),
                tokens,
                batch_size,
                dev,
            )))
        }
        // The reference's submission chain: 8 targets per scene, MPA rescoring on.
        train::LoadedModel::B { model, .. } => Ok(Box::new(predict::ModelBPredictor::new(
            cast_float_params(model.to_device(&dev), precision),
            scenes_per_forward(batch_size),
            true,
            dev,
        ))),
    }
}

/// Scenes per variant-B forward for `batch_size` samples: each scene brings
/// [`features::b::preprocess::N_TARGET`] target samples.
pub fn scenes_per_forward(batch_size: usize) -> usize {
    (batch_size / features::b::preprocess::N_TARGET).max(1)
}

/// The variant-A token options of the run that `path` belongs to (a run folder or one of its
/// checkpoint folders); `None` for weights outside a run (imported reference weights).
fn run_token_options(path: &Path) -> Result<Option<TokenOptions>> {
    let run = if path.join("config.toml").is_file() {
        path.to_path_buf()
    } else {
        match path.parent().and_then(Path::parent) {
            Some(run) if run.join("config.toml").is_file() => run.to_path_buf(),
            _ => return Ok(None),
        }
    };
    // A run whose configuration cannot be read is an error, not the reference's defaults:
    // the network would see other tokens than it trained on.
    let cfg = train::run::run_config(&run)
        .with_context(|| format!("reading the run configuration of {}", run.display()))?;
    Ok(Some(train::data::a_options(&cfg.data).tokens))
}

/// Calls `f` with chunks of at most `chunk` scenes of all `inputs`, streaming. A chunk never
/// spans two TFRecord files, so that a file's forecasts are computed in the same batches
/// whichever job shard reads it (sharded and unsharded runs give the same numbers); AV2
/// folders (one scene each) are chunked together.
pub fn for_each_chunk(
    inputs: &[Input],
    chunk: usize,
    mut f: impl FnMut(&[Scenario]) -> Result<()>,
) -> Result<()> {
    let mut buf = Vec::with_capacity(chunk);
    for input in inputs {
        for_each_scenario(input, false, |s| {
            buf.push(s);
            if buf.len() == chunk {
                f(&buf)?;
                buf.clear();
            }
            Ok(())
        })
        .with_context(|| format!("reading {}", input.path.display()))?;
        if input.kind != crate::datasets::InputKind::Av2 && !buf.is_empty() {
            f(&buf)?;
            buf.clear();
        }
    }
    if !buf.is_empty() {
        f(&buf)?;
    }
    Ok(())
}

/// Number of scenes in `inputs` (one quick pass; AV2 folders count one each).
pub fn count_scenes(inputs: &[Input]) -> Result<u64> {
    let mut n = 0u64;
    for input in inputs {
        match input.kind {
            crate::datasets::InputKind::Av2 => n += 1,
            _ => {
                for r in scene::tfrecord::RecordReader::open(&input.path)?.only(input.records) {
                    r?;
                    n += 1;
                }
            }
        }
    }
    Ok(n)
}
