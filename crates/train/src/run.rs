//! The training loop: [`run`] trains a fresh run or resumes one exactly.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use burn::optim::ModuleOptimizer;
use indicatif::{ProgressBar, ProgressStyle};
use model::ModelConfig;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{
    BEST, BestMetric, CONFIG_FILE, CheckpointState, DATA_FILE, LAST, METRICS_FILE, MODEL_FILE,
    RngState, STATE_FILE, STATE_FORMAT, checkpoint_dir, read_optimizer, read_state, recover,
    write_atomic, write_checkpoint,
};
use crate::config::{Objective, TrainConfig};
use crate::data::{DataSource, StreamPosition, TrainData};
use crate::data_parallel::{PRETRAIN_ON_SEVERAL_DEVICES, Replicas, sharded_train_step};
use crate::error::{Result, TrainError};
use crate::loader::BatchLoader;
use crate::net::{StepLoss, TrainedNetwork, adamw};
use crate::schedule::SchedulerState;
use crate::validate::{ValMetrics, validate};

/// How [`run`] behaves (what is not part of the reproducible configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Continue the run in `out` from `checkpoints/last` instead of starting a new one.
    pub resume: bool,
    /// Draw a progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// Print validation results and the stop reason on stderr.
    pub verbose: bool,
    /// The devices to train on (`cpu`, `cuda:N`, `vulkan:N`, `vulkan:cpu`; GPU kinds need the matching
    /// cargo feature of the `model` crate). One device: ordinary training. Several: each batch
    /// is split across them (data parallel, [`crate::data_parallel`]); the first is the main
    /// device, which holds the optimiser and runs validation and checkpoints.
    pub devices: Vec<model::device::DeviceSpec>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            resume: false,
            progress: true,
            verbose: true,
            devices: vec![model::device::DeviceSpec::Cpu],
        }
    }
}

/// Why training stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// `limits.max_steps` reached.
    MaxSteps,
    /// `limits.epochs` reached.
    Epochs,
    /// `limits.max_minutes` used up.
    TimeBudget,
}

/// What a finished [`run`] reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Optimiser steps in total (over all invocations).
    pub steps: u64,
    /// Steps taken by this invocation.
    pub steps_this_run: u64,
    /// Training samples consumed in total.
    pub samples: u64,
    /// Epoch the run is in at the end.
    pub epoch: u64,
    /// Wall time of this invocation, seconds.
    pub wall_s: f64,
    /// Training throughput of this invocation (samples per second of step time).
    pub samples_per_s: f64,
    /// Why it stopped.
    pub stop: StopReason,
    /// Mean training loss over the last logging window.
    pub final_train_loss: Option<f64>,
    /// Validation at the end (None without validation data).
    pub final_val: Option<ValMetrics>,
    /// Best validation metric and its step.
    pub best: Option<BestMetric>,
    /// `checkpoints/last`.
    pub last_checkpoint: PathBuf,
    /// `checkpoints/best` when written.
    pub best_checkpoint: Option<PathBuf>,
    /// The training-curve PNG when written.
    pub curve_png: Option<PathBuf>,
    /// Samples left out of training (no model-A embedding for the target type, or no future).
    pub skipped_samples: usize,
    /// Trainable scalars of the network.
    pub num_params: usize,
}

/// Read the configuration of an existing run (`RUN/config.toml`).
pub fn run_config(run: &Path) -> Result<TrainConfig> {
    let p = run.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&p).map_err(|e| TrainError::io(&p, e))?;
    TrainConfig::from_toml(&text).map_err(|e| TrainError::ckpt(&p, e.to_string()))
}

/// Read the data sources an existing run was started with (`RUN/data.json`). Runs on
/// in-memory rows record only their count and cannot be read back.
pub fn run_data(run: &Path) -> Result<TrainData> {
    let p = run.join(DATA_FILE);
    let text = std::fs::read_to_string(&p).map_err(|e| TrainError::io(&p, e))?;
    serde_json::from_str(&text).map_err(|e| {
        TrainError::ckpt(
            &p,
            format!("{e} (a run on in-memory rows needs its data passed again)"),
        )
    })
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The device seed of step `step` of a run seeded with `seed`.
pub fn step_seed(seed: u64, step: u64) -> u64 {
    splitmix(seed ^ splitmix(step))
}

/// Appends JSON lines to `RUN/metrics.jsonl`.
struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Open for appending; when resuming at `keep_until`, drop the lines of later steps (they
    /// will be produced again).
    fn open(run: &Path, keep_until: Option<u64>) -> Result<Self> {
        let path = run.join(METRICS_FILE);
        if let Some(step) = keep_until
            && path.is_file()
        {
            let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
            let kept: String = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<serde_json::Value>(l)
                        .ok()
                        .and_then(|v| v.get("step").and_then(|s| s.as_u64()))
                        .is_some_and(|s| s <= step)
                })
                .flat_map(|l| [l, "\n"])
                .collect();
            write_atomic(&path, kept.as_bytes())?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, e))?;
        Ok(Self { path, file })
    }

    fn write(&mut self, v: serde_json::Value) -> Result<()> {
        let mut line = v.to_string();
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(|e| TrainError::io(&self.path, e))
    }
}

struct Window {
    loss_sum: f64,
    steps: u64,
    samples: u64,
    step_time: Duration,
}

/// Mutable training state of one invocation.
struct Trainer<'a> {
    config: &'a TrainConfig,
    out: &'a Path,
    optim: ModuleOptimizer,
    st: CheckpointState,
    log: MetricsLog,
    val: Option<BatchLoader>,
    val_step: Option<u64>,
    best_written: bool,
    pb: ProgressBar,
    verbose: bool,
    /// The device without autodiff (validation).
    base: model::Device,
}

impl Trainer<'_> {
    fn say(&self, msg: &str) {
        if self.verbose {
            if self.pb.is_hidden() {
                eprintln!("{msg}");
            } else {
                self.pb.println(msg);
            }
        }
    }

    fn save_last(&mut self, net: &TrainedNetwork, base_wall: f64, t0: Instant) -> Result<()> {
        self.st.wall_s = base_wall + t0.elapsed().as_secs_f64();
        write_checkpoint(self.out, LAST, net, &self.optim, &self.st)
    }

    /// Validate at the current step, log it and write `best` when the metric improved.
    fn validate_now(&mut self, net: &TrainedNetwork) -> Result<()> {
        let Some(loader) = self.val.as_mut() else {
            return Ok(());
        };
        self.val_step = Some(self.st.step);
        let t = Instant::now();
        let Some(m) = validate(
            net,
            loader,
            self.config.validation.max_batches,
            StepLoss::of(self.config),
            &self.base,
        )?
        else {
            return Ok(());
        };
        let metric = self.config.validation.metric;
        let value = m.get(metric);
        let improved = value.is_finite()
            && self
                .st
                .best
                .as_ref()
                .is_none_or(|b| b.metric != metric || value < b.value);
        let mut line = serde_json::to_value(&m).unwrap_or_default();
        if let Some(obj) = line.as_object_mut() {
            obj.insert("kind".into(), "val".into());
            obj.insert("step".into(), self.st.step.into());
            obj.insert("epoch".into(), self.st.epoch.into());
            obj.insert("val_s".into(), t.elapsed().as_secs_f64().into());
            obj.insert("best".into(), improved.into());
        }
        self.log.write(line)?;
        if self.config.objective == crate::config::Objective::Pretrain {
            self.say(&format!(
                "step {:>6}  val pre-training loss {:.4}{}",
                self.st.step,
                m.val_loss,
                if improved { "  * best" } else { "" }
            ));
        } else {
            // Variant B's validation has no constant-velocity line (its fields are absent):
            // say nothing rather than "NaN".
            let cv = match (m.cv_min_ade_10hz, m.ratio_to_cv) {
                (Some(cv), Some(r)) => format!(", constant velocity {cv:.3} m, ratio {r:.2}"),
                _ => String::new(),
            };
            self.say(&format!(
                "step {:>6}  val loss {:.3}  minADE {:.3} m  minFDE {:.3} m  (10 Hz minADE {:.3} m{cv}){}",
                self.st.step,
                m.val_loss,
                m.min_ade,
                m.min_fde,
                m.min_ade_10hz,
                if improved { "  * best" } else { "" }
            ));
        }
        self.st.last_val = Some(m);
        if improved {
            self.st.best = Some(BestMetric {
                metric,
                value,
                step: self.st.step,
            });
            write_checkpoint(self.out, BEST, net, &self.optim, &self.st)?;
            self.best_written = true;
        }
        Ok(())
    }
}

fn progress_bar(total: Option<u64>, enabled: bool) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let pb = match total {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::no_length(),
    };
    let template = if total.is_some() {
        "train [{bar:30}] {pos}/{len} steps  {msg}  ({elapsed_precise}, eta {eta})"
    } else {
        "train {spinner} {pos} steps  {msg}  ({elapsed_precise})"
    };
    pb.set_style(
        ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb
}

/// Train `config` on `data` into the run folder `out` (created), or continue the run in
/// `out` with `opts.resume`. Checkpoints, `metrics.jsonl` and `config.toml` are written
/// there (see [`crate::checkpoint`]). Fails with [`TrainError::NonFinite`] when the loss
/// becomes NaN or infinite.
pub fn run(
    config: &TrainConfig,
    data: &TrainData,
    out: &Path,
    opts: &RunOptions,
) -> Result<TrainSummary> {
    config.validate()?;
    let replicas = Replicas::new(&opts.devices)?;
    if replicas.len() > 1 && config.objective == Objective::Pretrain {
        return Err(TrainError::Config(PRETRAIN_ON_SEVERAL_DEVICES.into()));
    }
    if replicas.len() > config.data.batch_size {
        return Err(TrainError::Config(format!(
            "{} devices share batches of {}: every device needs at least one sample",
            replicas.len(),
            config.data.batch_size
        )));
    }
    let base = opts.devices[0].device();
    let device = replicas.main().clone();
    let last_dir = checkpoint_dir(out, LAST);
    let (mut net, optim, st) = if opts.resume {
        recover(out, LAST)?;
        recover(out, BEST)?;
        if !last_dir.join(STATE_FILE).is_file() {
            return Err(TrainError::ckpt(
                &last_dir,
                "nothing to resume (no checkpoints/last/state.json)",
            ));
        }
        let saved = run_config(out)?;
        if saved.model != config.model {
            return Err(TrainError::Config(format!(
                "{}: the model configuration differs from the run's; a resumed run keeps its network",
                out.join(CONFIG_FILE).display()
            )));
        }
        let mut st = read_state(&last_dir)?;
        if st.variant != config.variant() {
            return Err(TrainError::ckpt(
                &last_dir,
                format!("variant {} checkpoint", st.variant),
            ));
        }
        let net = TrainedNetwork::load(&config.model, &last_dir.join(MODEL_FILE), &device)?;
        let optim = read_optimizer(&last_dir, adamw(&config.optimizer))?;
        st.scheduler.schedule = config.schedule.clone();
        st.scheduler.base_lr = config.optimizer.lr;
        (net, optim, st)
    } else {
        if last_dir.exists() || out.join(CONFIG_FILE).exists() {
            return Err(TrainError::Config(format!(
                "{} already holds a run; resume it or choose a new output folder",
                out.display()
            )));
        }
        std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
        device.seed(config.seed);
        let mut net = TrainedNetwork::new(&config.model, &device)?;
        if let Some(from) = &config.init_from {
            let (n, report) = crate::load::init_from(net, &config.model, from, &device)?;
            net = n;
            if opts.verbose {
                eprintln!("{report}");
            }
        }
        let st = CheckpointState {
            format: STATE_FORMAT,
            variant: config.variant().into(),
            step: 0,
            epoch: 0,
            stream: StreamPosition::default(),
            rng: RngState {
                seed: config.seed,
                next_step: 0,
            },
            scheduler: SchedulerState {
                schedule: config.schedule.clone(),
                base_lr: config.optimizer.lr,
                step: 0,
                epoch: 0,
            },
            best: None,
            last_val: None,
            samples: 0,
            wall_s: 0.0,
        };
        (net, adamw(&config.optimizer), st)
    };
    write_atomic(&out.join(CONFIG_FILE), config.to_toml()?.as_bytes())?;
    let describe = |s: &DataSource| match s {
        DataSource::Rows(rows) => serde_json::json!({ "in-memory-rows": rows.len() }),
        other => serde_json::to_value(other).unwrap_or_default(),
    };
    let data_json = serde_json::to_vec_pretty(&serde_json::json!({
        "train": describe(&data.train),
        "val": data.val.as_ref().map(describe),
    }))
    .map_err(|e| TrainError::Data(e.to_string()))?;
    write_atomic(&out.join(DATA_FILE), &data_json)?;
    let log = MetricsLog::open(out, opts.resume.then_some(st.step))?;

    let b = matches!(config.model, ModelConfig::B(_));
    let mut loader = BatchLoader::new(&data.train, &config.data, config.seed, true, b)?;
    let val = match &data.val {
        Some(v) => {
            // evaluation follows the reference rule: the scenes' tracks to predict
            let mut dc = config.data.clone();
            dc.targets = crate::config::Targets::TracksToPredict;
            dc.train_fraction = 1.0;
            Some(BatchLoader::new(v, &dc, config.seed, false, b)?)
        }
        None => None,
    };
    let limits = &config.limits;
    let total = limits.max_steps.or_else(|| {
        let e = limits.epochs?;
        Some(e * loader.batches_per_epoch()?)
    });
    let pb = progress_bar(total, opts.progress);
    pb.set_position(st.step);
    let num_params = net.num_params();
    let mut t = Trainer {
        config,
        out,
        optim,
        st,
        log,
        val,
        val_step: None,
        best_written: false,
        pb,
        verbose: opts.verbose,
        base: base.clone(),
    };
    t.say(&format!(
        "training variant {} ({} parameters) into {}{}",
        config.variant().to_uppercase(),
        num_params,
        out.display(),
        if opts.resume {
            format!(
                ", resuming at step {} (epoch {}, batch {})",
                t.st.step, t.st.epoch, t.st.stream.batches
            )
        } else {
            String::new()
        }
    ));

    let t0 = Instant::now();
    let base_wall = t.st.wall_s;
    let start_step = t.st.step;
    let budget = limits
        .max_minutes
        .map(|m| Duration::from_secs_f64(m * 60.0));
    let clip = config.optimizer.grad_clip_norm;
    let mut window = Window {
        loss_sum: 0.0,
        steps: 0,
        samples: 0,
        step_time: Duration::ZERO,
    };
    let mut last_window_loss = None;
    let mut total_step_time = Duration::ZERO;
    let mut samples_this_run = 0u64;
    let stop = 'outer: loop {
        if limits.epochs.is_some_and(|e| t.st.epoch >= e) {
            break StopReason::Epochs;
        }
        loader.start_epoch(t.st.stream.epoch, t.st.stream.batches)?;
        loop {
            if limits.max_steps.is_some_and(|m| t.st.step >= m) {
                break 'outer StopReason::MaxSteps;
            }
            if budget.is_some_and(|b| t0.elapsed() >= b) {
                break 'outer StopReason::TimeBudget;
            }
            let Some(batch) = loader.next_batch() else {
                break;
            };
            let batch = batch?;
            let ts = Instant::now();
            replicas.seed(step_seed(config.seed, t.st.step));
            let lr = t.st.scheduler.lr();
            let (next, loss_v, grad_norm) = sharded_train_step(
                net,
                &mut t.optim,
                &batch,
                StepLoss::of(config),
                lr,
                clip,
                &replicas,
            )?;
            net = next;
            if !loss_v.is_finite() {
                t.log.write(serde_json::json!({
                    "kind": "non-finite", "step": t.st.step + 1, "epoch": t.st.epoch,
                    "batch": t.st.stream.batches, "loss": loss_v.to_string(), "lr": lr,
                }))?;
                t.pb.abandon();
                return Err(TrainError::NonFinite {
                    step: t.st.step + 1,
                    epoch: t.st.epoch,
                    batch: t.st.stream.batches,
                    loss: loss_v,
                });
            }
            let dt = ts.elapsed();
            t.st.step += 1;
            t.st.stream.batches += 1;
            t.st.samples += batch.size() as u64;
            t.st.rng.next_step = t.st.step;
            t.st.scheduler.step = t.st.step;
            samples_this_run += batch.size() as u64;
            total_step_time += dt;
            window.loss_sum += loss_v as f64;
            window.steps += 1;
            window.samples += batch.size() as u64;
            window.step_time += dt;
            let sps = window.samples as f64 / window.step_time.as_secs_f64().max(1e-9);
            t.pb.set_position(t.st.step);
            t.pb.set_message(format!("loss {loss_v:.3}  lr {lr:.2e}  {sps:.1} samples/s"));
            if t.st.step.is_multiple_of(config.checkpoint.log_every_steps) {
                let mean = window.loss_sum / window.steps as f64;
                last_window_loss = Some(mean);
                t.log.write(serde_json::json!({
                    "kind": "train", "step": t.st.step, "epoch": t.st.epoch,
                    "loss": mean, "lr": lr, "grad_norm": grad_norm,
                    "samples_per_s": sps, "samples": t.st.samples,
                    "wall_s": base_wall + t0.elapsed().as_secs_f64(),
                }))?;
                window = Window {
                    loss_sum: 0.0,
                    steps: 0,
                    samples: 0,
                    step_time: Duration::ZERO,
                };
            }
            let every = config.validation.every_steps;
            let want_val = every > 0 && t.st.step.is_multiple_of(every);
            if want_val {
                t.validate_now(&net)?;
            }
            if want_val || t.st.step.is_multiple_of(config.checkpoint.every_steps) {
                t.save_last(&net, base_wall, t0)?;
            }
        }
        if t.st.stream.batches == 0 {
            return Err(TrainError::Data(format!(
                "epoch {} yields no batch (batch size {} with drop_last and fewer samples?)",
                t.st.epoch, config.data.batch_size
            )));
        }
        t.st.epoch += 1;
        t.st.stream = StreamPosition {
            epoch: t.st.epoch,
            batches: 0,
        };
        t.st.scheduler.epoch = t.st.epoch;
        let every = config.validation.every_epochs;
        if every > 0 && t.st.epoch.is_multiple_of(every) {
            t.validate_now(&net)?;
        }
        t.save_last(&net, base_wall, t0)?;
    };
    if window.steps > 0 {
        last_window_loss = Some(window.loss_sum / window.steps as f64);
    }
    t.pb.finish_and_clear();
    if t.val_step != Some(t.st.step) {
        t.validate_now(&net)?;
    }
    t.save_last(&net, base_wall, t0)?;
    t.say(&format!(
        "stopped at step {} ({}): {} samples in {:.1} s",
        t.st.step,
        match stop {
            StopReason::MaxSteps => "limits.max_steps",
            StopReason::Epochs => "limits.epochs",
            StopReason::TimeBudget => "limits.max_minutes",
        },
        samples_this_run,
        t0.elapsed().as_secs_f64()
    ));
    let curve_png = crate::curve::write_curve(out)?;
    let best_dir = checkpoint_dir(out, BEST);
    Ok(TrainSummary {
        run_dir: out.to_path_buf(),
        steps: t.st.step,
        steps_this_run: t.st.step - start_step,
        samples: t.st.samples,
        epoch: t.st.epoch,
        wall_s: t0.elapsed().as_secs_f64(),
        samples_per_s: samples_this_run as f64 / total_step_time.as_secs_f64().max(1e-9),
        stop,
        final_train_loss: last_window_loss,
        final_val: t.st.last_val.clone(),
        best: t.st.best.clone(),
        last_checkpoint: last_dir,
        best_checkpoint: (t.best_written || best_dir.join(MODEL_FILE).is_file())
            .then_some(best_dir),
        curve_png,
        skipped_samples: loader.skipped(),
        num_params,
    })
}
