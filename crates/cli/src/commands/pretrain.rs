//! `redmotion pretrain`: Road Barlow Twins pre-training of model A (mean-ag, learned-ag,
//! env-traj, red-mae) or the paper's comparison methods on the baseline model (PreTraM,
//! Traj-MAE, GraphDINO), with the checkpoints, resume and progress of `train`. Fine-tune from
//! the run with `redmotion train --init-from RUN`.

use anyhow::{Result, bail};
use model::ModelConfig;
use train::TrainConfig;
use train::config::Objective;

use super::train::{RunArgs, execute};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// The pre-training method: mean-ag, learned-ag, env-traj or red-mae for model A (paper
    /// names); pretram, traj-mae or graph-dino for the baseline (e.g. --config paper-baseline).
    /// Needed when --config is not a pre-training configuration (e.g. demo-small); the paper
    /// presets pretrain-<method> carry theirs.
    #[arg(long)]
    pub method: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    let method = args.method.clone();
    execute(&args.run, |c, resume| {
        let c = match (&method, resume) {
            (Some(_), true) => {
                bail!("--method belongs to a new run (the resumed run keeps its own)")
            }
            (Some(m), false) => with_method(c, m)?,
            (None, _) if c.objective == Objective::Pretrain => c,
            (None, _) => bail!(
                "{}: a motion-prediction configuration; choose --method (RedMotion: mean-ag, learned-ag, env-traj, red-mae; baseline: pretram, traj-mae, graph-dino) or a pretrain-<method> preset",
                c.preset
            ),
        };
        c.validate()?;
        Ok(c)
    })
}

/// `c` pre-training with the method named `m` (a RedMotion method for model A, a comparison
/// method for the baseline).
fn with_method(mut c: TrainConfig, m: &str) -> Result<TrainConfig> {
    let pretraining = c.objective == Objective::Pretrain;
    match &mut c.model {
        ModelConfig::Baseline(b) => {
            let method = train::config::baseline_pretrain_method(m)?;
            if pretraining {
                b.pretrain = method;
                Ok(c)
            } else {
                Ok(c.into_baseline_pretraining(method)?)
            }
        }
        ModelConfig::A(a) => {
            let head = train::config::pretrain_method(m)?;
            if pretraining {
                a.projector = head;
                Ok(c)
            } else {
                Ok(c.into_pretraining(head)?)
            }
        }
        ModelConfig::B(_) => bail!(
            "pre-training exists for model A and the baseline only (the reference has none for B)"
        ),
    }
}
