//! `redmotion infer`: run a RedMotion network on input tensors named as the reference forward
//! arguments, and write its outputs under the fixture names.

use std::path::PathBuf;

use anyhow::Result;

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
}

pub fn run(args: Args) -> Result<()> {
    let variant = match args.variant {
        Variant::A => model::infer::Variant::A,
        Variant::B => model::infer::Variant::B,
    };
    let summary = model::infer::run(
        variant,
        &args.weights,
        &args.inputs,
        &args.out,
        args.legacy_red_mask,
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
    crate::output::print(&text)?;
    Ok(())
}
