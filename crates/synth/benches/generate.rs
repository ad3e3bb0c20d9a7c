//! Scenarios per second: generation alone, and generation plus writing WOMD shards.
//! Run: `cargo bench -p synth --bench generate`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use synth::{OutputFormat, SynthConfig, generate_scenario, write_dataset};

fn bench(c: &mut Criterion) {
    let cfg = SynthConfig::default();
    let mut g = c.benchmark_group("synth");
    g.throughput(Throughput::Elements(1));
    let mut index = 0u64;
    g.bench_function("generate_scenario", |b| {
        b.iter(|| {
            index += 1;
            black_box(generate_scenario(&cfg, 1, index).unwrap())
        })
    });
    let n = 32;
    g.throughput(Throughput::Elements(n as u64));
    g.sample_size(10);
    let dir = std::env::temp_dir().join(format!("synth-bench-{}", std::process::id()));
    g.bench_function("write_dataset_womd_32", |b| {
        b.iter(|| {
            black_box(write_dataset(&cfg, &dir, n, 9, OutputFormat::Womd, 16, |_| {}).unwrap())
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
