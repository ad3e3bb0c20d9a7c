//! Training throughput on CPU: one optimiser step (forward, MotionCNN NLL, backward, AdamW)
//! on synthetic batches: variant A at the `demo-small` and paper sizes, variant B (`tra-dec-b`)
//! at 2 scenes × 8 targets (the batches of the side-by-side torch timings).
//! Criterion reports elements/s = training samples/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use train::TrainConfig;
use train::net::{TrainedNetwork, adamw, train_step};
use train::throughput::synthetic_batch;

fn bench_preset(c: &mut Criterion, name: &str, batch: usize) {
    let mut config = TrainConfig::preset(name).expect("preset");
    config.data.batch_size = batch;
    let b = synthetic_batch(&config, batch).expect("synthetic batch");
    let device = model::cpu().autodiff();
    device.seed(0);
    let mut net = Some(TrainedNetwork::new(&config.model, &device).expect("model"));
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
                train::net::StepLoss::of(&config),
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
    bench_preset(c, "tra-dec-b", 2);
}

criterion_group!(train_benches, benches);
criterion_main!(train_benches);
