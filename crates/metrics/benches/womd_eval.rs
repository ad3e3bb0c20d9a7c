//! End-to-end WOMD evaluation speed on the largest fixture case (`synth_all_mixture`: 26
//! scenarios in 5 TFRecord files, 126 predicted objects): read shards + submission, compute
//! every metric. Compare objects/s with the official op timing in the fixture README.

use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use metrics::{MotionMetricsConfig, evaluate_womd};

fn fixture(rel: &str) -> PathBuf {
    testdata::shared_root()
        .join("fixtures/womd-metrics")
        .join(rel)
}

fn bench(c: &mut Criterion) {
    let shards: Vec<PathBuf> = ["synth_a", "synth_b", "synth_c", "synth_d", "synth_e"]
        .iter()
        .map(|s| fixture(&format!("{s}.tfrecord")))
        .collect();
    let submission = fixture("synth_all_mixture.binproto");
    if !submission.exists() {
        eprintln!(
            "notice: {} missing; benchmark skipped",
            submission.display()
        );
        return;
    }
    let config = MotionMetricsConfig::challenge();
    let objects = evaluate_womd(&shards, &submission, &config)
        .expect("fixture evaluates")
        .counts
        .predicted_objects;
    let mut g = c.benchmark_group("womd_evaluate");
    g.throughput(Throughput::Elements(objects as u64));
    g.bench_function("synth_all_mixture_end_to_end", |b| {
        b.iter(|| evaluate_womd(&shards, &submission, &config).expect("evaluates"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
