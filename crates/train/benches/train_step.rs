//! Training throughput on CPU: one optimiser step (forward, MotionCNN NLL, backward, AdamW)
//! of variant A on synthetic batches, for the `demo-small` preset and the paper-sized model.
//! Criterion reports elements/s = training samples/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use train::TrainConfig;
use train::data::{batch_of_rows, synthetic_rows};
use train::net::{Batch, Net, adamw, train_step};

/// `batch` samples of variant A, or `batch` scenes of variant B from a small synthetic
/// Scenario shard.
fn make_batch(config: &TrainConfig, batch: usize) -> Batch {
    if config.variant() == "a" {
        let (rows, _) = synthetic_rows(&synth::SynthConfig::default(), 1, 0, 6, &config.data)
            .expect("synthetic samples");
        assert!(
            rows.len() >= batch,
            "{} samples for batch {batch}",
            rows.len()
        );
        let picked: Vec<_> = rows.iter().take(batch).collect();
        return Batch::A(batch_of_rows(&picked));
    }
    let dir = std::env::temp_dir().join(format!("train-bench-{}", std::process::id()));
    let summary = synth::write_dataset(
        &synth::SynthConfig::default(),
        &dir,
        batch + 1,
        1,
        synth::OutputFormat::Womd,
        batch + 1,
        |_| {},
    )
    .expect("synthetic shard");
    let mut sc = features::stream::BStreamConfig::training(summary.files);
    sc.batch_size = batch;
    let b = features::stream::BBatchStream::new(sc)
        .expect("stream")
        .next()
        .expect("a batch")
        .expect("a valid batch");
    let _ = std::fs::remove_dir_all(&dir);
    Batch::B(b)
}

fn bench_preset(c: &mut Criterion, name: &str, batch: usize) {
    let mut config = TrainConfig::preset(name).expect("preset");
    config.data.batch_size = batch;
    let b = make_batch(&config, batch);
    let device = model::cpu().autodiff();
    device.seed(0);
    let mut net = Some(Net::new(&config.model, &device).expect("model"));
    let mut optim = adamw(&config.optimizer);
    let mut g = c.benchmark_group("train_step");
    g.sample_size(10);
    g.throughput(Throughput::Elements(batch as u64));
    g.bench_function(format!("{name}/batch{batch}"), |bencher| {
        bencher.iter(|| {
            let n = net.take().expect("network");
            let (n, loss, _) = train_step(
                n,
                &mut optim,
                &b,
                train::config::Objective::Motion,
                1e-4,
                config.optimizer.grad_clip_norm,
                &device,
            )
            .expect("step");
            assert!(loss.is_finite());
            net = Some(n);
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_preset(c, "demo-small", 16);
    bench_preset(c, "paper-a", 8);
    bench_preset(c, "tra-dec-b", 1);
}

criterion_group!(train_benches, benches);
criterion_main!(train_benches);
