//! `redmotion evaluate`: official WOMD or AV2 metrics of a submission.

use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// WOMD Scenario TFRecords + a `MotionChallengeSubmission` (`.binproto`/`.bin` or `.tar.gz`).
    Womd,
    /// AV2 scenario folders + a submission parquet.
    Av2,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Ground truth: WOMD shards (files, directories, globs) or AV2 scenario/split folders.
    #[arg(long, required = true, num_args = 1..)]
    pub scenarios: Vec<PathBuf>,
    /// The submission file.
    #[arg(long)]
    pub submission: PathBuf,
    #[arg(long, value_enum, default_value_t = Format::Womd)]
    pub format: Format,
    /// A `MotionMetricsConfig` text proto (default: the motion challenge config).
    #[arg(long)]
    pub metrics_config: Option<PathBuf>,
    /// Also write the metrics as JSON (the fixture schema) to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The metrics config from `--metrics-config`, or the challenge default.
pub fn metrics_config(path: Option<&PathBuf>) -> Result<metrics::MotionMetricsConfig> {
    match path {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Ok(metrics::MotionMetricsConfig::from_textproto(&text)?)
        }
        None => Ok(metrics::MotionMetricsConfig::challenge()),
    }
}

pub fn run(args: Args) -> Result<()> {
    let (table, json) = match args.format {
        Format::Womd => {
            let config = metrics_config(args.metrics_config.as_ref())?;
            let report = metrics::evaluate_womd(&args.scenarios, &args.submission, &config)?;
            (report.to_table(), report.to_json())
        }
        Format::Av2 => {
            let dirs = av2::find_scenario_dirs(&args.scenarios)?;
            let report = metrics::evaluate_av2(&dirs, &args.submission)?;
            (report.to_table(), report.to_json())
        }
    };
    crate::output::print(&table)?;
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
