//! The consistency checks every configuration passes before a run starts.

use model::baseline::BaselinePretrain;
use model::{ModelConfig, Projector};

use super::*;
use crate::error::{Result, TrainError};

impl TrainConfig {
    /// Check ranges and the model configuration.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(TrainError::Config(m));
        self.model.validate()?;
        let o = &self.optimizer;
        if !(o.lr.is_finite() && o.lr > 0.0) {
            return bad(format!("optimizer.lr must be > 0, got {}", o.lr));
        }
        if !(0.0..1.0).contains(&o.beta1) || !(0.0..1.0).contains(&o.beta2) {
            return bad("optimizer.beta1/beta2 must lie in [0, 1)".into());
        }
        if o.epsilon <= 0.0 || o.weight_decay < 0.0 {
            return bad("optimizer.epsilon must be > 0 and weight_decay >= 0".into());
        }
        if let Some(c) = o.grad_clip_norm
            && !(c.is_finite() && c > 0.0)
        {
            return bad(format!("optimizer.grad_clip_norm must be > 0, got {c}"));
        }
        let s = &self.schedule;
        if s.kind == ScheduleKind::Cosine && (s.t_max == 0 || s.eta_min_factor < 0.0) {
            return bad("schedule.t_max must be > 0 and eta_min_factor >= 0 for cosine".into());
        }
        if s.kind == ScheduleKind::Step && (s.step_size == 0 || s.gamma <= 0.0) {
            return bad("schedule.step_size and gamma must be > 0 for step".into());
        }
        if self.data.batch_size == 0 || self.data.max_tokens == 0 {
            return bad("data.batch_size and data.max_tokens must be > 0".into());
        }
        if self.data.lane_sampling_rate == 0 {
            return bad("data.lane_sampling_rate must be > 0".into());
        }
        let f = self.data.train_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return bad(format!("data.train_fraction must lie in (0, 1], got {f}"));
        }
        let sigma = self.loss.mixture_sigma_m;
        if !(sigma.is_finite() && sigma > 0.0) {
            return bad(format!("loss.mixture_sigma_m must be > 0, got {sigma}"));
        }
        if matches!(self.model, ModelConfig::B(_)) && sigma != 1.0 {
            return bad(format!(
                "loss.mixture_sigma_m = {sigma} is a setting of the MotionCNN NLL (variant A and \
                 the baseline); variant B's HPTR NLL learns its scales"
            ));
        }
        if self.objective == Objective::Pretrain {
            match &self.model {
                ModelConfig::A(a) if a.projector != Projector::None => {}
                ModelConfig::A(_) => {
                    return bad("objective = \"pretrain\" needs model.projector = \"mean-var\", \"learned\", \"traj-env\" or \"red-mae\"".into());
                }
                ModelConfig::Baseline(c) if c.pretrain != BaselinePretrain::None => {}
                ModelConfig::Baseline(_) => {
                    return bad("objective = \"pretrain\" needs model.pretrain = \"pretram\", \"traj-mae\" or \"graph-dino\" for the baseline".into());
                }
                ModelConfig::B(_) => {
                    return bad(
                        "pre-training exists for model A only (the reference has none for B)"
                            .into(),
                    );
                }
            }
            if !self.data.rbt_view {
                return bad(
                    "objective = \"pretrain\" needs data.rbt_view = true (the second view)".into(),
                );
            }
        }
        let l = &self.limits;
        if l.epochs.is_none() && l.max_steps.is_none() && l.max_minutes.is_none() {
            return bad(
                "set at least one of limits.epochs, limits.max_steps, limits.max_minutes".into(),
            );
        }
        if let Some(m) = l.max_minutes
            && !(m.is_finite() && m > 0.0)
        {
            return bad(format!("limits.max_minutes must be > 0, got {m}"));
        }
        if self.checkpoint.every_steps == 0 || self.checkpoint.log_every_steps == 0 {
            return bad("checkpoint.every_steps and log_every_steps must be > 0".into());
        }
        Ok(())
    }
}
