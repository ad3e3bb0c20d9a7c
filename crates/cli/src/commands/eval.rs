//! `redmotion eval`: the benchmark metrics of a trained (or imported) network on a dataset,
//! optionally beside the constant-velocity baseline.

use std::path::PathBuf;

use anyhow::Result;
use predict::evaluate::Evaluator;

use crate::predictors::{NetworkArgs, count_scenes, for_each_chunk};
use crate::state::{EvalPartial, ShardState};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Also evaluate the constant-velocity baseline on the same scenes.
    #[arg(long)]
    pub baseline: bool,
    /// A `MotionMetricsConfig` text proto (default: the motion challenge config).
    #[arg(long)]
    pub metrics_config: Option<PathBuf>,
    /// Also write the metrics as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
    /// Write the exact partial state of this run for `redmotion merge-metrics`; sharded, the
    /// shard is added to the name (`m.state` -> `m-00001-of-00004.state`) and a rerun of a
    /// shard whose state exists does nothing.
    #[arg(long, value_name = "OUT.state")]
    pub state: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let shard = args.shard.resolve("eval")?;
    let state_path = args.state.as_ref().map(|p| shard.output_path(p));
    if let Some(p) = &state_path
        && crate::sharding::already_done("eval", shard, p)
    {
        return Ok(());
    }
    let config = super::evaluate::metrics_config(args.metrics_config.as_ref())?;
    let predictor = args.network.load()?;
    let inputs = crate::datasets::resolve_shard(&args.network.data, shard)?;
    let bar = crate::progress::bar(count_scenes(&inputs)?, "evaluating");
    let baseline = predict::ConstantVelocity::default();
    let mut model_eval = Evaluator::new(&config, false)?;
    let mut base_eval = Evaluator::new(&config, false)?;
    for_each_chunk(&inputs, 64, |scenes| {
        model_eval.add(predictor.as_ref(), scenes)?;
        if args.baseline {
            base_eval.add(&baseline, scenes)?;
        }
        bar.inc(scenes.len() as u64);
        Ok(())
    })?;
    bar.finish_and_clear();
    let part = EvalPartial {
        shard,
        predictor: predictor.name().to_string(),
        checkpoint: args.network.checkpoint.clone(),
        model: model_eval.state().clone(),
        baseline: args.baseline.then(|| base_eval.state().clone()),
        fallbacks: predictor.fallbacks(),
    };
    let (mut text, json) = output(&part);
    if !shard.is_whole() {
        text = format!(
            "shard {shard} (merge the --state files with `redmotion merge-metrics`)\n{text}"
        );
    }
    crate::output::print(&text)?;
    if let Some(path) = &args.json {
        crate::sharding::write_bytes_atomically(
            &shard.output_path(path),
            (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
        )?;
    }
    if let Some(path) = &state_path {
        ShardState::Eval(Box::new(part)).write(path)?;
        eprintln!("eval: state written to {}", path.display());
    }
    Ok(())
}

/// The table and JSON of an evaluation (one process's, or the merge of a job's shards).
pub fn output(part: &EvalPartial) -> (String, serde_json::Value) {
    let model_result = part.model.finish();
    let mut text = format!(
        "{} on {} scenes ({})\n{}",
        part.predictor,
        part.model.scenes(),
        part.checkpoint.display(),
        model_result.to_table()
    );
    if part.fallbacks > 0 {
        text.push_str(&format!(
            "{} objects forecast by the constant-velocity fallback (the network cannot take them)\n",
            part.fallbacks
        ));
    }
    let mut json = serde_json::json!({
        "checkpoint": part.checkpoint,
        "scenes": part.model.scenes(),
        "model_fallbacks": part.fallbacks,
        "model": model_result.to_json(),
    });
    if let Some(baseline) = &part.baseline {
        let b = baseline.finish();
        text.push_str(&format!("\nconstant-velocity baseline\n{}", b.to_table()));
        text.push_str(&format!(
            "\nminADE model / constant velocity: {:.3} / {:.3} = {:.3}\n",
            model_result.min_ade(),
            b.min_ade(),
            model_result.min_ade() / b.min_ade()
        ));
        json["constant_velocity"] = b.to_json();
    }
    (text, json)
}
