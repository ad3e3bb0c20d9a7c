//! `redmotion eval`: the benchmark metrics of a trained (or imported) network on a dataset,
//! optionally beside the constant-velocity baseline.

use std::path::PathBuf;

use anyhow::{Context, Result};
use predict::evaluate::Evaluator;

use crate::predictors::{NetworkArgs, count_scenes, for_each_chunk};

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
}

pub fn run(args: Args) -> Result<()> {
    let config = super::evaluate::metrics_config(args.metrics_config.as_ref())?;
    let predictor = args.network.load()?;
    let inputs = crate::datasets::resolve(&args.network.data)?;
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
    let model_result = model_eval.finish();
    let mut text = format!(
        "{} on {} scenes ({})\n{}",
        predictor.name(),
        model_eval.scenes(),
        args.network.checkpoint.display(),
        model_result.to_table()
    );
    if predictor.fallbacks() > 0 {
        text.push_str(&format!(
            "{} objects forecast by the constant-velocity fallback (the network cannot take them)\n",
            predictor.fallbacks()
        ));
    }
    let mut json = serde_json::json!({
        "checkpoint": args.network.checkpoint,
        "scenes": model_eval.scenes(),
        "model_fallbacks": predictor.fallbacks(),
        "model": model_result.to_json(),
    });
    if args.baseline {
        let b = base_eval.finish();
        text.push_str(&format!("\nconstant-velocity baseline\n{}", b.to_table()));
        text.push_str(&format!(
            "\nminADE model / constant velocity: {:.3} / {:.3} = {:.3}\n",
            model_result.min_ade(),
            b.min_ade(),
            model_result.min_ade() / b.min_ade()
        ));
        json["constant_velocity"] = b.to_json();
    }
    crate::output::print(&text)?;
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
