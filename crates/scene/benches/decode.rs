//! Decode throughput of the WOMD readers (MB/s and scenarios/s), one core and all cores.
//!
//! `cargo bench -p scene --bench decode`. Inputs are the real files in `../shared/data/womd`
//! (skipped with a notice when absent), decoded from memory so that disk speed is not measured:
//! framing + CRC checks + protobuf decode + conversion into the scene model.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use prost::Message;
use rayon::prelude::*;
use scene::tfrecord::{Record, RecordReader};
use scene::womd::{proto, scenario_from_proto};

fn load(rel: &str) -> Option<Vec<u8>> {
    let path = testdata::shared_file(rel)?;
    Some(std::fs::read(path).expect("read shared file"))
}

/// Tracks of every Scenario record of `bytes`, decoded by `decode_scenario`.
fn decode_all(bytes: &[u8]) -> usize {
    let path = std::path::Path::new("<bench>");
    RecordReader::new(path, bytes)
        .map(|r| {
            scene::womd::decode_scenario(path, &r.expect("frame"))
                .expect("decode")
                .tracks
                .len()
        })
        .sum()
}

fn decode_examples(bytes: &[u8]) -> usize {
    let path = std::path::Path::new("<bench>");
    RecordReader::new(path, bytes)
        .map(|r| {
            let r: Record = r.expect("frame");
            let ex = scene::womd::tf_example::ExampleScene::decode(path, &r).expect("decode");
            ex.to_scenario().expect("convert").tracks.len()
        })
        .sum()
}

/// What the library decoded with before `wire` was the only decoder: prost's generated
/// messages, then [`scenario_from_proto`]; kept here as the comparison.
fn decode_all_prost(bytes: &[u8]) -> usize {
    let path = std::path::Path::new("<bench>");
    RecordReader::new(path, bytes)
        .map(|r| {
            let msg = proto::Scenario::decode(r.expect("frame").data.as_slice()).expect("decode");
            scenario_from_proto(&msg).expect("convert").tracks.len()
        })
        .sum()
}

/// (benchmark name, file under `../shared`, decoder returning the number of tracks).
type Case = (&'static str, &'static str, fn(&[u8]) -> usize);

fn bench(c: &mut Criterion) {
    let threads = rayon::current_num_threads();
    let cases: [Case; 3] = [
        (
            "womd_scenario_637f",
            "data/womd/motion_data_one_scenario.tfrecord",
            decode_all,
        ),
        (
            "womd_scenario_ee51",
            "data/womd/womd_scenario_input.tfrecord",
            decode_all,
        ),
        (
            "womd_tf_example",
            "data/womd/motion_data_one_example.tfrecord",
            decode_examples,
        ),
    ];
    for (name, rel, decode) in cases {
        let Some(bytes) = load(rel) else { continue };
        let mut group = c.benchmark_group(name);
        group.throughput(Throughput::Bytes(bytes.len() as u64));
        group.bench_function("1 core", |b| b.iter(|| decode(&bytes)));
        // All cores: one scenario per task, as a shard reader over many files would run.
        let copies = threads * 4;
        group.throughput(Throughput::Bytes((bytes.len() * copies) as u64));
        group.bench_function(format!("{threads} cores x{copies} scenarios"), |b| {
            b.iter(|| {
                (0..copies)
                    .into_par_iter()
                    .map(|_| decode(&bytes))
                    .sum::<usize>()
            })
        });
        group.finish();
    }
    // The Scenario decoder on the same bytes, one core: the hand decoder (`womd::wire`, what
    // `decode_scenario` runs) against prost + conversion (the library's decoder before), and the prost
    // path's parts: the framing and CRCs both pay, prost's decode into its generated structs,
    // and the conversion of those into the scene model (the copies a leaner prost path could
    // save at most).
    for (name, rel) in [
        (
            "decoders_637f",
            "data/womd/motion_data_one_scenario.tfrecord",
        ),
        ("decoders_ee51", "data/womd/womd_scenario_input.tfrecord"),
    ] {
        let Some(bytes) = load(rel) else { continue };
        let path = std::path::Path::new("<bench>");
        let messages: Vec<proto::Scenario> = RecordReader::new(path, bytes.as_slice())
            .map(|r| proto::Scenario::decode(r.expect("frame").data.as_slice()).expect("decode"))
            .collect();
        let mut group = c.benchmark_group(name);
        group.throughput(Throughput::Bytes(bytes.len() as u64));
        group.bench_function("wire", |b| b.iter(|| decode_all(&bytes)));
        group.bench_function("prost", |b| b.iter(|| decode_all_prost(&bytes)));
        group.bench_function("framing + CRC only", |b| {
            b.iter(|| {
                RecordReader::new(path, bytes.as_slice())
                    .map(|r| r.expect("frame").data.len())
                    .sum::<usize>()
            })
        });
        group.bench_function("prost decode only", |b| {
            b.iter(|| {
                RecordReader::new(path, bytes.as_slice())
                    .map(|r| {
                        proto::Scenario::decode(r.expect("frame").data.as_slice())
                            .expect("decode")
                            .tracks
                            .len()
                    })
                    .sum::<usize>()
            })
        });
        group.bench_function("conversion only", |b| {
            b.iter(|| {
                messages
                    .iter()
                    .map(|m| scenario_from_proto(m).expect("convert").tracks.len())
                    .sum::<usize>()
            })
        });
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
