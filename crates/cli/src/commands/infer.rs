//! `redmotion infer`: run a RedMotion network on input tensors named as the reference forward
//! arguments, and write its outputs under the fixture names.

use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Variant {
    /// Variant A, `RedMotionCrossFusion` (mlp-dec); writes conf_logits, conf_softmax, traj.
    A,
    /// Variant B, tra-dec; writes pred and valid.
    B,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, value_enum)]
    pub variant: Variant,
    /// Reference weights: safetensors, or a Lightning `.ckpt` (variant B).
    #[arg(long)]
    pub weights: PathBuf,
    /// Input tensors (safetensors), named like the fixtures' a-inputs / b-inputs.
    #[arg(long)]
    pub inputs: PathBuf,
    /// Output safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Variant A only: the reference's inverted RED-token mask (NaN where it gives NaN).
    #[arg(long)]
    pub legacy_red_mask: bool,
    /// Device: cpu, cuda:N, vulkan:N or vulkan:cpu (GPU kinds need a build with `--features
    /// model/cuda` or `model/vulkan`); default $REDMOTION_DEVICE, else cpu.
    #[arg(long)]
    pub device: Option<model::device::DeviceSpec>,
    /// Float type of the network: f32 (the reference's), bf16 or f16.
    #[arg(long, default_value = "f32")]
    pub precision: model::precision::Precision,
    /// Also run one training step (train mode, dropout 0, f32, autodiff) on the inputs, which
    /// must hold the ground truth, and write the loss (A: `loss.nll_mean`, B:
    /// `loss.hptr_nll.*`), `gradnorm.<key>` and `grad.<key>` of every parameter (reference
    /// keys) to this safetensors file: the names of the fixtures' a-grads / b-grads.
    #[arg(long)]
    pub grads: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let variant = match args.variant {
        Variant::A => model::infer::Variant::A,
        Variant::B => model::infer::Variant::B,
    };
    if args.grads.is_some() && args.precision != model::precision::Precision::F32 {
        anyhow::bail!("--grads runs the training step in f32 (the reference's); drop --precision");
    }
    let summary = model::infer::run(
        variant,
        &args.weights,
        &args.inputs,
        &args.out,
        args.legacy_red_mask,
        crate::predictors::device_or_env(args.device)?,
        args.precision,
    )?;
    let mut text = format!(
        "{}: {} rows, wrote {}\n",
        args.out.display(),
        summary.rows,
        summary.written.join(", ")
    );
    if !summary.non_finite_rows.is_empty() {
        text.push_str(&format!(
            "warning: non-finite outputs in rows {:?}\n",
            summary.non_finite_rows
        ));
    }
    if let Some(path) = &args.grads {
        let g = model::infer::run_grads(
            variant,
            &args.weights,
            &args.inputs,
            path,
            args.legacy_red_mask,
            crate::predictors::device_or_env(args.device)?,
        )
        .with_context(|| format!("the training step for {}", path.display()))?;
        text.push_str(&format!(
            "{}: loss {}, gradients of {} parameters (total norm {:.6e})\n",
            path.display(),
            g.loss,
            g.parameters,
            g.total_norm
        ));
    }
    crate::output::print(&text)?;
    Ok(())
}
