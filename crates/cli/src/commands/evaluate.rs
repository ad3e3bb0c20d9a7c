//! `redmotion evaluate`: official WOMD or AV2 metrics of a submission.

use std::path::PathBuf;

use anyhow::{Context, Result};
use scene::shard::Shard;

use crate::state::ShardState;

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
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
    /// Write the exact partial state of this run (every match and value) for `redmotion
    /// merge-metrics`; sharded, the shard is added to the name (`m.state` ->
    /// `m-00001-of-00004.state`) and a rerun of a shard whose state exists does nothing.
    #[arg(long, value_name = "OUT.state")]
    pub state: Option<PathBuf>,
}

/// Scores (this shard of) a WOMD submission after the validator
/// (`metrics::evaluate_womd_validated_shard`): header problems are printed as notes, errors in
/// the predictions refuse it unless `allow_invalid`.
fn evaluate_womd(
    args: &Args,
    config: &metrics::MotionMetricsConfig,
    shard: Shard,
) -> Result<metrics::WomdPartial> {
    let (part, validation) = match metrics::evaluate_womd_validated_shard(
        &args.scenarios,
        &args.submission,
        config,
        args.allow_invalid,
        shard,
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
    for p in validation.problems.iter().filter(|p| p.kind.is_header()) {
        eprintln!("note: {p} (not scored; the server would need it)");
    }
    let errors: Vec<String> = validation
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
    Ok(part)
}

/// The table and JSON of a whole evaluation (also what `merge-metrics` prints for its shards).
pub fn womd_output(report: &metrics::WomdReport) -> (String, serde_json::Value) {
    (report.to_table(), report.to_json())
}

/// The table and JSON of a whole AV2 evaluation.
pub fn av2_output(report: &metrics::av2_metrics::Av2Report) -> (String, serde_json::Value) {
    let mut table = report.to_table();
    if !table.ends_with('\n') {
        table.push('\n');
    }
    (table, report.to_json())
}

/// The first line of a shard's own table: how much of the submission it scored.
fn shard_heading(shard: Shard, evaluated: usize, unmatched: usize) -> String {
    format!(
        "shard {shard}: {evaluated} scenarios of the submission scored here, {unmatched} left to \
         other shards (merge the --state files with `redmotion merge-metrics`)\n"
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
    let shard = args.shard.resolve("evaluate")?;
    let state_path = args.state.as_ref().map(|p| shard.output_path(p));
    let json_path = args.json.as_ref().map(|p| shard.output_path(p));
    if let Some(p) = &state_path
        && crate::sharding::already_done("evaluate", shard, p)
    {
        return Ok(());
    }
    crate::datasets::say_ground_truth_shard(shard, &args.scenarios, args.format == Format::Av2)?;
    let (state, (table, json)) = match args.format {
        Format::Womd => {
            let config = metrics_config(args.metrics_config.as_ref())?;
            let part = evaluate_womd(&args, &config, shard)?;
            let output = if shard.is_whole() {
                womd_output(&metrics::WomdPartial::merge_all(vec![part.clone()])?)
            } else {
                let own = metrics::WomdReport::from_accumulator(&part.accumulator);
                let heading = shard_heading(shard, part.evaluated.len(), part.unmatched.len());
                (heading + &own.to_table(), own.to_json())
            };
            (ShardState::EvaluateWomd(part), output)
        }
        Format::Av2 => {
            let dirs = av2::find_scenario_dirs(&args.scenarios)?;
            let part = metrics::evaluate_av2_shard(&dirs, &args.submission, shard)?;
            let output = if shard.is_whole() {
                av2_output(&metrics::Av2Partial::merge_all(vec![part.clone()])?)
            } else {
                let own =
                    metrics::av2_metrics::Av2Report::from_scenarios(part.per_scenario.clone());
                let heading = shard_heading(shard, part.evaluated.len(), part.unmatched.len());
                (heading + &own.to_table(), own.to_json())
            };
            (ShardState::EvaluateAv2(part), output)
        }
    };
    crate::output::print(&table)?;
    if let Some(path) = &json_path {
        crate::sharding::write_bytes_atomically(
            path,
            (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
        )?;
    }
    if let Some(path) = &state_path {
        state.write(path)?;
        eprintln!("evaluate: state written to {}", path.display());
    }
    Ok(())
}
