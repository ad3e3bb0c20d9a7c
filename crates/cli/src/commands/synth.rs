//! `redmotion synth`: write a synthetic world in the WOMD or AV2 format.

use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Format {
    /// WOMD `Scenario` TFRecord shards (91 steps, current step 10).
    Womd,
    /// Argoverse 2 scenario folders (parquet + map JSON; 110 steps, current step 49).
    Av2,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of scenarios.
    #[arg(long, default_value_t = 100)]
    pub scenarios: usize,
    /// Seed: the same seed gives the same bytes, whatever the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, value_enum, default_value_t = Format::Womd)]
    pub format: Format,
    /// Scenarios per WOMD shard.
    #[arg(long, default_value_t = 100)]
    pub shard_size: usize,
    /// World settings as TOML (any subset of the fields of `synth::SynthConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With a shard (see --shard), this task writes its part of the files (whole WOMD files or
    /// AV2 scenarios) into the same folder: together the job's shards write exactly the files
    /// of one unsharded run. Each shard ends with the marker `OUT/.done-<shard>`; a rerun of a
    /// shard with its marker does nothing.
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
}

pub fn run(args: Args) -> Result<()> {
    let shard = args.shard.resolve("synth")?;
    let marker = args.out.join(format!(".done-{}", shard.suffix()));
    if crate::sharding::already_done("synth", shard, &marker) {
        return Ok(());
    }
    let config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?
        }
        None => synth::SynthConfig::default(),
    };
    let format = match args.format {
        Format::Womd => synth::OutputFormat::Womd,
        Format::Av2 => synth::OutputFormat::Av2,
    };
    let mine = synth::shard_scenarios(args.scenarios, format, args.shard_size, shard).len();
    let pb = crate::progress::bar(mine as u64, "synth");
    let summary = synth::write_dataset_shard(
        &config,
        &args.out,
        args.scenarios,
        args.seed,
        format,
        args.shard_size,
        shard,
        |done| pb.set_position(done as u64),
    )?;
    pb.finish_and_clear();
    let text = format!(
        "wrote {} scenarios ({} files) to {}\n  tracks: {} (vehicles {}, pedestrians {}, cyclists {})\n  tracks to predict: {}\n",
        summary.scenarios,
        summary.files.len(),
        summary.out_dir.display(),
        summary.tracks,
        summary.vehicles,
        summary.pedestrians,
        summary.cyclists,
        summary.tracks_to_predict,
    );
    if !shard.is_whole() {
        crate::sharding::write_bytes_atomically(&marker, text.as_bytes())?;
    }
    crate::output::print(&text)?;
    Ok(())
}
