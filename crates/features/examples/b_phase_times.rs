//! Per-phase timings of variant B on one TFRecord file (decode, packing, pre-processing, file
//! serialisation), medians over repeated runs on the current thread:
//! `cargo run --release -p features --example b_phase_times -- FILE.tfrecord [REPEATS]`.

use std::time::Instant;

use features::b::pack::{PackOptions, pack_scenario};
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::source::{RecordKind, scenario};
use scene::tfrecord::RecordReader;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = std::path::PathBuf::from(args.next().ok_or("usage: b_phase_times FILE [REPEATS]")?);
    let repeats: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(20);
    let kind = RecordKind::of_shard(&path)?.ok_or("empty file")?;
    for rec in RecordReader::open(&path)? {
        let rec = rec?;
        let (mut d, mut p, mut q, mut w) = (vec![], vec![], vec![], vec![]);
        for _ in 0..repeats {
            let t0 = Instant::now();
            let s = scenario(kind, &path, &rec)?;
            let t1 = Instant::now();
            let packed = pack_scenario(&s, &PackOptions::default())?;
            let t2 = Instant::now();
            let inputs = preprocess(&packed, &PreprocessOptions::default());
            let t3 = Instant::now();
            let bytes = inputs.scene_file(0).to_bytes(&path)?;
            let t4 = Instant::now();
            std::hint::black_box(bytes);
            d.push((t1 - t0).as_secs_f64() * 1e3);
            p.push((t2 - t1).as_secs_f64() * 1e3);
            q.push((t3 - t2).as_secs_f64() * 1e3);
            w.push((t4 - t3).as_secs_f64() * 1e3);
        }
        println!(
            "record {}: decode {:.2} ms, pack {:.2} ms, preprocess {:.2} ms, serialise {:.2} ms",
            rec.index,
            median(d),
            median(p),
            median(q),
            median(w)
        );
    }
    Ok(())
}
