//! Samples per second of both variants from raw TFRecord bytes, on one core and on all cores.
//!
//! - variant A: decode + stage 1 + stage 2 per scene (one sample per target agent), from
//!   `shared/data/womd/motion_data_one_example.tfrecord` (WOMD v1.0 tf.Example) when present,
//!   else from synthetic WOMD Scenario records.
//! - variant B: decode + packing + pre-processing per scene (one sample = one scene with 8
//!   targets), from `shared/data/womd/motion_data_one_scenario.tfrecord` and
//!   `womd_scenario_input.tfrecord` when present, else synthetic Scenario records.
//!
//! - variant B per phase (`variant_b_phases`): decode only, packing only and pre-processing
//!   only, each on pre-computed inputs, one core.
//!
//! `cargo bench -p features --bench samples`

use std::path::{Path, PathBuf};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;
use scene::tfrecord::{Record, RecordReader};

use features::a::sample::{AOptions, a_samples};
use features::b::pack::{PackOptions, pack_scenario};
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::source::{RecordKind, example_arrays, scenario};

/// Records of a file with their kind.
fn records(path: &Path) -> Vec<(PathBuf, RecordKind, Record)> {
    let kind = RecordKind::of_shard(path).expect("kind").expect("records");
    RecordReader::open(path)
        .expect("open")
        .map(|r| (path.to_path_buf(), kind, r.expect("record")))
        .collect()
}

/// Synthetic WOMD Scenario records (used when the real files are absent).
fn synthetic(n: usize) -> Vec<(PathBuf, RecordKind, Record)> {
    let dir = std::env::temp_dir().join("features-bench-synth");
    synth::write_dataset(
        &synth::SynthConfig::default(),
        &dir,
        n,
        1,
        synth::OutputFormat::Womd,
        n,
        |_| {},
    )
    .expect("synthetic world");
    scene::inputs::expand(&[&dir])
        .expect("shards")
        .iter()
        .flat_map(|p| records(p))
        .collect()
}

fn a_scene(r: &(PathBuf, RecordKind, Record), opts: &AOptions) -> usize {
    let arrays = example_arrays(r.1, &r.0, &r.2).expect("arrays");
    a_samples(&arrays, opts).expect("samples").len()
}

fn b_scene(r: &(PathBuf, RecordKind, Record)) -> usize {
    let s = scenario(r.1, &r.0, &r.2).expect("scenario");
    let p = pack_scenario(&s, &PackOptions::default()).expect("pack");
    let x = preprocess(&p, &PreprocessOptions::default());
    x.ref_idx.len() / 8
}

fn bench(c: &mut Criterion) {
    let threads = rayon::current_num_threads();
    // Variant A.
    let recs = match testdata::shared_file("data/womd/motion_data_one_example.tfrecord") {
        Some(p) => records(&p),
        None => synthetic(4),
    };
    let opts = AOptions::default();
    let per_pass: usize = recs.iter().map(|r| a_scene(r, &opts)).sum();
    let mut g = c.benchmark_group("variant_a");
    g.sample_size(20);
    g.throughput(Throughput::Elements(per_pass as u64));
    g.bench_function(format!("one_core_{}_scenes", recs.len()), |b| {
        b.iter(|| recs.iter().map(|r| a_scene(r, &opts)).sum::<usize>())
    });
    let copies = 4 * threads;
    g.throughput(Throughput::Elements((per_pass * copies) as u64));
    g.bench_function(format!("all_cores_{}x{}_scenes", copies, recs.len()), |b| {
        b.iter(|| {
            (0..copies)
                .into_par_iter()
                .map(|_| recs.iter().map(|r| a_scene(r, &opts)).sum::<usize>())
                .sum::<usize>()
        })
    });
    g.finish();

    // Variant B: one sample = one scene.
    let mut recs = Vec::new();
    for f in [
        "data/womd/motion_data_one_scenario.tfrecord",
        "data/womd/womd_scenario_input.tfrecord",
    ] {
        if let Some(p) = testdata::shared_file(f) {
            recs.extend(records(&p));
        }
    }
    if recs.is_empty() {
        recs = synthetic(4);
    }
    let mut g = c.benchmark_group("variant_b");
    g.sample_size(20);
    g.throughput(Throughput::Elements(recs.len() as u64));
    g.bench_function(format!("one_core_{}_scenes", recs.len()), |b| {
        b.iter(|| recs.iter().map(b_scene).sum::<usize>())
    });
    g.throughput(Throughput::Elements((recs.len() * copies) as u64));
    g.bench_function(format!("all_cores_{}x{}_scenes", copies, recs.len()), |b| {
        b.iter(|| {
            (0..copies)
                .into_par_iter()
                .map(|_| recs.iter().map(b_scene).sum::<usize>())
                .sum::<usize>()
        })
    });
    g.finish();

    // Variant B per phase on one core, each on the previous phase's output prepared outside
    // the timed loop: decode (record -> Scenario), pack (Scenario -> PackedScene), preprocess
    // (PackedScene -> one-scene BBatch). The three add up to `variant_b/one_core` per scene.
    let scenes: Vec<_> = recs
        .iter()
        .map(|r| scenario(r.1, &r.0, &r.2).expect("scenario"))
        .collect();
    let packed: Vec<_> = scenes
        .iter()
        .map(|s| pack_scenario(s, &PackOptions::default()).expect("pack"))
        .collect();
    let mut g = c.benchmark_group("variant_b_phases");
    g.sample_size(20);
    g.throughput(Throughput::Elements(recs.len() as u64));
    g.bench_function(format!("decode_{}_scenes", recs.len()), |b| {
        b.iter(|| {
            recs.iter()
                .map(|r| scenario(r.1, &r.0, &r.2).expect("scenario").tracks.len())
                .sum::<usize>()
        })
    });
    g.bench_function(format!("pack_{}_scenes", recs.len()), |b| {
        b.iter(|| {
            scenes
                .iter()
                .map(|s| {
                    pack_scenario(s, &PackOptions::default())
                        .expect("pack")
                        .map
                        .id
                        .len()
                })
                .sum::<usize>()
        })
    });
    g.bench_function(format!("preprocess_{}_scenes", recs.len()), |b| {
        b.iter(|| {
            packed
                .iter()
                .map(|p| preprocess(p, &PreprocessOptions::default()).ref_idx.len())
                .sum::<usize>()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
