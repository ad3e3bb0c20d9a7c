//! Reduced precision (issue #9 item 3): the MotionCNN loss of a tiny model A computed with
//! bf16 or f16 weights and activations stays close to the f32 loss.
//!
//! burn 0.22.1 has no autocast and no gradient scaler; what it offers is a per-device default
//! float dtype (`Device::configure(FloatDType::BF16)`), after which every float tensor created
//! on that device (parameters, inputs, masks, intermediates) is stored and computed in that
//! dtype, plus explicit `Tensor::cast`. The defaults can be set once per device and only before
//! its first tensor, and the flex CPU device is one process-wide device, so the f32 reference
//! runs in this test's process and each reduced dtype in a child process (this same test binary,
//! filtered to this test, selected by an environment variable). Both load the same weights
//! file. In the child the forward runs in the reduced dtype; the outputs are cast to f32 and
//! the loss is reduced in f32, as autocast would.
//!
//! The device is the one named by `REDMOTION_DEVICE` (CPU when unset), so the same test
//! checks a GPU backend: `REDMOTION_DEVICE=cuda:0 cargo test --release -p model --features cuda
//! --test mixed_precision`.

use std::path::Path;
use std::process::Command;

use burn::tensor::{DType, Device, FloatDType, Tensor, TensorCreationOptions, TensorData};
use model::device::env_device;
use model::loss::motion_cnn_nll;
use model::{ModelAConfig, ModelAInputs, RedMotionA, to_vec};

/// Child mode: the reduced dtype to run (`bf16` or `f16`).
const DTYPE_ENV: &str = "REDMOTION_MP_DTYPE";
/// Child mode: the weights file written by the parent.
const WEIGHTS_ENV: &str = "REDMOTION_MP_WEIGHTS";
/// The line prefix the child prints its loss on.
const LOSS_TAG: &str = "mixed-precision-loss=";

/// Relative tolerance on the mean loss: bf16 keeps 8 mantissa bits (relative rounding 2^-9 ≈
/// 0.2% per operation), accumulated over a few layers; 5% leaves room for that and fails on a
/// wrong dtype path (garbage or NaN).
const BF16_RTOL: f32 = 0.05;
/// f16 keeps 11 mantissa bits (2^-12 per operation): 1%.
const F16_RTOL: f32 = 0.01;

const BATCH: usize = 4;
const TOKENS: usize = 64;

/// Deterministic values in [-1, 1) from a linear congruential generator.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// Padding tokens at the end of row 1: more than two windows (window 4 in `small_a`), so some
/// query blocks see only padding among their 3·window look-around keys. Those stay finite in
/// bf16 and f16 because the local-attention fill `masks::LOCAL_MASK_VALUE` is finite in both
/// (the reference's `-f32::MAX` rounds to `-inf` there and gave NaN).
const PADDING: usize = 20;

/// A synthetic batch as plain arrays: B = 4 rows of 64 tokens (the last [`PADDING`] of row 1
/// padding), 11 history steps, positions in metres within `max_dist`.
fn inputs(cfg: &ModelAConfig) -> ModelAInputs {
    let mut rng = Lcg(9);
    let (b, n, t) = (BATCH, TOKENS, cfg.history);
    let mut env_idx = Vec::with_capacity(b * n);
    let mut env_pos = Vec::with_capacity(b * n * 2);
    let mut env_mask = Vec::with_capacity(b * n);
    for r in 0..b {
        for j in 0..n {
            let real = !(r == 1 && j >= n - PADDING);
            env_mask.push(real);
            env_idx.push(if real { (j % 10) as i32 } else { 10 });
            for _ in 0..2 {
                env_pos.push(if real { rng.next() * 40.0 } else { 0.0 });
            }
        }
    }
    let mut ego_pos = Vec::with_capacity(b * t * 2);
    for r in 0..b {
        for s in 0..t {
            ego_pos.push(-10.0 + s as f32 + r as f32);
            ego_pos.push(0.3 * rng.next());
        }
    }
    ModelAInputs {
        batch: b,
        n_tokens: n,
        env_idx,
        env_pos,
        env_mask,
        env_idx_b: None,
        env_pos_b: None,
        ego_idx: (0..b * t).map(|i| (i % 5) as i32).collect(),
        ego_pos,
    }
}

/// Ground truth [B, P, 2] and availability [B, P] for the P predicted points.
fn ground_truth(cfg: &ModelAConfig) -> (Vec<f32>, Vec<f32>) {
    let p = cfg.n_points();
    let mut rng = Lcg(17);
    let gt = (0..BATCH * p * 2).map(|_| rng.next() * 0.5).collect();
    let avail = (0..BATCH * p)
        .map(|i| if i % 7 == 3 { 0.0 } else { 1.0 })
        .collect();
    (gt, avail)
}

/// Mean MotionCNN NLL of `model` on the synthetic batch. The model's outputs are cast to f32
/// and the ground truth is created as f32, so the loss reduction runs in f32 whatever the
/// device's default float dtype.
fn mean_loss(model: &RedMotionA, device: &Device) -> f32 {
    let cfg = model.config();
    let p = cfg.n_points();
    let out = model.forward(&inputs(cfg).to_batch(cfg, device).expect("to_batch"));
    let (gt, avail) = ground_truth(cfg);
    let f32_opts = || TensorCreationOptions::new(device.clone()).with_dtype(DType::F32);
    let gt = Tensor::<3>::from_data(TensorData::new(gt, [BATCH, p, 2]), f32_opts());
    let avail = Tensor::<2>::from_data(TensorData::new(avail, [BATCH, p]), f32_opts());
    let traj = out.traj.cast(FloatDType::F32);
    let logits = out.conf_logits.cast(FloatDType::F32);
    let per_sample = to_vec(motion_cnn_nll(gt, traj, logits, avail));
    assert_eq!(per_sample.len(), BATCH);
    assert!(
        per_sample.iter().all(|v| v.is_finite()),
        "non-finite loss: {per_sample:?}"
    );
    per_sample.iter().sum::<f32>() / BATCH as f32
}

/// Child mode: configure the device's default float dtype, load the parent's weights, print
/// the loss.
fn run_child(dtype: &str, weights: &Path) {
    let float = match dtype {
        "bf16" => FloatDType::BF16,
        "f16" => FloatDType::F16,
        other => panic!("{DTYPE_ENV}={other}: expected bf16 or f16"),
    };
    let mut device = env_device().expect("REDMOTION_DEVICE");
    device
        .configure(float)
        .unwrap_or_else(|e| panic!("cannot set default dtype {dtype} on {device:?}: {e}"));
    let model = RedMotionA::load(&ModelAConfig::small_a(), weights, &device).expect("load");
    let loss = mean_loss(&model, &device);
    println!("\n{LOSS_TAG}{loss}");
}

/// The libtest name of the test below: its module path without the crate, so that the filter
/// also matches inside `tests/on_device.rs`, which includes this file as a module.
fn own_test_name() -> String {
    let prefix = module_path!()
        .split_once("::")
        .map(|(_, inner)| format!("{inner}::"))
        .unwrap_or_default();
    format!("{prefix}reduced_precision_loss_stays_close_to_f32")
}

/// Run this test binary again, filtered to this test, in child mode for `dtype`.
fn child_loss(dtype: &str, weights: &Path) -> f32 {
    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new(exe)
        .args([
            own_test_name().as_str(),
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(DTYPE_ENV, dtype)
        .env(WEIGHTS_ENV, weights)
        .output()
        .expect("spawn child test process");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{dtype} child failed ({}):\n{stdout}\n{stderr}",
        out.status
    );
    stdout
        .lines()
        .find_map(|l| l.split_once(LOSS_TAG))
        .and_then(|(_, rest)| rest.split_whitespace().next())
        .unwrap_or_else(|| panic!("{dtype} child printed no loss:\n{stdout}\n{stderr}"))
        .parse()
        .expect("loss value")
}

#[test]
fn reduced_precision_loss_stays_close_to_f32() {
    if let Ok(dtype) = std::env::var(DTYPE_ENV) {
        let weights = std::env::var(WEIGHTS_ENV).expect("child needs the weights path");
        run_child(&dtype, Path::new(&weights));
        return;
    }

    let device = env_device().expect("REDMOTION_DEVICE");
    let cfg = ModelAConfig::small_a();
    device.seed(5);
    let model = RedMotionA::new(&cfg, &device).expect("new");
    let dir = std::env::temp_dir().join(format!("redmotion-mp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let weights = dir.join("small-a.safetensors");
    model.save(&weights).expect("save weights");

    // The f32 reference goes through the same weights file as the children.
    let reference = RedMotionA::load(&cfg, &weights, &device).expect("load f32");
    let f32_loss = mean_loss(&reference, &device);
    assert!(f32_loss > 0.0, "f32 loss {f32_loss}");

    for (dtype, rtol) in [("bf16", BF16_RTOL), ("f16", F16_RTOL)] {
        let loss = child_loss(dtype, &weights);
        let rel = (loss - f32_loss).abs() / f32_loss.abs();
        println!("mean MotionCNN NLL: f32 {f32_loss:.6}, {dtype} {loss:.6}, rel diff {rel:.2e}");
        assert!(
            rel <= rtol,
            "{dtype} loss {loss} vs f32 {f32_loss}: relative difference {rel:.3e} > {rtol}"
        );
        // Reduced precision must actually be in effect: an identical loss would mean the
        // dtype setting was ignored.
        assert_ne!(loss, f32_loss, "{dtype} run gave the exact f32 loss");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
