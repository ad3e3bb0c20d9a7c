//! Training throughput: optimiser steps (forward, loss, backward, clipping, AdamW) per second on
//! one device or split across several, on a fixed batch of the synthetic world
//! (`redmotion bench --train`, `cargo bench -p train --bench train_step`).
//!
//! The batch is built once and re-used, so the numbers are the network's cost without the
//! input pipeline (which `cargo bench -p features --bench samples` measures on its own).

use std::time::Instant;

use model::device::DeviceSpec;

use crate::config::TrainConfig;
use crate::data::synthetic_rows;
use crate::data_parallel::{Replicas, sharded_train_step};
use crate::error::{Result, TrainError};
use crate::net::{Batch, StepLoss, TrainedNetwork, adamw};

/// What to measure.
#[derive(Debug, Clone)]
pub struct ThroughputConfig {
    /// Model, optimiser and clipping (the data section's batch size is replaced by
    /// `batch_size`).
    pub config: TrainConfig,
    /// Samples per step: agents for variant A, scenes of 8 targets for variant B.
    pub batch_size: usize,
    /// Untimed steps first (kernel compilation and autotuning on GPUs happen here).
    pub warmup: usize,
    /// Timed steps.
    pub steps: usize,
    /// Devices of one kind; several split every batch (data parallel).
    pub devices: Vec<DeviceSpec>,
}

impl ThroughputConfig {
    /// `steps` timed steps of a preset (`paper-a`, `tra-dec-b`, ...) at `batch_size` on the CPU,
    /// after one warm-up step.
    pub fn preset(name: &str, batch_size: usize, steps: usize) -> Result<Self> {
        Ok(Self {
            config: TrainConfig::preset(name)?,
            batch_size,
            warmup: 1,
            steps,
            devices: vec![DeviceSpec::Cpu],
        })
    }
}

/// The measured steps.
#[derive(Debug, Clone, PartialEq)]
pub struct ThroughputReport {
    /// The preset's name.
    pub preset: String,
    /// `a`, `b` or `baseline`.
    pub variant: &'static str,
    /// Samples per step (A: agents, B: scenes).
    pub batch_size: usize,
    /// Agents predicted per step (A: the batch; B: 8 targets per scene).
    pub agents_per_step: usize,
    /// Where it ran.
    pub devices: Vec<DeviceSpec>,
    /// Trainable parameters.
    pub params: usize,
    /// Wall time of every timed step, ms (the loss is read back, so each includes a device
    /// synchronisation).
    pub step_ms: Vec<f64>,
    /// Median step time, ms.
    pub median_step_ms: f64,
    /// `batch_size` / median step time.
    pub samples_per_s: f64,
    /// `agents_per_step` / median step time.
    pub agents_per_s: f64,
    /// Loss of the last timed step (finite, or the run fails).
    pub last_loss: f32,
    /// Matmul FLOPs of one forward of the batch ([`model::bench::flops_a`] /
    /// [`model::bench::flops_b`]; `None` for the baseline). A training step does about three
    /// times as many (the backward computes two products per forward product).
    pub forward_flops: Option<f64>,
}

impl ThroughputReport {
    /// Training GFLOP/s: three forward passes' matmul FLOPs per median step, the rate that
    /// compares variants of different cost per agent.
    pub fn train_gflops_per_s(&self) -> Option<f64> {
        self.forward_flops
            .map(|f| 3.0 * f / 1e9 / (self.median_step_ms / 1e3))
    }
}

impl std::fmt::Display for ThroughputReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let devices: Vec<String> = self.devices.iter().map(ToString::to_string).collect();
        let unit = if self.variant == "b" {
            "scenes"
        } else {
            "samples"
        };
        write!(
            f,
            "train {} ({} params) batch {} on {}: median step {:.1} ms over {} steps, \
             {:.2} {unit}/s, {:.2} agents/s",
            self.preset,
            self.params,
            self.batch_size,
            devices.join(","),
            self.median_step_ms,
            self.step_ms.len(),
            self.samples_per_s,
            self.agents_per_s,
        )?;
        if let (Some(flops), Some(rate)) = (self.forward_flops, self.train_gflops_per_s()) {
            write!(
                f,
                ", {:.1} GFLOP per forward, ~{rate:.1} GFLOP/s (3 forwards per step)",
                flops / 1e9
            )?;
        }
        Ok(())
    }
}

/// A training batch of `batch_size` samples of the synthetic world for `config`'s variant:
/// model-A rows of the first scenes (world seed 1), or `batch_size` scenes of a synthetic WOMD
/// Scenario shard written to a scratch folder under `std::env::temp_dir()` (removed after).
pub fn synthetic_batch(config: &TrainConfig, batch_size: usize) -> Result<Batch> {
    if batch_size == 0 {
        return Err(TrainError::Config(
            "the batch size must be at least 1".into(),
        ));
    }
    let world = synth::SynthConfig::default();
    if config.variant() != "b" {
        let mut scenes = 4;
        loop {
            let (rows, _) = synthetic_rows(&world, 1, 0, scenes, &config.data)?;
            if rows.len() >= batch_size {
                let picked: Vec<_> = rows.iter().take(batch_size).collect();
                return Ok(Batch::A(features::stream::ABatch::concat(&picked)));
            }
            if scenes >= 4096 {
                return Err(TrainError::Data(format!(
                    "{scenes} synthetic scenes hold {} model-A samples, fewer than the batch \
                     of {batch_size}",
                    rows.len()
                )));
            }
            scenes *= 2;
        }
    }
    let dir = std::env::temp_dir().join(format!(
        "redmotion-throughput-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    let batch = (|| {
        let summary = synth::write_dataset(
            &world,
            &dir,
            batch_size,
            1,
            synth::OutputFormat::Womd,
            batch_size,
            |_| {},
        )
        .map_err(|e| TrainError::Data(format!("synthetic shard in {}: {e}", dir.display())))?;
        let mut sc = features::stream::BStreamConfig::training(summary.files);
        sc.batch_size = batch_size;
        features::stream::BBatchStream::new(sc)?
            .next()
            .ok_or_else(|| {
                TrainError::Data(format!("{batch_size} synthetic scenes gave no batch"))
            })?
            .map_err(TrainError::from)
    })();
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Batch::B(batch?))
}

/// Time `cfg.steps` optimiser steps (after `cfg.warmup`) on one synthetic batch.
pub fn measure(cfg: &ThroughputConfig) -> Result<ThroughputReport> {
    if cfg.steps == 0 {
        return Err(TrainError::Config("measure at least one step".into()));
    }
    let replicas = Replicas::new(&cfg.devices)?;
    if cfg.batch_size < replicas.len() {
        return Err(TrainError::Config(format!(
            "{} devices share batches of {}: use a batch of at least one sample per device",
            replicas.len(),
            cfg.batch_size
        )));
    }
    let mut config = cfg.config.clone();
    config.data.batch_size = cfg.batch_size;
    let batch = synthetic_batch(&config, cfg.batch_size)?;
    replicas.seed(config.seed);
    let mut net = Some(TrainedNetwork::new(&config.model, replicas.main())?);
    let params = net.as_ref().map_or(0, TrainedNetwork::num_params);
    let mut optim = adamw(&config.optimizer);
    let lr = config.optimizer.lr;
    let clip = config.optimizer.grad_clip_norm;
    let mut step_ms = Vec::with_capacity(cfg.steps);
    let mut last_loss = f32::NAN;
    for step in 0..cfg.warmup + cfg.steps {
        let t0 = Instant::now();
        let current = net
            .take()
            .expect("the network is put back after every step");
        let (next, loss, _) = sharded_train_step(
            current,
            &mut optim,
            &batch,
            StepLoss::motion(&config),
            lr,
            clip,
            &replicas,
        )?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        if !loss.is_finite() {
            return Err(TrainError::Data(format!(
                "step {step}: the loss is {loss} on the synthetic batch"
            )));
        }
        net = Some(next);
        last_loss = loss;
        if step >= cfg.warmup {
            step_ms.push(ms);
        }
    }
    let median = model::bench::median(&step_ms);
    let forward_flops = match (&config.model, &batch) {
        (model::config::ModelConfig::A(c), Batch::A(b)) => {
            Some(model::bench::flops_a(c, b.size, b.max_len))
        }
        (model::config::ModelConfig::B(c), Batch::B(b)) => {
            let x = &b.inputs;
            Some(model::bench::flops_b(
                c,
                x.n_batch(),
                x.n_other,
                x.n_map,
                x.n_tl,
            ))
        }
        _ => None,
    };
    let agents_per_step = match &batch {
        Batch::A(b) => b.size,
        Batch::B(b) => b.inputs.n_batch(),
    };
    Ok(ThroughputReport {
        preset: config.preset.clone(),
        variant: config.variant(),
        batch_size: cfg.batch_size,
        agents_per_step,
        devices: cfg.devices.clone(),
        params,
        step_ms,
        median_step_ms: median,
        samples_per_s: cfg.batch_size as f64 / (median / 1e3),
        agents_per_s: agents_per_step as f64 / (median / 1e3),
        last_loss,
        forward_flops,
    })
}
