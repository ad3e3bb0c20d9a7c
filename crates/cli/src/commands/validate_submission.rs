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
}

pub fn run(args: Args) -> Result<()> {
    let config = super::evaluate::metrics_config(args.metrics_config.as_ref())?;
    let report = metrics::validate_submission(&args.scenarios, &args.submission, &config)?;
    crate::output::print(&report.to_text())?;
    if !report.is_valid() {
        bail!(
            "{}: {} error(s); the submission would be rejected",
            args.submission.display(),
            report.error_count()
        );
    }
    Ok(())
}
