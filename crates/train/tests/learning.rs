//! A test that fails when nothing is learned: a tiny variant-A network trained for a fixed
//! number of steps on a few synthetic scenes must beat the constant-velocity baseline on
//! held-out scenes by a margin, and the same run with the learning rate at (nearly) 0 must
//! not, so that the comparison can fail at all. The numbers are the training run's own
//! validation (`train::validate`: minADE over the 6 modes at 10 Hz against its
//! constant-velocity line), on 3 scenes the network never saw.

use std::path::PathBuf;

use model::{ModelAConfig, ModelConfig};
use train::config::Targets;
use train::data::DataSource;
use train::{RunOptions, TrainConfig, TrainData};

/// Optimiser steps: about 4 s on 2 cores.
const STEPS: u64 = 500;

fn config(lr: f64) -> TrainConfig {
    let mut c = TrainConfig::demo_small();
    let mut m = ModelAConfig::small_a();
    m.projector = model::Projector::None;
    // 8 s, as the benchmark: at 3 s the synthetic world's traffic is nearly constant-velocity
    // and a few hundred steps on a dozen scenes do not beat it (measured: 1.05-1.3x).
    m.horizon = 80;
    m.subsampling = 5;
    c.model = ModelConfig::A(m);
    c.optimizer.lr = lr;
    c.data.batch_size = 8;
    c.data.max_tokens = 64;
    c.data.targets = Targets::AllValidNow;
    c.limits.max_steps = Some(STEPS);
    c.limits.max_minutes = None;
    c.limits.epochs = None;
    c.schedule.t_max = STEPS;
    c.schedule.warmup_steps = 10;
    c.validation.every_steps = STEPS;
    c.checkpoint.every_steps = STEPS;
    c.checkpoint.log_every_steps = 50;
    c
}

fn data() -> TrainData {
    let world = synth::SynthConfig::default();
    TrainData {
        train: DataSource::Synthetic {
            config: world.clone(),
            seed: 11,
            first: 0,
            count: 12,
        },
        // Held out: other scenes of the same world.
        val: Some(DataSource::Synthetic {
            config: world,
            seed: 11,
            first: 1000,
            count: 3,
        }),
    }
}

fn ratio(lr: f64, tag: &str) -> f64 {
    let out: PathBuf =
        std::env::temp_dir().join(format!("train-learning-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let options = RunOptions {
        progress: false,
        verbose: false,
        ..RunOptions::default()
    };
    let s = train::run(&config(lr), &data(), &out, &options).unwrap();
    assert_eq!(s.steps, STEPS);
    let val = s.final_val.expect("validation ran");
    let _ = std::fs::remove_dir_all(&out);
    let (model, cv) = (
        val.min_ade_10hz,
        val.cv_min_ade_10hz.expect("variant A has a CV line"),
    );
    println!(
        "lr {lr}: held-out minADE {model:.3} m, constant velocity {cv:.3} m ({} samples)",
        val.samples
    );
    model / cv
}

#[test]
fn training_beats_constant_velocity_and_a_frozen_network_does_not() {
    let _rng = model::seeded_rng::exclusive();
    // Measured (2 cores, 2026-12-20): 0.55 trained, 1.51 frozen.
    let learned = ratio(3e-3, "learned");
    // The config refuses a learning rate of 0; 1e-12 moves no weight measurably.
    let frozen = ratio(1e-12, "frozen");
    assert!(
        learned < 0.75,
        "trained: minADE / constant velocity = {learned:.3}"
    );
    assert!(
        frozen > 1.0,
        "lr ~0: minADE / constant velocity = {frozen:.3}"
    );
}
