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

/// Scores a WOMD submission after the validator (`metrics::evaluate_womd_validated`): header
/// problems are printed as notes, errors in the predictions refuse it unless `allow_invalid`.
fn evaluate_womd(
    args: &Args,
    config: &metrics::MotionMetricsConfig,
) -> Result<metrics::WomdReport> {
    let evaluation = match metrics::evaluate_womd_validated(
        &args.scenarios,
        &args.submission,
        config,
        args.allow_invalid,
    ) {
        Ok(e) => e,
        Err(metrics::MetricsError::InvalidSubmission { report }) => {
            const SHOWN: usize = 10;
            let errors: Vec<String> = report.prediction_errors().map(|p| p.to_string()).collect();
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
                "{}: {} error(s) in the predictions (see `redmotion validate-submission`); the \
                 server would not score it; --allow-invalid scores it anyway:\n  {text}",
                args.submission.display(),
                errors.len()
            )
        }
        Err(e) => return Err(e.into()),
    };
    for p in evaluation
        .validation
        .problems
        .iter()
        .filter(|p| p.kind.is_header())
    {
        eprintln!("note: {p} (not scored; the server would need it)");
    }
    let errors: Vec<String> = evaluation
        .validation
        .prediction_errors()
        .map(|p| p.to_string())
        .collect();
    if let Some(first) = errors.first() {
        eprintln!(
            "warning: {}: {} error(s) in the predictions, scored anyway (--allow-invalid); first: {first}",
            args.submission.display(),
            errors.len(),
        );
    }
    Ok(evaluation.report)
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
            let report = evaluate_womd(&args, &config)?;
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
