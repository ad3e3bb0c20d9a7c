//! `redmotion inspect`: per-file and total counts.

use std::path::PathBuf;

use std::fmt::Write as _;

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
    let mut out = String::new();
    if args.json {
        out = serde_json::to_string_pretty(&report)? + "\n";
    } else {
        for f in &report.files {
            writeln!(out, "{} ({})", f.path, f.format)?;
            write_summary(&mut out, &f.summary)?;
            if f.skipped_corrupt > 0 {
                writeln!(out, "  skipped corrupt records: {}", f.skipped_corrupt)?;
            }
        }
        if report.files.len() > 1 {
            writeln!(out, "total ({} files)", report.files.len())?;
            write_summary(&mut out, &report.total)?;
        }
    }
    crate::output::print(&out)?;
    if skipped > 0 {
        eprintln!("warning: skipped {skipped} corrupt record(s)");
    }
    Ok(())
}

fn write_summary(out: &mut String, s: &SceneSummary) -> std::fmt::Result {
    let join = |m: &std::collections::BTreeMap<String, usize>| {
        m.iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    writeln!(out, "  scenarios:          {}", s.scenarios)?;
    writeln!(
        out,
        "  tracks:             {} ({})",
        s.tracks,
        join(&s.tracks_by_type)
    )?;
    writeln!(
        out,
        "  valid states:       {:.1} % ({} of {})",
        100.0 * s.valid_share(),
        s.valid_states,
        s.states
    )?;
    writeln!(
        out,
        "  map features:       {} ({})",
        s.map_features,
        join(&s.map_features_by_type)
    )?;
    writeln!(out, "  map points:         {}", s.map_points)?;
    writeln!(out, "  tracks to predict:  {}", s.tracks_to_predict)?;
    writeln!(out, "  signal steps:       {}", s.dynamic_map_steps)
}
