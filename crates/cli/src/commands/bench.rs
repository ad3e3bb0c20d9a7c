//! `redmotion bench`: inference latency of both networks on this machine's CPU (or a GPU with
//! `--device`).

use anyhow::Result;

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
    /// Device: cpu, cuda:N or vulkan:N (GPU kinds need a build with `--features
    /// model/cuda` or `model/vulkan`); default $REDMOTION_DEVICE, else cpu.
    #[arg(long)]
    pub device: Option<model::device::DeviceSpec>,
}

pub fn run(args: Args) -> Result<()> {
    let variants = args
        .variants
        .iter()
        .map(|v| v.parse::<model::infer::Variant>())
        .collect::<Result<Vec<_>, _>>()?;
    let config = model::bench::BenchConfig {
        agents: args.agents,
        variants,
        runs: args.runs,
        runs_large: args.runs_large,
        device: crate::predictors::device_or_env(args.device)?,
        ..Default::default()
    };
    eprintln!(
        "benchmarking on {} ({} CPU threads; RAYON_NUM_THREADS to change)",
        config.device,
        rayon::current_num_threads()
    );
    let report = model::bench::run_with(&config, |row| {
        eprintln!(
            "  {:?} x{}: median {:.1} ms",
            row.variant, row.agents, row.median_ms
        )
    })?;
    crate::output::print(&format!("{report}\n"))?;
    Ok(())
}
