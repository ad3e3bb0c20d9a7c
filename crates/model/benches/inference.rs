//! Criterion benchmark: inference latency of both variants for 1, 8 and 64 agents.

use criterion::{Criterion, criterion_group, criterion_main};

/// The allocator the `redmotion` binary uses (see crates/cli/src/main.rs), so both report the
/// same latency.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
use model::bench::{synthetic_a, synthetic_b};
use model::{BTensors, ModelAConfig, ModelBConfig, RedMotionA, RedMotionB, to_vec};

fn inference(c: &mut Criterion) {
    let device = model::cpu();
    let ca = ModelAConfig::paper_a();
    let a = RedMotionA::new(&ca, &device).expect("model A");
    let cb = ModelBConfig::tra_dec_b();
    let b = RedMotionB::new(&cb, &device).expect("model B");
    let mut g = c.benchmark_group("inference");
    g.sample_size(10);
    for agents in [1usize, 8, 64] {
        let xa = synthetic_a(agents, 1200);
        g.bench_function(format!("A/{agents}"), |bench| {
            bench.iter(|| {
                let out = a.forward(&xa.to_batch(&ca, &device).expect("batch"));
                to_vec(out.traj)
            })
        });
        let xb = synthetic_b(&cb, agents);
        g.bench_function(format!("B/{agents}"), |bench| {
            bench.iter(|| {
                let out = b.forward(&BTensors::new(&xb, &cb, &device).expect("batch"));
                to_vec(out.pred)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, inference);
criterion_main!(benches);
