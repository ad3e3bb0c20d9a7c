//! Shared helpers for the parity tests.
#![allow(dead_code)]

use model::TensorMap;

/// The device the parity tests run on: `REDMOTION_DEVICE` (the CPU when unset), so the same
/// fixtures check a GPU backend (`REDMOTION_DEVICE=cuda:0 cargo test --features cuda ...`).
pub fn device() -> burn::tensor::Device {
    model::device::env_device().unwrap_or_else(|e| panic!("{e}"))
}

/// Factor on every tolerance: 1 on the CPU, always (the fixture README's tolerances hold
/// there); on a GPU device `REDMOTION_PARITY_TOL_SCALE` (default 1) — GPU kernels reduce in
/// other orders and use their own exp/erf, so a GPU may need a stated looser bound; the
/// device check reports it. Setting it for a CPU run is an error, not a silent loosening.
pub fn tol_scale() -> f32 {
    let spec = model::device::DeviceSpec::from_env().unwrap_or_else(|e| panic!("{e}"));
    let value = std::env::var("REDMOTION_PARITY_TOL_SCALE").unwrap_or_default();
    tol_scale_for(spec.is_gpu(), &value)
}

/// [`tol_scale`] for a device kind and a value of the variable ("" = unset).
pub fn tol_scale_for(gpu: bool, value: &str) -> f32 {
    let v = value.trim();
    if v.is_empty() {
        return 1.0;
    }
    let scale = v
        .parse::<f32>()
        .ok()
        .filter(|x| x.is_finite() && *x >= 1.0)
        .unwrap_or_else(|| panic!("REDMOTION_PARITY_TOL_SCALE={v}: expected a number >= 1"));
    assert!(
        gpu || scale == 1.0,
        "REDMOTION_PARITY_TOL_SCALE={v} on the CPU: the fixture tolerances hold on the CPU \
         unscaled; only a GPU device (REDMOTION_DEVICE) may scale them"
    );
    scale
}

/// Read a fixture safetensors file (path from `testdata::require_shared!`).
pub fn read(path: &std::path::Path) -> TensorMap {
    TensorMap::read_safetensors(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

pub fn f32s(m: &TensorMap, name: &str) -> Vec<f32> {
    m.get(name)
        .unwrap_or_else(|| panic!("fixture lacks {name}"))
        .to_f32()
}

pub fn i64s(m: &TensorMap, name: &str) -> Vec<i64> {
    m.get(name)
        .unwrap_or_else(|| panic!("fixture lacks {name}"))
        .to_i64()
}

pub fn bools(m: &TensorMap, name: &str) -> Vec<bool> {
    m.get(name)
        .unwrap_or_else(|| panic!("fixture lacks {name}"))
        .to_bool()
}

pub fn shape(m: &TensorMap, name: &str) -> Vec<usize> {
    m.get(name)
        .unwrap_or_else(|| panic!("fixture lacks {name}"))
        .shape
        .clone()
}

/// Assert `|got - want| <= atol + rtol * |want|` elementwise; returns and prints the max abs error.
pub fn assert_close(name: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32) -> f32 {
    assert_eq!(
        got.len(),
        want.len(),
        "{name}: length {} vs {}",
        got.len(),
        want.len()
    );
    let (atol, rtol) = (atol * tol_scale(), rtol * tol_scale());
    let mut max_abs = 0.0f32;
    let mut worst = None;
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let d = (g - w).abs();
        let within = d <= atol + rtol * w.abs();
        if !within {
            worst.get_or_insert((i, g, w));
        }
        if d > max_abs || d.is_nan() {
            max_abs = if d.is_nan() { f32::NAN } else { d };
        }
    }
    println!(
        "parity {name}: max abs err {max_abs:.3e} over {} values",
        got.len()
    );
    if let Some((i, g, w)) = worst {
        panic!("{name}: element {i}: got {g}, want {w} (max abs err {max_abs:.3e})");
    }
    max_abs
}

/// The README's forward tolerance: |d| <= 1e-4 + 1e-4 |x|.
pub fn assert_fwd(name: &str, got: &[f32], want: &[f32]) -> f32 {
    assert_close(name, got, want, 1e-4, 1e-4)
}

/// Relative scalar check.
pub fn assert_rel(name: &str, got: f32, want: f32, rtol: f32) {
    let rtol = rtol * tol_scale();
    let d = (got - want).abs();
    println!(
        "parity {name}: got {got}, want {want}, abs err {d:.3e}, rel {:.3e}",
        d / want.abs().max(1e-30)
    );
    assert!(
        d <= rtol * want.abs().max(1e-30),
        "{name}: got {got}, want {want}"
    );
}

/// Relative L2 error ||g - w|| / ||w||; the lengths must agree (a short `got` would
/// otherwise compare only a prefix).
pub fn rel_l2(got: &[f32], want: &[f32]) -> f32 {
    assert_eq!(
        got.len(),
        want.len(),
        "relative L2 error of {} values against {}",
        got.len(),
        want.len()
    );
    let num: f64 = got
        .iter()
        .zip(want)
        .map(|(g, w)| ((g - w) as f64).powi(2))
        .sum();
    let den: f64 = want.iter().map(|w| (*w as f64).powi(2)).sum();
    (num.sqrt() / den.sqrt().max(1e-30)) as f32
}

/// Per-row channel sums of a [rows, d] array.
pub fn row_sums(v: &[f32], d: usize) -> Vec<f32> {
    v.chunks(d).map(|c| c.iter().sum()).collect()
}

/// Per-row channel sums of squares.
pub fn row_sumsq(v: &[f32], d: usize) -> Vec<f32> {
    v.chunks(d).map(|c| c.iter().map(|x| x * x).sum()).collect()
}

/// Rows `rows` of a [n, w] array, concatenated.
pub fn pick_rows(v: &[f32], w: usize, rows: &[usize]) -> Vec<f32> {
    rows.iter()
        .flat_map(|&r| v[r * w..(r + 1) * w].to_vec())
        .collect()
}
