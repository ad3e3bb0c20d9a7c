//! Data-parallel training: a batch split over several replicas (here the CPU named two or three
//! times, shards run one after another) trains to the same weights as one device with the same
//! global batch, up to float reordering — for variant A with uneven shards and for variant B,
//! whose HPTR loss divides by counts over the whole batch. Runs that cannot be split are
//! refused before they start.

use std::path::{Path, PathBuf};

use model::device::DeviceSpec;
use model::store::TensorMap;
use model::{ModelAConfig, ModelBConfig, ModelConfig};
use train::checkpoint::{LAST, MODEL_FILE, checkpoint_dir};
use train::config::{Objective, Targets};
use train::data_parallel::shard_ranges;
use train::{DataSource, RunOptions, TrainConfig, TrainData, TrainError};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("train-dp-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn on(devices: usize) -> RunOptions {
    RunOptions {
        resume: false,
        progress: false,
        verbose: false,
        devices: vec![DeviceSpec::Cpu; devices],
    }
}

fn tiny_a(batch: usize, steps: u64) -> TrainConfig {
    let mut c = TrainConfig::demo_small();
    let mut m = ModelAConfig::small_a();
    m.projector = model::Projector::None;
    m.horizon = 20;
    m.subsampling = 5;
    // Dropout draws depend on the tensor shapes, so they differ between one batch and its
    // shards; the comparison needs a deterministic forward.
    m.dropout = 0.0;
    c.model = ModelConfig::A(m);
    c.data.batch_size = batch;
    c.data.max_tokens = 64;
    c.data.targets = Targets::AllValidNow;
    c.limits.max_steps = Some(steps);
    c.limits.max_minutes = None;
    c.limits.epochs = None;
    c.schedule.t_max = steps;
    c.schedule.warmup_steps = 1;
    c.validation.every_steps = 0;
    c.checkpoint.every_steps = steps;
    c.checkpoint.log_every_steps = 1;
    c
}

/// AdamW's `m / (sqrt(v) + eps)` turns a gradient that is float noise (e.g. the key bias of an
/// attention layer, whose true gradient is 0 because softmax ignores a constant logit shift)
/// into a full `lr`-sized step whose sign is the noise's. With `eps` far above the gradients,
/// the update is ~`lr * m`, so weight differences measure gradient differences.
fn gradient_sized_updates(c: &mut TrainConfig) {
    c.optimizer.epsilon = 10.0;
    c.optimizer.lr = 0.5;
    c.optimizer.weight_decay = 0.0;
}

fn synthetic(count: u64) -> TrainData {
    TrainData {
        train: DataSource::Synthetic {
            config: synth::SynthConfig::default(),
            seed: 5,
            first: 0,
            count,
        },
        val: None,
    }
}

/// Final weights of a run.
fn weights(run: &Path) -> TensorMap {
    TensorMap::read_safetensors(checkpoint_dir(run, LAST).join(MODEL_FILE)).unwrap()
}

/// Largest |a - b| over all weights (both runs have the same tensors).
fn max_weight_diff(a: &TensorMap, b: &TensorMap) -> f32 {
    assert_eq!(
        a.tensors.keys().collect::<Vec<_>>(),
        b.tensors.keys().collect::<Vec<_>>()
    );
    let mut worst = 0f32;
    for (name, ta) in &a.tensors {
        let (va, vb) = (ta.to_f32(), b.tensors[name].to_f32());
        assert_eq!(va.len(), vb.len(), "{name}");
        for (x, y) in va.iter().zip(&vb) {
            worst = worst.max((x - y).abs());
        }
    }
    worst
}

/// The training losses logged per step.
fn losses(run: &Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "train")
        .map(|v| v["loss"].as_f64().unwrap())
        .collect()
}

fn assert_same_training(one: &Path, many: &Path, tol: f32) {
    let (la, lb) = (losses(one), losses(many));
    assert_eq!(la.len(), lb.len());
    assert_ne!(la.first(), la.last(), "training changed nothing: {la:?}");
    for (s, (a, b)) in la.iter().zip(&lb).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5 * a.abs().max(1.0),
            "step {}: one device {a}, sharded {b}",
            s + 1
        );
    }
    let d = max_weight_diff(&weights(one), &weights(many));
    assert!(d <= tol, "weights differ by {d}");
}

#[test]
fn shards_cover_the_batch_in_order_with_sizes_differing_by_at_most_one() {
    assert_eq!(shard_ranges(10, 3), vec![0..4, 4..7, 7..10]);
    assert_eq!(shard_ranges(4, 2), vec![0..2, 2..4]);
    assert_eq!(shard_ranges(2, 4), vec![0..1, 1..2]);
    assert_eq!(shard_ranges(5, 1), vec![0..5]);
    assert!(shard_ranges(0, 2).is_empty());
}

#[test]
fn variant_a_on_two_and_three_replicas_equals_one_device() {
    let _rng = model::seeded_rng::exclusive();
    // 5 samples per batch: shards of 3 + 2 and 2 + 2 + 1.
    let mut cfg = tiny_a(5, 6);
    gradient_sized_updates(&mut cfg);
    let data = synthetic(3);
    let one = scratch("a1");
    train::run(&cfg, &data, &one, &on(1)).unwrap();
    for n in [2, 3] {
        let many = scratch(&format!("a{n}"));
        let s = train::run(&cfg, &data, &many, &on(n)).unwrap();
        assert_eq!(s.steps, 6);
        assert_eq!(s.samples, 30);
        assert_same_training(&one, &many, 1e-5);
    }
}

#[test]
fn variant_b_with_batch_wide_loss_counts_equals_one_device() {
    let _rng = model::seeded_rng::exclusive();
    let world = scratch("b-world");
    let summary = synth::write_dataset(
        &synth::SynthConfig::default(),
        &world,
        3,
        9,
        synth::OutputFormat::Womd,
        3,
        |_| {},
    )
    .unwrap();
    let mut cfg = TrainConfig::tra_dec_b();
    let mut m = ModelBConfig::small_b();
    m.dropout = 0.0;
    m.geglu_dropout = 0.0;
    cfg.model = ModelConfig::B(m);
    cfg.data.batch_size = 3;
    cfg.data.shuffle_buffer = 3;
    cfg.limits.epochs = None;
    cfg.limits.max_steps = Some(2);
    cfg.validation.every_steps = 0;
    cfg.checkpoint.every_steps = 2;
    cfg.checkpoint.log_every_steps = 1;
    gradient_sized_updates(&mut cfg);
    let data = TrainData {
        train: DataSource::Shards(summary.files),
        val: None,
    };
    let one = scratch("b1");
    train::run(&cfg, &data, &one, &on(1)).unwrap();
    let many = scratch("b2");
    train::run(&cfg, &data, &many, &on(2)).unwrap();
    assert_same_training(&one, &many, 1e-5);
}

#[test]
fn runs_that_cannot_be_split_are_refused_before_training() {
    let _rng = model::seeded_rng::exclusive();
    let data = synthetic(1);
    let err = train::run(&tiny_a(2, 1), &data, &scratch("small"), &on(3)).unwrap_err();
    assert!(
        matches!(&err, TrainError::Config(m) if m.contains("3 devices share batches of 2")),
        "{err}"
    );
    let pre = tiny_a(4, 1)
        .into_pretraining(model::Projector::MeanVar)
        .unwrap();
    assert_eq!(pre.objective, Objective::Pretrain);
    let err = train::run(&pre, &data, &scratch("pre"), &on(2)).unwrap_err();
    assert!(
        err.to_string().contains("pre-training on several devices"),
        "{err}"
    );
    let none = RunOptions {
        devices: Vec::new(),
        ..on(1)
    };
    let err = train::run(&tiny_a(4, 1), &data, &scratch("none"), &none).unwrap_err();
    assert!(err.to_string().contains("no training device"), "{err}");
}
