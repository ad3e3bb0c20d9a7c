//! `redmotion validate-submission`: check a WOMD submission before uploading it.

use std::path::PathBuf;

use anyhow::{Result, bail};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Ground truth WOMD Scenario shards (files, directories, globs) of the split submitted for.
    #[arg(long, required = true, num_args = 1..)]
    pub scenarios: Vec<PathBuf>,
    /// A `MotionMetricsConfig` text proto (default: the motion challenge config).
    #[arg(long)]
    pub metrics_config: Option<PathBuf>,
    /// The submission (`.binproto`/`.bin` or `.tar.gz`).
    pub submission: PathBuf,
    /// Check against one shard of the ground truth: the submission's scenarios in that shard
    /// (those of other shards are left to them; only an unsharded run finds a scenario that is
    /// in no shard).
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
}

pub fn run(args: Args) -> Result<()> {
    let config = super::evaluate::metrics_config(args.metrics_config.as_ref())?;
    let shard = args.shard.resolve("validate-submission")?;
    crate::datasets::say_ground_truth_shard(shard, &args.scenarios, false)?;
    let report =
        metrics::validate_submission_shard(&args.scenarios, &args.submission, &config, shard)?;
    crate::output::print(&report.to_text())?;
    if !report.is_valid() {
        bail!(
            "{}: {} error(s){}; the submission would be rejected",
            args.submission.display(),
            report.error_count(),
            if shard.is_whole() {
                String::new()
            } else {
                format!(" in shard {shard}")
            }
        );
    }
    Ok(())
}
