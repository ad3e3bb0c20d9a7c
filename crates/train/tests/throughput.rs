//! Training throughput (`redmotion bench --train`): the measured steps are real optimiser steps
//! on a synthetic batch of the requested size, for both variants, on one device and split
//! across replicas; impossible requests are refused.

use model::device::DeviceSpec;
use model::{ModelAConfig, ModelBConfig, ModelConfig};
use train::TrainError;
use train::net::Batch;
use train::throughput::{ThroughputConfig, measure, synthetic_batch};

fn tiny_a(batch_size: usize, steps: usize) -> ThroughputConfig {
    let mut cfg = ThroughputConfig::preset("demo-small", batch_size, steps).unwrap();
    let mut m = ModelAConfig::small_a();
    m.projector = model::Projector::None;
    cfg.config.model = ModelConfig::A(m);
    cfg.config.data.max_tokens = 64;
    cfg
}

#[test]
fn variant_a_steps_are_timed_and_counted() {
    let _rng = model::seeded_rng::exclusive();
    let r = measure(&tiny_a(3, 4)).unwrap();
    assert_eq!((r.variant, r.batch_size, r.agents_per_step), ("a", 3, 3));
    assert_eq!(r.step_ms.len(), 4, "the warm-up step is not timed");
    assert!(r.step_ms.iter().all(|&t| t > 0.0 && t.is_finite()));
    let mut sorted = r.step_ms.clone();
    sorted.sort_by(f64::total_cmp);
    assert_eq!(r.median_step_ms, 0.5 * (sorted[1] + sorted[2]));
    assert!((r.samples_per_s - 3e3 / r.median_step_ms).abs() < 1e-9);
    assert!(r.last_loss.is_finite());
    assert!(r.params > 0);
    let text = r.to_string();
    assert!(
        text.contains("batch 3 on cpu") && text.contains("samples/s"),
        "{text}"
    );
}

#[test]
fn variant_b_counts_eight_agents_per_scene() {
    let _rng = model::seeded_rng::exclusive();
    let mut cfg = ThroughputConfig::preset("tra-dec-b", 2, 1).unwrap();
    cfg.config.model = ModelConfig::B(ModelBConfig::small_b());
    let r = measure(&cfg).unwrap();
    assert_eq!((r.variant, r.batch_size, r.agents_per_step), ("b", 2, 16));
    assert_eq!(r.step_ms.len(), 1);
    assert!((r.agents_per_s - 8.0 * r.samples_per_s).abs() < 1e-9);
    assert!(r.to_string().contains("scenes/s"));
}

#[test]
fn synthetic_batches_have_the_requested_size() {
    let a = ThroughputConfig::preset("paper-a", 40, 1).unwrap().config;
    match synthetic_batch(&a, 40).unwrap() {
        Batch::A(b) => assert_eq!(b.size, 40),
        Batch::B(_) => panic!("variant A config gave a B batch"),
    }
    let b = ThroughputConfig::preset("tra-dec-b", 3, 1).unwrap().config;
    match synthetic_batch(&b, 3).unwrap() {
        Batch::B(b) => assert_eq!(b.size(), 3),
        Batch::A(_) => panic!("variant B config gave an A batch"),
    }
    assert!(matches!(synthetic_batch(&a, 0), Err(TrainError::Config(_))));
}

#[test]
fn data_parallel_throughput_splits_the_batch() {
    let _rng = model::seeded_rng::exclusive();
    let mut cfg = tiny_a(4, 2);
    cfg.devices = vec![DeviceSpec::Cpu; 2];
    let r = measure(&cfg).unwrap();
    assert_eq!(r.devices.len(), 2);
    assert!(r.to_string().contains("on cpu,cpu"));
    cfg.batch_size = 1;
    let err = measure(&cfg).unwrap_err();
    assert!(
        err.to_string().contains("2 devices share batches of 1"),
        "{err}"
    );
    cfg.batch_size = 4;
    cfg.steps = 0;
    assert!(matches!(measure(&cfg), Err(TrainError::Config(_))));
}
