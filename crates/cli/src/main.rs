//! `redmotion`: motion prediction on WOMD and Argoverse 2 with RedMotion, without TensorFlow or
//! Python. Each subcommand lives in its own module under `commands/`.

mod commands;
mod datasets;
mod output;
mod predictors;
mod progress;
mod sharding;
mod state;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// mimalloc instead of glibc malloc: the CPU backend allocates a fresh buffer per tensor op,
/// and glibc serves the large ones with mmap/munmap, so every op page-faults its output in
/// (~9 % of a model-A forward in a profile); mimalloc keeps freed pages for reuse.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay` (entry 15 of `mi_option_e` in mimalloc v3's `mimalloc.h`, which
/// libmimalloc-sys has no constant for).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Keeps freed pages committed instead of returning them to the OS after mimalloc's purge
/// delay. A training step frees and re-allocates the same large activation buffers every
/// step; with purging, the kernel zeroes each re-faulted page again (`clear_page_erms` was a
/// quarter of a variant-B demo step in a profile) and `demo --variant b` trained 27 % slower.
/// The cost: the process keeps its peak memory until it exits. A user's
/// `MIMALLOC_PURGE_DELAY` wins.
fn keep_freed_pages() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets one of mimalloc's runtime options (a plain integer store, valid at any
        // time); the allocator reads it on its next purge.
        #[allow(unsafe_code)]
        unsafe {
            libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1)
        }
    }
}

/// RedMotion motion prediction: exact WOMD/AV2 readers, features, networks and metrics.
#[derive(Parser, Debug)]
#[command(name = "redmotion", version, about, long_about = None, propagate_version = true)]
struct Cli {
    /// Log filter (e.g. `info`, `debug`, `scene=trace`); also read from RUST_LOG.
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Count scenarios, tracks, map features and tracks to predict in data files.
    ///
    /// Accepts WOMD Scenario TFRecords, WOMD v1.0 tf.Example TFRecords (detected from the first
    /// record), AV2 scenario folders or split folders, directories and glob patterns.
    Inspect(commands::inspect::Args),
    /// Generate a synthetic world (roads, signals, traffic) as WOMD shards or AV2 folders.
    Synth(commands::synth::Args),
    /// Official WOMD (or AV2) metrics of a submission against ground truth: a leaderboard-style
    /// table of the 9 breakdowns and their mean, optionally JSON.
    Evaluate(commands::evaluate::Args),
    /// Check a WOMD submission: every object present once, 16 points, at most 6 trajectories,
    /// finite values, valid confidences, header set. Non-zero exit on any error.
    ValidateSubmission(commands::validate_submission::Args),
    /// Agent-centric model inputs as safetensors (the reference fixtures' names and layout).
    Features(commands::features::Args),
    /// Run a RedMotion network on input tensors and write its outputs (compare with the reference).
    Infer(commands::infer::Args),
    /// Inference latency of both networks on CPU (median, spread, peak memory, GFLOP/s).
    Bench(commands::bench::Args),
    /// Benchmark metrics of a trained or imported network on a dataset (WOMD or AV2), optionally
    /// beside the constant-velocity baseline.
    Eval(commands::eval::Args),
    /// A challenge submission from a trained or imported network (WOMD .binproto/.tar.gz, AV2
    /// parquet), world frame, validated before the command succeeds.
    Predict(commands::predict::Args),
    /// The main job: synthetic world -> train a small RedMotion on CPU -> held-out WOMD metrics
    /// against the constant-velocity baseline -> pictures -> report.json.
    Demo(commands::demo::Args),
    /// Train a RedMotion network on CPU (AdamW, schedules, validation, atomic checkpoints), or
    /// continue a run exactly with --resume.
    Train(commands::train::Args),
    /// Road Barlow Twins pre-training of model A (mean-ag, learned-ag, env-traj, red-mae), or
    /// PreTraM / Traj-MAE / GraphDINO on the baseline, with checkpoints and exact resume;
    /// fine-tune with `train --init-from RUN`.
    Pretrain(commands::pretrain::Args),
    /// Reproducible experiments of the paper on the synthetic world (label-efficiency: Table 1).
    Experiment(commands::experiment::Args),
    /// Draw one scenario top-down (PNG or SVG): map, agents, past, ground-truth future and
    /// predicted modes coloured by confidence, with legend and scale bar.
    Render(commands::render::Args),
    /// The report of a sharded `evaluate` or `eval` from its shards' `--state` files,
    /// bit-identical to one process over all the data.
    MergeMetrics(commands::merge_metrics::Args),
    /// The upload of a sharded `predict`: WOMD shards packed into one .tar.gz (a member per
    /// shard, one header), AV2 parquet shards concatenated.
    MergeSubmission(commands::merge_submission::Args),
}

fn main() -> std::process::ExitCode {
    keep_freed_pages();
    let cli = Cli::parse();
    let filter = std::env::var("RUST_LOG").unwrap_or_else(|_| cli.log.clone());
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(filter))
        .with_writer(std::io::stderr)
        .init();
    match run(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes in one line, each text once: the library errors name their cause
/// in their own message (so that `to_string()` is complete), which `{:#}` would repeat.
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

fn run(command: Command) -> Result<()> {
    match command {
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Synth(args) => commands::synth::run(args),
        Command::Evaluate(args) => commands::evaluate::run(args),
        Command::ValidateSubmission(args) => commands::validate_submission::run(args),
        Command::Features(args) => commands::features::run(args),
        Command::Infer(args) => commands::infer::run(args),
        Command::Bench(args) => commands::bench::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Predict(args) => commands::predict::run(args),
        Command::Demo(args) => commands::demo::run(args),
        Command::Train(args) => commands::train::run(args),
        Command::Pretrain(args) => commands::pretrain::run(args),
        Command::Experiment(args) => commands::experiment::run(args),
        Command::Render(args) => commands::render::run(args),
        Command::MergeMetrics(args) => commands::merge_metrics::run(args),
        Command::MergeSubmission(args) => commands::merge_submission::run(args),
    }
}

#[cfg(test)]
mod tests {
    use super::error_text;

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let scene = scene::SceneError::Io {
            path: "a.tfrecord".into(),
            source: io,
        };
        let e = anyhow::Error::new(scene).context("reading the ground truth");
        assert_eq!(
            error_text(&e),
            "reading the ground truth: a.tfrecord: No such file"
        );
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_text(&plain), "outer: inner");
    }
}
