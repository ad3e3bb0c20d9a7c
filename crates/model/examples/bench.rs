//! Print the `model::bench` table (what `redmotion bench` shows), one row at a time.
//! `cargo run -p model --release --example bench [runs] [agents,...] [a|b]`

fn main() {
    let mut cfg = model::bench::BenchConfig::default();
    let args: Vec<String> = std::env::args().collect();
    if let Some(n) = args.get(1).and_then(|s| s.parse().ok()) {
        cfg.runs = n;
        cfg.runs_large = n.min(cfg.runs_large);
    }
    if let Some(n) = std::env::var("BENCH_RUNS_LARGE")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        cfg.runs_large = n;
    }
    if let Some(list) = args.get(2) {
        cfg.agents = list.split(',').filter_map(|s| s.parse().ok()).collect();
    }
    if let Some(v) = args.get(3) {
        cfg.variants = v.split(',').filter_map(|s| s.parse().ok()).collect();
    }
    let res = model::bench::run_with(&cfg, |r| {
        println!(
            "{:?} agents={} median={:.1}ms min={:.1}ms max={:.1}ms std={:.1}ms peak_rss={:.0}MiB flops={:.2}G {:.1}GFLOP/s",
            r.variant,
            r.agents,
            r.median_ms,
            r.min_ms,
            r.max_ms,
            r.std_ms,
            r.peak_rss_mib,
            r.flops / 1e9,
            r.gflops_per_s
        )
    });
    match res {
        Ok(r) => print!("{r}"),
        Err(e) => {
            eprintln!("bench failed: {e}");
            std::process::exit(1);
        }
    }
}
