//! `redmotion inspect`: per-file and total counts.

use std::path::PathBuf;

use anyhow::Result;
use scene::summary::SceneSummary;
use serde::Serialize;

use crate::datasets::{self, Input};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Files, directories, glob patterns, or AV2 scenario/split folders.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Skip records that do not decode (reporting how many) instead of failing.
    #[arg(long)]
    pub skip_corrupt: bool,
}

#[derive(Serialize)]
struct FileReport {
    path: String,
    format: &'static str,
    skipped_corrupt: usize,
    #[serde(flatten)]
    summary: SceneSummary,
}

#[derive(Serialize)]
struct Report {
    files: Vec<FileReport>,
    total: SceneSummary,
    skipped_corrupt: usize,
}

fn inspect_one(input: &Input, skip_corrupt: bool) -> Result<FileReport> {
    let mut summary = SceneSummary::default();
    let skipped = datasets::for_each_scenario(input, skip_corrupt, |s| {
        summary.add(&s);
        Ok(())
    })?;
    Ok(FileReport {
        path: input.path.display().to_string(),
        format: input.kind.name(),
        skipped_corrupt: skipped,
        summary,
    })
}

pub fn run(args: Args) -> Result<()> {
    use rayon::prelude::*;
    let inputs = datasets::resolve(&args.paths)?;
    let pb = crate::progress::bar(inputs.len() as u64, "inspect");
    let files: Vec<FileReport> = inputs
        .par_iter()
        .map(|input| {
            let r = inspect_one(input, args.skip_corrupt);
            pb.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    let mut total = SceneSummary::default();
    let mut skipped = 0;
    for f in &files {
        total.merge(&f.summary);
        skipped += f.skipped_corrupt;
    }
    let report = Report {
        files,
        total,
        skipped_corrupt: skipped,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        for f in &report.files {
            println!("{} ({})", f.path, f.format);
            print_summary(&f.summary);
            if f.skipped_corrupt > 0 {
                println!("  skipped corrupt records: {}", f.skipped_corrupt);
            }
        }
        if report.files.len() > 1 {
            println!("total ({} files)", report.files.len());
            print_summary(&report.total);
        }
    }
    if skipped > 0 {
        eprintln!("warning: skipped {skipped} corrupt record(s)");
    }
    Ok(())
}

fn print_summary(s: &SceneSummary) {
    let join = |m: &std::collections::BTreeMap<String, usize>| {
        m.iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!("  scenarios:          {}", s.scenarios);
    println!(
        "  tracks:             {} ({})",
        s.tracks,
        join(&s.tracks_by_type)
    );
    println!(
        "  valid states:       {:.1} % ({} of {})",
        100.0 * s.valid_share(),
        s.valid_states,
        s.states
    );
    println!(
        "  map features:       {} ({})",
        s.map_features,
        join(&s.map_features_by_type)
    );
    println!("  map points:         {}", s.map_points);
    println!("  tracks to predict:  {}", s.tracks_to_predict);
    println!("  signal steps:       {}", s.dynamic_map_steps);
}
