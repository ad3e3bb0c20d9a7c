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
    /// With a shard (see --shard), the shards of a job write disjoint files into the same
    /// folder, each shard ends with the marker `OUT/.done-<shard>` and a rerun of a shard
    /// with its marker does nothing.
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
}

pub fn run(args: Args) -> Result<()> {
    let shard = args.shard.resolve("features")?;
    let marker = args.out.join(format!(".done-{}", shard.suffix()));
    if crate::sharding::already_done("features", shard, &marker) {
        return Ok(());
    }
    let text = match args.variant {
        Variant::A => {
            let options = features::a::sample::AOptions {
                augment_seed: args.augment_seed,
                ..Default::default()
            };
            let s =
                features::export::write_features_a_shard(&args.input, &args.out, &options, shard)?;
            format!(
                "{} shards, {} scenes, {} samples written to {} ({} scenes without a valid target)\n",
                s.shards,
                s.scenes,
                s.samples,
                args.out.display(),
                s.scenes_without_samples
            )
        }
        Variant::B => {
            if args.augment_seed.is_some() {
                bail!(
                    "--augment-seed is the Road Barlow Twins view of variant a; variant b has no such view"
                );
            }
            let s = features::export::write_features_b_shard(
                &args.input,
                &args.out,
                &Default::default(),
                &Default::default(),
                shard,
            )
            .with_context(|| format!("variant b features of {}", args.input.display()))?;
            format!(
                "{} shards, {} scenes: {} files written to {}\n",
                s.shards,
                s.scenes,
                s.files.len(),
                args.out.display(),
            )
        }
    };
    if !shard.is_whole() {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        crate::sharding::write_bytes_atomically(&marker, text.as_bytes())?;
    }
    crate::output::print(&text)?;
    Ok(())
}
