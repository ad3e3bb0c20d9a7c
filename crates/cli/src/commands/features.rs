//! `redmotion features`: model inputs as safetensors, with the reference fixtures' names.

use std::path::PathBuf;

use anyhow::{Result, bail};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Variant {
    /// Variant A (mlp-dec): DIR/<scenario_id>/agent_obj<id>.safetensors.
    A,
    /// Variant B (tra-dec): not available yet (packing and feature vectors are open work).
    B,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, value_enum)]
    pub variant: Variant,
    /// WOMD v1.0 tf.Example TFRecords (file, directory or glob).
    pub input: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the Road Barlow Twins view B drawn with this seed.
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
        Variant::B => bail!(
            "variant b features are not implemented yet: the tra-dec packing and feature vectors are open work (issue 4)"
        ),
    }
}
