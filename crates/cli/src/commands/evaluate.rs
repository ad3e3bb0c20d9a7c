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
    /// Score a WOMD submission even when `validate-submission` finds errors in its predictions
    /// (NaN coordinates, wrong point counts, duplicates, ...), as the official op does. By
    /// default such a submission is refused, as the server refuses it. Header problems (missing
    /// account name, parameter count) only warn either way: they change no score.
    #[arg(long)]
    pub allow_invalid: bool,
}

/// Runs the submission validator before scoring: errors in the predictions stop the evaluation
/// (unless `allow_invalid`), header problems and warnings are printed to stderr.
fn check_womd_submission(args: &Args, config: &metrics::MotionMetricsConfig) -> Result<()> {
    let report = metrics::validate_submission(&args.scenarios, &args.submission, config)?;
    let errors: Vec<String> = report.prediction_errors().map(|p| p.to_string()).collect();
    for p in report.problems.iter().filter(|p| p.kind.is_header()) {
        eprintln!("note: {p} (not scored; the server would need it)");
    }
    if errors.is_empty() {
        return Ok(());
    }
    if args.allow_invalid {
        eprintln!(
            "warning: {}: {} error(s) in the predictions, scored anyway (--allow-invalid); first: {}",
            args.submission.display(),
            errors.len(),
            errors[0]
        );
        return Ok(());
    }
    const SHOWN: usize = 10;
    let mut text = errors
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join("\n  ");
    if errors.len() > SHOWN {
        text.push_str(&format!("\n  ... and {} more", errors.len() - SHOWN));
    }
    anyhow::bail!(
        "{}: {} error(s) in the predictions (see `redmotion validate-submission`); the server \
         would not score it; --allow-invalid scores it anyway:\n  {text}",
        args.submission.display(),
        errors.len()
    )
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
            check_womd_submission(&args, &config)?;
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
