//! `redmotion features`: model inputs as safetensors, with the reference fixtures' names.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Variant {
    /// Variant A (mlp-dec): DIR/<scenario_id>/agent_obj<id>.safetensors.
    A,
    /// Variant B (tra-dec): DIR/<scenario_id>.packed.safetensors and
    /// DIR/<scenario_id>.inputs.safetensors (eval mode, 8 targets per scene).
    B,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, value_enum)]
    pub variant: Variant,
    /// TFRecords (file, directory or glob) of WOMD v1.0 tf.Examples or WOMD Scenario protos
    /// (detected per file).
    pub input: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the Road Barlow Twins view B drawn with this seed (variant a only).
    #[arg(long)]
    pub augment_seed: Option<u64>,
}

pub fn run(args: Args) -> Result<()> {
    match args.variant {
        Variant::A => {
            let s = features::export::write_features(&args.input, &args.out, args.augment_seed)?;
            crate::output::print(&format!(
                "{} shards, {} scenes, {} samples written to {} ({} scenes without a valid target)\n",
                s.shards,
                s.scenes,
                s.samples,
                args.out.display(),
                s.scenes_without_samples
            ))?;
            Ok(())
        }
        Variant::B => {
            if args.augment_seed.is_some() {
                bail!(
                    "--augment-seed is the Road Barlow Twins view of variant a; variant b has no such view"
                );
            }
            let s = features::export::write_features_b(
                &args.input,
                &args.out,
                &Default::default(),
                &Default::default(),
            )
            .with_context(|| format!("variant b features of {}", args.input.display()))?;
            crate::output::print(&format!(
                "{} shards, {} scenes: {} files written to {}\n",
                s.shards,
                s.scenes,
                s.files.len(),
                args.out.display(),
            ))?;
            Ok(())
        }
    }
}
