//! Learning rate as a pure function of (step, epoch), so that the scheduler's whole state is
//! the position stored in every checkpoint and a resumed run continues on the same curve.

use serde::{Deserialize, Serialize};

use crate::config::{Interval, ScheduleConfig, ScheduleKind};

/// The scheduler's state: the schedule, the base rate and where the run is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SchedulerState {
    /// The schedule.
    pub schedule: ScheduleConfig,
    /// Base learning rate.
    pub base_lr: f64,
    /// Optimiser steps taken.
    pub step: u64,
    /// Current epoch (0-based).
    pub epoch: u64,
}

impl SchedulerState {
    /// The learning rate of the next optimiser step.
    pub fn lr(&self) -> f64 {
        lr_at(&self.schedule, self.base_lr, self.step, self.epoch)
    }
}

/// Learning rate for optimiser step `step` (0-based) in epoch `epoch`.
///
/// Cosine: `η_min + (lr − η_min)(1 + cos(π·min(i, T)/T))/2` with `η_min = lr·eta_min_factor`
/// (PyTorch `CosineAnnealingLR` in closed form, flat after `T`); step: `lr·γ^⌊i/step_size⌋`
/// (`StepLR`); `i` counts epochs or steps per `interval`. A warm-up multiplies by
/// `(step+1)/warmup_steps` during the first `warmup_steps` steps.
pub fn lr_at(s: &ScheduleConfig, base_lr: f64, step: u64, epoch: u64) -> f64 {
    let i = match s.interval {
        Interval::Epoch => epoch,
        Interval::Step => step,
    };
    let lr = match s.kind {
        ScheduleKind::Constant => base_lr,
        ScheduleKind::Cosine => {
            let eta_min = base_lr * s.eta_min_factor;
            let t = s.t_max.max(1) as f64;
            let x = (i as f64).min(t) / t;
            eta_min + (base_lr - eta_min) * (1.0 + (std::f64::consts::PI * x).cos()) / 2.0
        }
        ScheduleKind::Step => base_lr * s.gamma.powi((i / s.step_size.max(1)) as i32),
    };
    if s.warmup_steps > 0 && step < s.warmup_steps {
        lr * (step + 1) as f64 / s.warmup_steps as f64
    } else {
        lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sched(kind: ScheduleKind, interval: Interval) -> ScheduleConfig {
        ScheduleConfig {
            kind,
            interval,
            t_max: 190,
            eta_min_factor: 1e-2,
            step_size: 20,
            gamma: 0.5,
            warmup_steps: 0,
        }
    }

    #[test]
    fn cosine_reaches_lr_times_1e_minus_2_at_t_max() {
        let s = sched(ScheduleKind::Cosine, Interval::Epoch);
        assert_eq!(lr_at(&s, 1e-4, 1000, 0), 1e-4);
        assert!((lr_at(&s, 1e-4, 0, 95) - (1e-6 + (1e-4 - 1e-6) / 2.0)).abs() < 1e-12);
        assert!((lr_at(&s, 1e-4, 0, 190) - 1e-6).abs() < 1e-15);
        assert!((lr_at(&s, 1e-4, 0, 500) - 1e-6).abs() < 1e-15);
    }

    #[test]
    fn step_halves_every_20_epochs_and_warmup_ramps() {
        let mut s = sched(ScheduleKind::Step, Interval::Epoch);
        assert_eq!(lr_at(&s, 2e-4, 0, 19), 2e-4);
        assert_eq!(lr_at(&s, 2e-4, 0, 20), 1e-4);
        assert_eq!(lr_at(&s, 2e-4, 0, 45), 5e-5);
        s.warmup_steps = 4;
        assert_eq!(lr_at(&s, 2e-4, 0, 0), 5e-5);
        assert_eq!(lr_at(&s, 2e-4, 3, 0), 2e-4);
        assert_eq!(lr_at(&s, 2e-4, 4, 0), 2e-4);
    }
}
