//! `redmotion experiment label-efficiency`: the paper's Table 1 protocol on the synthetic world
//! (pre-train on 100 %, fine-tune on 12.5 %, replicas, mean ± std, change against no
//! pre-training), written as a markdown table, JSON and a plot.

use std::path::PathBuf;

use anyhow::{Context, Result};
use experiment::label_efficiency::{Method, Settings};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub which: Which,
}

#[derive(clap::Subcommand, Debug)]
pub enum Which {
    /// Pre-train every method on all training scenes, fine-tune on a scene fraction, evaluate
    /// on held-out scenes; an interrupted run continues from its finished replicas.
    LabelEfficiency(LabelEfficiency),
}

#[derive(clap::Args, Debug)]
pub struct LabelEfficiency {
    /// Output folder (runs/, label-efficiency.md, .json, .png).
    #[arg(long, default_value = "label-efficiency-out")]
    pub out: PathBuf,
    /// Size: `small` (about 1.5 hours on 2 cores for all nine methods) or `tiny` (seconds; a
    /// smoke test).
    #[arg(long, default_value = "small")]
    pub size: String,
    /// Methods, in table order (RedMotion: none, mean-ag, learned-ag, env-traj, red-mae;
    /// baseline model: baseline, pretram, traj-mae, graph-dino); default all.
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Replicas per method.
    #[arg(long)]
    pub replicas: Option<usize>,
    /// Pre-training optimiser steps.
    #[arg(long)]
    pub pretrain_steps: Option<u64>,
    /// Fine-tuning optimiser steps.
    #[arg(long)]
    pub finetune_steps: Option<u64>,
    /// Training scenes of the synthetic world.
    #[arg(long)]
    pub train_scenes: Option<u64>,
    /// Fine-tuning fraction of the training scenes.
    #[arg(long)]
    pub fraction: Option<f64>,
    /// Override a value of the fine-tuning configuration (as `train --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

pub fn run(args: Args) -> Result<()> {
    match args.which {
        Which::LabelEfficiency(a) => label_efficiency(a),
    }
}

fn label_efficiency(a: LabelEfficiency) -> Result<()> {
    let mut s = match a.size.as_str() {
        "small" => Settings::small(),
        "tiny" => Settings::tiny(),
        other => anyhow::bail!("--size {other}: expected small or tiny"),
    };
    if !a.methods.is_empty() {
        s.methods = a
            .methods
            .iter()
            .map(|m| Method::parse(m))
            .collect::<experiment::Result<_>>()?;
    }
    if let Some(r) = a.replicas {
        s.replicas = r;
    }
    if let Some(n) = a.pretrain_steps {
        s.pretrain_steps = n;
    }
    if let Some(n) = a.finetune_steps {
        s.finetune_steps = n;
    }
    if let Some(n) = a.train_scenes {
        s.train_scenes = n;
    }
    if let Some(f) = a.fraction {
        s.fraction = f;
    }
    s.base = s.base.with_overrides(&a.sets)?;
    let report = experiment::label_efficiency::run(&s, &a.out, &mut |line| eprintln!("{line}"))
        .with_context(|| format!("label-efficiency experiment in {}", a.out.display()))?;
    let md = std::fs::read_to_string(&report.table_md)
        .with_context(|| format!("reading {}", report.table_md.display()))?;
    crate::output::print(&format!(
        "{md}\ntable: {}\nplot: {}\n",
        report.table_md.display(),
        report.plot_png.display()
    ))?;
    Ok(())
}
