//! Samples per second of variant A from raw TFRecord bytes (decode + stage 1 + stage 2), on one
//! core and on all cores. Needs `shared/data/womd/motion_data_one_example.tfrecord`.
//!
//! `cargo bench -p features --bench samples`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;
use scene::tfrecord::RecordReader;
use scene::womd::tf_example::ExampleScene;

use features::a::example::ExampleArrays;
use features::a::sample::{AOptions, a_samples};

fn scene_samples(path: &std::path::Path, rec: &scene::tfrecord::Record, opts: &AOptions) -> usize {
    let ex = ExampleScene::decode(path, rec).expect("decode");
    let arrays = ExampleArrays::from_example(&ex).expect("arrays");
    a_samples(&arrays, opts).expect("samples").len()
}

fn bench(c: &mut Criterion) {
    let Some(path) = testdata::shared_file("data/womd/motion_data_one_example.tfrecord") else {
        return;
    };
    let rec = RecordReader::open(&path)
        .expect("open")
        .next()
        .expect("one record")
        .expect("record");
    let opts = AOptions::default();
    let per_scene = scene_samples(&path, &rec, &opts);
    let mut g = c.benchmark_group("variant_a");
    g.sample_size(20);
    g.throughput(Throughput::Elements(per_scene as u64));
    g.bench_function("one_core_scene", |b| {
        b.iter(|| scene_samples(&path, &rec, &opts))
    });
    let copies = 4 * rayon::current_num_threads();
    g.throughput(Throughput::Elements((per_scene * copies) as u64));
    g.bench_function(format!("all_cores_{copies}_scenes"), |b| {
        b.iter(|| {
            (0..copies)
                .into_par_iter()
                .map(|_| scene_samples(&path, &rec, &opts))
                .sum::<usize>()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
