//! Decode throughput of the real AV2 scenario (parquet + map JSON, from memory), on one thread
//! and with rayon over in-memory copies on all cores; plus the map part alone.
//!
//! `cargo bench -p av2 --bench decode`. MB/s counts the parquet and JSON bytes together.

use std::hint::black_box;
use std::path::{Path, PathBuf};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;

const REAL_DIR: &str = "data/av2/0a1e6f0a-1817-4a98-b02e-db8c9327d151";

struct Input {
    parquet: bytes::Bytes,
    map: Vec<u8>,
    parquet_name: PathBuf,
    map_name: PathBuf,
}

fn input() -> Option<Input> {
    let dir = testdata::shared_file(REAL_DIR)?;
    let (p, m) = av2::scenario_files(&dir).expect("real scenario folder");
    Some(Input {
        parquet: bytes::Bytes::from(std::fs::read(&p).expect("read parquet")),
        map: std::fs::read(&m).expect("read map"),
        parquet_name: p,
        map_name: m,
    })
}

fn decode(inp: &Input) -> scene::Scenario {
    av2::read_scenario_bytes(
        inp.parquet.clone(),
        &inp.map,
        &inp.parquet_name,
        &inp.map_name,
    )
    .expect("decode")
}

fn benches(c: &mut Criterion) {
    let Some(inp) = input() else {
        eprintln!("notice: AV2 decode bench skipped, real scenario not found");
        return;
    };
    let bytes = (inp.parquet.len() + inp.map.len()) as u64;
    let threads = rayon::current_num_threads();
    // Several copies per core so that the parallel run is not dominated by the last straggler.
    let copies = threads * 8;
    let many: Vec<&Input> = (0..copies).map(|_| &inp).collect();

    for (group, throughput_one, throughput_many) in [
        (
            "av2_decode_bytes",
            Throughput::Bytes(bytes),
            Throughput::Bytes(bytes * copies as u64),
        ),
        (
            "av2_decode_scenarios",
            Throughput::Elements(1),
            Throughput::Elements(copies as u64),
        ),
    ] {
        let mut g = c.benchmark_group(group);
        g.throughput(throughput_one);
        g.bench_function("single_thread", |b| b.iter(|| black_box(decode(&inp))));
        g.throughput(throughput_many);
        g.bench_function(format!("rayon_{threads}_threads"), |b| {
            b.iter(|| {
                let n: usize = many.par_iter().map(|i| decode(i).tracks.len()).sum();
                black_box(n)
            })
        });
        g.finish();
    }

    let mut g = c.benchmark_group("av2_map_only");
    g.throughput(Throughput::Bytes(inp.map.len() as u64));
    g.bench_function("parse_and_centerlines", |b| {
        b.iter(|| {
            let m = av2::map::parse_map_json(&inp.map, Path::new("map.json")).expect("map");
            black_box(av2::map::map_features(&m, Path::new("map.json")).expect("features"))
        })
    });
    g.finish();
}

criterion_group! {
    name = decode_benches;
    config = Criterion::default()
        .sample_size(30)
        .measurement_time(std::time::Duration::from_secs(4))
        .warm_up_time(std::time::Duration::from_secs(1));
    targets = benches
}
criterion_main!(decode_benches);
