//! `redmotion bench`: inference latency of both networks on this machine's CPU (or a GPU with
//! `--device`).

use anyhow::{Context, Result};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Agent counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,8,64")]
    pub agents: Vec<usize>,
    /// Variants to measure (a, b).
    #[arg(long, value_delimiter = ',', default_value = "a,b")]
    pub variants: Vec<String>,
    /// Timed runs per configuration (the median is reported).
    #[arg(long, default_value_t = 11)]
    pub runs: usize,
    /// Timed runs for 64 or more agents.
    #[arg(long, default_value_t = 7)]
    pub runs_large: usize,
    /// Inferences per timed run (a run counts its time divided by this).
    #[arg(long, default_value_t = 1)]
    pub loops: usize,
    /// The paper's latency protocol: 7 runs of 10 loops for every agent count (overrides
    /// --runs, --runs-large and --loops); compare mean_ms ± std_ms with paper_A100_ms.
    #[arg(long)]
    pub paper: bool,
    /// Device: cpu, cuda:N, vulkan:N or vulkan:cpu (Vulkan's software CPU adapter; GPU kinds
    /// need a build with `--features model/cuda` or `model/vulkan`); default
    /// $REDMOTION_DEVICE, else cpu.
    #[arg(long, conflicts_with = "devices")]
    pub device: Option<model::device::DeviceSpec>,
    /// Inference float type: f32, bf16 or f16 (weights and activations).
    #[arg(long, default_value = "f32", conflicts_with = "train")]
    pub precision: model::precision::Precision,
    /// Measure training instead of inference: optimiser steps (forward, loss, backward,
    /// clipping, AdamW) of the paper presets (`paper-a` for a, `tra-dec-b` for b) on one
    /// synthetic batch; reports samples/s.
    #[arg(long)]
    pub train: bool,
    /// Training batch (A: agents, B: scenes of 8 targets); default the preset's (32 / 28),
    /// which is slow on a CPU.
    #[arg(long, requires = "train")]
    pub train_batch: Option<usize>,
    /// Timed training steps (after one warm-up step).
    #[arg(long, default_value_t = 5, requires = "train")]
    pub train_steps: usize,
    /// Training devices of one kind (data parallel), e.g. cuda:0,cuda:1.
    #[arg(long, value_name = "LIST", requires = "train")]
    pub devices: Option<super::train::DeviceList>,
}

pub fn run(args: Args) -> Result<()> {
    let variants = args
        .variants
        .iter()
        .map(|v| v.parse::<model::infer::Variant>())
        .collect::<Result<Vec<_>, _>>()?;
    if args.train {
        return train(&args, &variants);
    }
    let base = if args.paper {
        model::bench::BenchConfig::paper()
    } else {
        model::bench::BenchConfig {
            runs: args.runs,
            runs_large: args.runs_large,
            loops: args.loops,
            ..Default::default()
        }
    };
    anyhow::ensure!(
        base.runs > 0 && base.runs_large > 0 && base.loops > 0,
        "--runs, --runs-large and --loops must be at least 1"
    );
    let config = model::bench::BenchConfig {
        agents: args.agents,
        variants,
        device: crate::predictors::device_or_env(args.device)?,
        precision: args.precision,
        ..base
    };
    eprintln!(
        "benchmarking on {} in {} ({} CPU threads; RAYON_NUM_THREADS to change)",
        config.device,
        config.precision,
        rayon::current_num_threads()
    );
    let report = model::bench::run_with(&config, |row| {
        eprintln!(
            "  {:?} x{}: median {:.1} ms, mean {:.1} ± {:.2} ms ({} runs x {} loops)",
            row.variant, row.agents, row.median_ms, row.mean_ms, row.std_ms, row.runs, row.loops
        )
    })?;
    crate::output::print(&format!("{report}\n"))?;
    Ok(())
}

/// `--train`: training throughput of each variant's paper preset.
fn train(args: &Args, variants: &[model::infer::Variant]) -> Result<()> {
    let devices = match &args.devices {
        Some(list) => list.0.clone(),
        None => vec![crate::predictors::device_or_env(args.device)?],
    };
    for variant in variants {
        let preset = match variant {
            model::infer::Variant::A => "paper-a",
            model::infer::Variant::B => "tra-dec-b",
        };
        let config = train::TrainConfig::preset(preset)?;
        let cfg = train::throughput::ThroughputConfig {
            batch_size: args.train_batch.unwrap_or(config.data.batch_size),
            config,
            warmup: 1,
            steps: args.train_steps,
            devices: devices.clone(),
        };
        eprintln!(
            "training {preset}, batch {}, {} timed steps on {} ({} CPU threads)",
            cfg.batch_size,
            cfg.steps,
            devices
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(","),
            rayon::current_num_threads()
        );
        let report = train::throughput::measure(&cfg)
            .with_context(|| format!("measuring training of {preset}"))?;
        crate::output::print(&format!("{report}\n"))?;
    }
    Ok(())
}
