//! `redmotion merge-metrics`: the report of a sharded `evaluate` or `eval` from its shards'
//! `--state` files, bit-identical to one process over all the data.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::state::{EvalPartial, ShardState, read_job};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The `--state` files of every shard of one job (any order; globs expand in the shell).
    #[arg(required = true, num_args = 1..)]
    pub states: Vec<PathBuf>,
    /// Also write the merged metrics as JSON (the schema of the command that wrote the states).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let states = read_job(&args.states)?;
    let shards = states.len();
    let (table, json) = match &states[0] {
        ShardState::EvaluateWomd(_) => {
            let parts = states
                .into_iter()
                .map(|s| match s {
                    ShardState::EvaluateWomd(p) => p,
                    _ => unreachable!("read_job checked the kinds"),
                })
                .collect();
            super::evaluate::womd_output(&metrics::WomdPartial::merge_all(parts)?)
        }
        ShardState::EvaluateAv2(_) => {
            let parts = states
                .into_iter()
                .map(|s| match s {
                    ShardState::EvaluateAv2(p) => p,
                    _ => unreachable!("read_job checked the kinds"),
                })
                .collect();
            super::evaluate::av2_output(&metrics::Av2Partial::merge_all(parts)?)
        }
        ShardState::Eval(_) => {
            let mut parts = states.into_iter().map(|s| match s {
                ShardState::Eval(p) => *p,
                _ => unreachable!("read_job checked the kinds"),
            });
            let mut total: EvalPartial = parts.next().expect("read_job: at least one");
            for p in parts {
                if p.predictor != total.predictor || p.checkpoint != total.checkpoint {
                    bail!(
                        "shard {} evaluated {} ({}), shard {} {} ({}): shards of one job run one network",
                        p.shard,
                        p.predictor,
                        p.checkpoint.display(),
                        total.shard,
                        total.predictor,
                        total.checkpoint.display()
                    );
                }
                total.model.merge(&p.model)?;
                match (&mut total.baseline, &p.baseline) {
                    (Some(a), Some(b)) => a.merge(b)?,
                    (None, None) => {}
                    _ => bail!("some shards ran --baseline and others did not"),
                }
                total.fallbacks += p.fallbacks;
            }
            super::eval::output(&total)
        }
    };
    crate::output::print(&table)?;
    eprintln!("merge-metrics: {shards} shard(s) merged");
    if let Some(path) = &args.json {
        crate::sharding::write_bytes_atomically(
            path,
            (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
        )?;
    }
    Ok(())
}
