//! `redmotion bench`: inference latency of both variants for 1, 8 and 64 agents, on the CPU or
//! a GPU.
//!
//! A timed run executes `loops` inferences and counts its time divided by `loops`; the report
//! gives the median, mean and (population) standard deviation over the runs.
//! [`BenchConfig::paper`] is the protocol of the paper's latency table (IPython `%timeit`:
//! mean ± std. dev. of 7 runs, 10 loops each), whose A100 numbers are [`PAPER_A100_MS`].

use std::time::Instant;

use features::b::batch::BNetworkInputs;

use crate::config::{ModelAConfig, ModelBConfig};
use crate::error::Result;
use crate::infer::Variant;
use crate::inputs::{BTensors, ModelAInputs};
use crate::model_a::RedMotionA;
use crate::model_b::RedMotionB;
use crate::to_vec;

/// Benchmark settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// Agent counts (A: samples; B: targets, 8 per scene, 1 = one target of one scene).
    pub agents: Vec<usize>,
    /// Variants to run.
    pub variants: Vec<Variant>,
    /// Untimed warm-up runs.
    pub warmup: usize,
    /// Timed runs (the median is reported).
    pub runs: usize,
    /// Timed runs for 64 agents (they are slow on CPU).
    pub runs_large: usize,
    /// Inferences per timed run (a run's time is its total divided by `loops`).
    pub loops: usize,
    /// Where to run (the CPU by default). Peak memory is the process's resident set, so it
    /// covers host memory only on a GPU.
    pub device: crate::device::DeviceSpec,
    /// Float type of weights and activations (f32 by default).
    pub precision: crate::precision::Precision,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            agents: vec![1, 8, 64],
            variants: vec![Variant::A, Variant::B],
            warmup: 1,
            runs: 11,
            runs_large: 7,
            loops: 1,
            device: crate::device::DeviceSpec::Cpu,
            precision: crate::precision::Precision::F32,
        }
    }
}

impl BenchConfig {
    /// The paper's protocol (appendix "Inference time"): 7 runs of 10 loops each for every
    /// agent count, one warm-up inference, mean ± std. dev. reported.
    pub fn paper() -> Self {
        Self {
            runs: 7,
            runs_large: 7,
            loops: 10,
            ..Self::default()
        }
    }
}

/// The paper's latency table (one A100, PyTorch eager, `torch.inference_mode()`, mean ± std of
/// 7 runs × 10 loops): (variant, agents, mean ms, std ms). Printed beside our rows for scale.
pub const PAPER_A100_MS: [(Variant, usize, f64, f64); 6] = [
    (Variant::A, 1, 23.2, 0.339),
    (Variant::A, 8, 25.2, 0.642),
    (Variant::A, 64, 87.9, 0.185),
    (Variant::B, 1, 18.2, 0.0359),
    (Variant::B, 8, 29.7, 0.0149),
    (Variant::B, 64, 146.0, 0.0413),
];

/// The paper's A100 (mean, std) in ms for a configuration, if the table has it.
pub fn paper_a100_ms(variant: Variant, agents: usize) -> Option<(f64, f64)> {
    PAPER_A100_MS
        .iter()
        .find(|(v, a, _, _)| *v == variant && *a == agents)
        .map(|&(_, _, mean, std)| (mean, std))
}

/// One measured configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchRow {
    /// Variant.
    pub variant: Variant,
    /// Agents.
    pub agents: usize,
    /// Median latency, ms.
    pub median_ms: f64,
    /// Mean latency, ms.
    pub mean_ms: f64,
    /// Fastest run, ms.
    pub min_ms: f64,
    /// Slowest run, ms.
    pub max_ms: f64,
    /// Standard deviation over the runs (population, as `%timeit`), ms.
    pub std_ms: f64,
    /// Timed runs.
    pub runs: usize,
    /// Inferences per run.
    pub loops: usize,
    /// Peak resident set size during this configuration, MiB (process peak if it cannot be reset).
    pub peak_rss_mib: f64,
    /// Floating-point operations of one forward (matmuls, 2 per multiply-add).
    pub flops: f64,
    /// flops / median.
    pub gflops_per_s: f64,
}

/// All rows.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// Rows in run order.
    pub rows: Vec<BenchRow>,
    /// Threads available to the run (rayon).
    pub threads: usize,
    /// Where it ran.
    pub device: crate::device::DeviceSpec,
    /// In which float type.
    pub precision: crate::precision::Precision,
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "device: {}  precision: {}  threads: {}",
            self.device, self.precision, self.threads
        )?;
        writeln!(
            f,
            "{:<7} {:>6} {:>9} {:>10} {:>10} {:>9} {:>9} {:>8} {:>9} {:>8} {:>8} {:>16}",
            "variant",
            "agents",
            "runs",
            "median_ms",
            "mean_ms",
            "min_ms",
            "max_ms",
            "std_ms",
            "peak_MiB",
            "GFLOP",
            "GFLOP/s",
            "paper_A100_ms"
        )?;
        for r in &self.rows {
            let paper = paper_a100_ms(r.variant, r.agents)
                .map_or_else(|| "-".to_string(), |(m, s)| format!("{m:.1} ± {s:.3}"));
            writeln!(
                f,
                "{:<7} {:>6} {:>9} {:>10.1} {:>10.1} {:>9.1} {:>9.1} {:>8.2} {:>9.0} {:>8.2} {:>8.1} {:>16}",
                format!("{:?}", r.variant),
                r.agents,
                format!("{}x{}", r.runs, r.loops),
                r.median_ms,
                r.mean_ms,
                r.min_ms,
                r.max_ms,
                r.std_ms,
                r.peak_rss_mib,
                r.flops / 1e9,
                r.gflops_per_s,
                paper
            )?;
        }
        Ok(())
    }
}

fn status_kib(field: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
}

/// Reset the kernel's peak-RSS counter (Linux `clear_refs` 5); false where unsupported.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Matmul FLOPs of a dense attention sublayer with separate q and kv inputs.
fn attn_flops(lq: f64, lk: f64, d: f64, kv_proj: bool) -> f64 {
    let proj = 2.0 * lq * d * d * 2.0 + if kv_proj { 2.0 * lk * d * 2.0 * d } else { 0.0 };
    proj + 2.0 * 2.0 * lq * lk * d
}

/// FLOPs of one model-A forward for `b` samples of `n` tokens.
pub fn flops_a(c: &ModelAConfig, b: usize, n: usize) -> f64 {
    let (d, n, t, r) = (
        c.dim as f64,
        n as f64,
        c.history as f64,
        c.red_tokens as f64,
    );
    let look = 3.0 * c.window as f64;
    let mut f = 2.0 * n * 6.0 * d;
    f += c.env_layers as f64
        * (3.0 * 2.0 * n * d * d + 2.0 * 2.0 * n * look * d + 2.0 * 2.0 * n * d * c.env_ffn as f64);
    f += c.decoder_layers as f64
        * (attn_flops(r, r, d, true)
            + attn_flops(r, n, d, true)
            + 2.0 * 2.0 * r * d * c.decoder_ffn as f64);
    f += 2.0 * r * d * d;
    f += 2.0 * t * 7.0 * d
        + c.traj_layers as f64 * (attn_flops(t, t, d, true) + 4.0 * t * d * c.traj_ffn as f64);
    f += 2.0 * t * d * d;
    f += c.fusion_layers as f64 * (attn_flops(t, n, d, true) + 4.0 * t * d * c.fusion_ffn as f64);
    f += c.cross_depth as f64
        * (attn_flops(1.0, r + 1.0, d, true) + attn_flops(1.0, t + 1.0, d, true));
    let out = (c.proposals + c.proposals * 2 * c.n_points()) as f64;
    f += 2.0 * d * out;
    f * b as f64
}

/// FLOPs of one model-B forward for `nb` target rows with `o` others, `m` polylines, `l` lights.
pub fn flops_b(c: &ModelBConfig, nb: usize, o: usize, m: usize, l: usize) -> f64 {
    let d = c.hidden as f64;
    let (t, p) = (c.history as f64, c.pl_nodes as f64);
    let (o, m, l) = (o as f64, m as f64, l as f64);
    let mlp = |rows: f64, i: f64| 2.0 * rows * (i * d + 2.0 * d * d);
    let mut f = mlp(t, c.agent_attr as f64)
        + mlp(o, c.agent_attr as f64)
        + mlp(m * p, c.map_attr as f64)
        + mlp(t * l, c.tl_attr as f64);
    let hptr = |lq: f64, lk: f64, self_attn: bool| {
        attn_flops(lq, lk, d, true)
            + if self_attn {
                attn_flops(lq, lq, d, true)
            } else {
                0.0
            }
            + 4.0 * lq * d * 4.0 * d
    };
    f += c.traj_blocks as f64 * hptr(t, t, false);
    let nl = m * p + o;
    let look = 3.0 * c.local_window as f64;
    f += c.local_blocks as f64
        * (2.0 * nl * d * 3.0 * d
            + 2.0 * 2.0 * nl * look * d
            + 2.0 * nl * d * d
            + 2.0 * nl * d * 2.0 * c.geglu_inner as f64
            + 2.0 * nl * c.geglu_inner as f64 * d);
    let r = c.red_tokens as f64;
    f += c.red_layers as f64 * hptr(r, nl, true);
    f += c.cross_depth as f64
        * (attn_flops(1.0, r + 1.0, d, true) + attn_flops(1.0, t + 1.0, d, true));
    let ctx = 2.0 + t + t * l + nl + r;
    let q = c.latents as f64;
    f += hptr(q, ctx, false) + c.latent_self_layers as f64 * hptr(q, q, false);
    let k = c.proposals as f64;
    f += c.anchor_layers as f64 * hptr(k, q, true);
    f += 2.0 * k * (d * 2.0 * d + 4.0 * d * d + 2.0 * d * (c.n_pred_steps() as f64 * 5.0 + 1.0));
    f * nb as f64
}

/// Synthetic model-A inputs: `b` samples with all `n` tokens real (the reference's cost does not
/// depend on the number of real tokens).
pub fn synthetic_a(b: usize, n: usize) -> ModelAInputs {
    let mut s = 12345u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
    };
    ModelAInputs {
        batch: b,
        n_tokens: n,
        env_idx: (0..b * n).map(|i| (i % 10) as i32).collect(),
        env_pos: (0..b * n * 2).map(|_| rnd() * 50.0).collect(),
        env_mask: vec![true; b * n],
        env_idx_b: None,
        env_pos_b: None,
        ego_idx: (0..b * 11).map(|i| (i % 2) as i32).collect(),
        ego_pos: (0..b * 22).map(|_| rnd() * 10.0).collect(),
    }
}

/// Synthetic model-B inputs with every entry valid: `agents` targets (8 per scene).
pub fn synthetic_b(c: &ModelBConfig, agents: usize) -> BNetworkInputs {
    let (scenes, nt) = if agents < 8 {
        (1, agents)
    } else {
        (agents.div_ceil(8), 8)
    };
    let nb = scenes * nt;
    let (o, m, l, t, p) = (48, 128, 24, c.history, c.pl_nodes);
    let mut s = 777u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
    };
    let mut v = |n: usize| (0..n).map(|_| rnd()).collect::<Vec<f32>>();
    BNetworkInputs {
        scenes,
        n_target: nt,
        n_other: o,
        n_map: m,
        n_tl: l,
        target_valid: vec![true; nb * t],
        target_type: (0..nb * 3).map(|i: usize| i.is_multiple_of(3)).collect(),
        target_attr: v(nb * t * c.agent_attr),
        other_valid: vec![true; nb * o * t],
        other_attr: v(nb * o * t * c.agent_attr),
        tl_valid: vec![true; nb * t * l],
        tl_attr: v(nb * t * l * c.tl_attr),
        map_valid: vec![true; nb * m * p],
        map_attr: v(nb * m * p * c.map_attr),
    }
}

/// The median of sorted `v` (0 when empty; the mean of the middle two for an even count).
fn median_of_sorted(v: &[f64]) -> f64 {
    match v.len() {
        0 => 0.0,
        n if !n.is_multiple_of(2) => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The median of `v` (0 when empty; the mean of the middle two for an even count).
pub fn median(v: &[f64]) -> f64 {
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    median_of_sorted(&sorted)
}

/// (median, mean, min, max, population std) of `ms`.
fn stats(mut ms: Vec<f64>) -> (f64, f64, f64, f64, f64) {
    ms.sort_by(f64::total_cmp);
    let n = ms.len().max(1) as f64;
    let median = median_of_sorted(&ms);
    let mean = ms.iter().sum::<f64>() / n;
    let std = (ms.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    (
        median,
        mean,
        ms.first().copied().unwrap_or(0.0),
        ms.last().copied().unwrap_or(0.0),
        std,
    )
}

/// `warmup` untimed calls, then `runs` timed runs of `loops` calls each: per-call ms of every
/// run, and the peak RSS in MiB.
fn time_runs(warmup: usize, runs: usize, loops: usize, mut f: impl FnMut()) -> (Vec<f64>, f64) {
    for _ in 0..warmup {
        f();
    }
    let reset = reset_peak_rss();
    let loops = loops.max(1);
    let mut ms = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t0 = Instant::now();
        for _ in 0..loops {
            f();
        }
        ms.push(t0.elapsed().as_secs_f64() * 1e3 / loops as f64);
    }
    let _ = reset;
    (ms, status_kib("VmHWM:").unwrap_or(0.0) / 1024.0)
}

/// Run the benchmark on randomly initialised paper-size models (weights do not change the cost).
pub fn run(cfg: &BenchConfig) -> Result<BenchReport> {
    run_with(cfg, |_| {})
}

/// Time `forward` (one inference incl. input conversion and host read-back) for one
/// configuration and build its row.
fn measure(
    cfg: &BenchConfig,
    variant: Variant,
    agents: usize,
    flops: f64,
    mut forward: impl FnMut() -> Result<()>,
) -> Result<BenchRow> {
    let runs = if agents >= 64 {
        cfg.runs_large
    } else {
        cfg.runs
    };
    let mut err = None;
    let (ms, peak) = time_runs(cfg.warmup, runs, cfg.loops, || {
        if err.is_none()
            && let Err(e) = forward()
        {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(e);
    }
    let (median, mean, min, max, std) = stats(ms);
    Ok(BenchRow {
        variant,
        agents,
        median_ms: median,
        mean_ms: mean,
        min_ms: min,
        max_ms: max,
        std_ms: std,
        runs,
        loops: cfg.loops.max(1),
        peak_rss_mib: peak,
        flops,
        gflops_per_s: flops / (median * 1e6),
    })
}

/// [`run`], calling `on_row` as soon as each configuration is measured (progress output).
pub fn run_with(cfg: &BenchConfig, mut on_row: impl FnMut(&BenchRow)) -> Result<BenchReport> {
    let device = crate::precision::device_in(cfg.device, cfg.precision)?;
    let mut rows = Vec::new();
    for &variant in &cfg.variants {
        match variant {
            Variant::A => {
                let c = ModelAConfig::paper_a();
                let model = crate::precision::cast_float_params(
                    RedMotionA::new(&c, &device)?,
                    cfg.precision,
                );
                for &agents in &cfg.agents {
                    let x = synthetic_a(agents, 1200);
                    let row = measure(cfg, variant, agents, flops_a(&c, agents, 1200), || {
                        let out = model.forward(&x.to_batch(&c, &device)?);
                        let _ = to_vec(out.conf_logits);
                        let _ = to_vec(out.traj);
                        Ok(())
                    })?;
                    on_row(&row);
                    rows.push(row);
                }
            }
            Variant::B => {
                let c = ModelBConfig::tra_dec_b();
                let model: RedMotionB = crate::precision::cast_float_params(
                    RedMotionB::new(&c, &device)?,
                    cfg.precision,
                );
                for &agents in &cfg.agents {
                    let x = synthetic_b(&c, agents);
                    let flops = flops_b(&c, x.n_batch(), x.n_other, x.n_map, x.n_tl);
                    let row = measure(cfg, variant, agents, flops, || {
                        let out = model.forward(&BTensors::new(&x, &c, &device)?);
                        let _ = to_vec(out.conf_logits);
                        let _ = to_vec(out.pred);
                        Ok(())
                    })?;
                    on_row(&row);
                    rows.push(row);
                }
            }
        }
    }
    Ok(BenchReport {
        rows,
        threads: rayon::current_num_threads(),
        device: cfg.device,
        precision: cfg.precision,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_are_median_mean_extremes_and_population_std() {
        let (median, mean, min, max, std) = stats(vec![4.0, 1.0, 3.0, 2.0]);
        assert_eq!((median, mean, min, max), (2.5, 2.5, 1.0, 4.0));
        // %timeit divides by n, not n - 1: sqrt(5 / 4).
        assert!((std - 1.25f64.sqrt()).abs() < 1e-12, "{std}");
        assert_eq!(stats(vec![7.0, 1.0, 3.0]).0, 3.0);
    }

    #[test]
    fn every_run_makes_loops_calls_after_the_warmup() {
        let mut calls = 0;
        let (ms, _) = time_runs(2, 7, 10, || calls += 1);
        assert_eq!(calls, 2 + 7 * 10);
        assert_eq!(ms.len(), 7);
        assert!(ms.iter().all(|t| t.is_finite() && *t >= 0.0));
    }

    #[test]
    fn the_paper_protocol_is_7_runs_of_10_loops_with_its_table() {
        let p = BenchConfig::paper();
        assert_eq!((p.runs, p.runs_large, p.loops), (7, 7, 10));
        assert_eq!(p.agents, vec![1, 8, 64]);
        assert_eq!(paper_a100_ms(Variant::A, 64), Some((87.9, 0.185)));
        assert_eq!(paper_a100_ms(Variant::B, 8), Some((29.7, 0.0149)));
        assert_eq!(paper_a100_ms(Variant::B, 2), None);
    }
}
