//! Model A training-side parity: Barlow Twins (mean-var and learned-ag projectors, train-mode
//! BatchNorm) and NLL gradients.

mod common;

use burn::tensor::{Tensor, TensorData};
use common::*;
use model::{ModelAConfig, ModelAInputs, Projector, RedMotionA, TensorMap, to_vec};

fn load(legacy: bool, device: &model::Device) -> Option<(RedMotionA, ModelAInputs, TensorMap)> {
    let w = testdata::shared_file("fixtures/model/model-a.safetensors")?;
    let i = testdata::shared_file("fixtures/model/a-inputs.safetensors")?;
    let mut cfg = ModelAConfig::paper_a();
    cfg.legacy_inverted_red_mask = legacy;
    let m = RedMotionA::load(&cfg, &w, device).expect("load model A");
    let inputs = read(&i);
    let x = ModelAInputs::from_tensors(&inputs).expect("inputs");
    Some((m, x, inputs))
}

fn barlow_case(m: &RedMotionA, x: &ModelAInputs, want: &TensorMap, tag: &str, legacy: bool) {
    let device = common::device();
    let batch = x.to_batch(m.config(), &device).unwrap();
    let red_a = m.red_tokens_of_view(&batch, false).unwrap();
    let red_b = m.red_tokens_of_view(&batch, true).unwrap();
    let n = x.batch;
    if !legacy {
        assert_fwd(
            &format!("A.barlow.mean_var.{tag}.red_tokens_b"),
            &to_vec(red_b.clone()),
            &f32s(want, &format!("mean_var.{tag}.red_tokens_b")),
        );
    }
    let stored = m.pretrain.projection_head.as_ref().expect("projector");
    for kind in [Projector::MeanVar, Projector::Learned] {
        let name = match kind {
            Projector::MeanVar => "mean_var",
            _ => "learned",
        };
        let proj = match kind {
            Projector::MeanVar => stored.clone(),
            _ => {
                // the fixture's learned-ag projector: stored first weight repeated 8x along inputs
                let (w, hidden, d_in) = stored.first_weight();
                let reps = 1600 / d_in;
                let mut big = Vec::with_capacity(hidden * 1600);
                for r in 0..hidden {
                    for _ in 0..reps {
                        big.extend_from_slice(&w[r * d_in..(r + 1) * d_in]);
                    }
                }
                stored
                    .clone()
                    .with_first_weight(&big, hidden, 1600, &device)
            }
        };
        let y_a = m.reduction_features(red_a.clone(), kind).unwrap();
        let y_b = m.reduction_features(red_b.clone(), kind).unwrap();
        let key = |s: &str| format!("{name}.{tag}.{s}");
        assert_close(
            &format!("A.barlow.{}", key("y_a")),
            &to_vec(y_a.clone()),
            &f32s(want, &key("y_a")),
            1e-4,
            1e-4,
        );
        assert_close(
            &format!("A.barlow.{}", key("y_b")),
            &to_vec(y_b.clone()),
            &f32s(want, &key("y_b")),
            1e-4,
            1e-4,
        );
        // the projector alone, fed the reference's own y (isolates it from upstream rounding)
        let dev = common::device();
        let ref_y = |s: &str| {
            let shape = shape(want, &key(s));
            Tensor::<2>::from_data(
                TensorData::new(f32s(want, &key(s)), [shape[0], shape[1]]),
                &dev,
            )
        };
        let z_ref_a = proj.forward_train(ref_y("y_a"));
        assert_close(
            &format!("A.barlow.{}(ref y)", key("z_a")),
            &to_vec(z_ref_a),
            &f32s(want, &key("z_a")),
            1e-4,
            0.0,
        );
        let z_ref_b = proj.forward_train(ref_y("y_b"));
        assert_close(
            &format!("A.barlow.{}(ref y)", key("z_b")),
            &to_vec(z_ref_b),
            &f32s(want, &key("z_b")),
            1e-4,
            0.0,
        );
        let z_a = proj.forward_train(y_a);
        let z_b = proj.forward_train(y_b);
        // End to end, the legacy case is ill-conditioned: its RED tokens see only padding, so the
        // five samples' y nearly coincide and train-mode BatchNorm over N = 5 divides by a tiny
        // batch std, amplifying y's ~1e-6 float rounding ~170x. The projector itself matches
        // at 1e-4 (checked above on the reference y); the end-to-end bound is widened to 5e-4
        // for the legacy case only (measured 1.6e-4), the fixed case keeps the README's 1e-4.
        let z_atol = if legacy { 5e-4 } else { 1e-4 };
        assert_close(
            &format!("A.barlow.{}", key("z_a")),
            &to_vec(z_a.clone()),
            &f32s(want, &key("z_a")),
            z_atol,
            0.0,
        );
        assert_close(
            &format!("A.barlow.{}", key("z_b")),
            &to_vec(z_b.clone()),
            &f32s(want, &key("z_b")),
            z_atol,
            0.0,
        );
        let loss = to_vec(model::loss::barlow_twins(z_a, z_b, 5e-3, n))[0];
        assert_rel(
            &format!("A.barlow.{}", key("loss")),
            loss,
            f32s(want, &key("loss"))[0],
            1e-5,
        );
    }
}

#[test]
fn model_a_barlow_twins_fixed_and_legacy() {
    let p = testdata::require_shared!("fixtures/model/a-barlow.safetensors");
    let want = read(&p);
    let device = common::device();
    let Some((m, x, _)) = load(false, &device) else {
        return;
    };
    barlow_case(&m, &x, &want, "fixed", false);
    let Some((ml, xl, _)) = load(true, &device) else {
        return;
    };
    let idx: Vec<usize> = i64s(&want, "legacy_subset_indices")
        .iter()
        .map(|&v| v as usize)
        .collect();
    barlow_case(&ml, &xl.select_rows(&idx).unwrap(), &want, "legacy", true);
}

#[test]
fn barlow_twins_identical_views_have_zero_on_diagonal_term() {
    let device = common::device();
    let z: Vec<f32> = (0..6 * 4).map(|i| ((i * 7919) % 13) as f32 - 6.0).collect();
    let t = Tensor::<2>::from_data(TensorData::new(z, [6, 4]), &device);
    let with_off = to_vec(model::loss::barlow_twins(t.clone(), t.clone(), 5e-3, 6))[0];
    let only_off = to_vec(model::loss::barlow_twins(t.clone(), t, 0.0, 6))[0];
    // C_ii = (N-1)/N with the unbiased std, so the on-diagonal term is 4 / 36
    assert!((only_off - 4.0 / 36.0).abs() < 1e-5, "{only_off}");
    assert!(with_off >= only_off);
}

#[test]
fn model_a_nll_gradients() {
    let p = testdata::require_shared!("fixtures/model/a-grads.safetensors");
    let want = read(&p);
    let device = common::device().autodiff();
    let Some((m, x, inputs)) = load(false, &device) else {
        return;
    };
    let out = m.forward(&x.to_batch(m.config(), &device).unwrap());
    let gt = Tensor::<3>::from_data(
        TensorData::new(
            f32s(&inputs, "future_ego_trajectory.trajectory"),
            [6, 80, 2],
        ),
        &device,
    );
    let av = Tensor::<2>::from_data(
        TensorData::new(f32s(&inputs, "future_ego_trajectory.is_available"), [6, 80]),
        &device,
    );
    assert_fwd(
        "A.grads.conf_logits",
        &to_vec(out.conf_logits.clone()),
        &f32s(&want, "conf_logits"),
    );
    let loss = model::loss::motion_cnn_nll(gt, out.traj, out.conf_logits, av).mean();
    assert_rel(
        "A.grads.loss.nll_mean",
        to_vec(loss.clone())[0],
        f32s(&want, "loss.nll_mean")[0],
        1e-5,
    );
    let grads = loss.backward();
    let g = m.grads(&grads);
    for (key, t) in &want.tensors {
        if let Some(param) = key.strip_prefix("grad.") {
            let got = g
                .get(param)
                .unwrap_or_else(|| panic!("no gradient for {param}"))
                .to_f32();
            let e = rel_l2(&got, &t.to_f32());
            println!("parity A.grad.{param}: rel L2 err {e:.3e}");
            assert!(e <= 1e-3 * tol_scale(), "{param}: relative L2 error {e}");
        }
    }
    let emb = g
        .get("road_env_encoder.encoder_semantic_embedding.weight")
        .unwrap()
        .to_f32();
    assert!(
        emb[40..44].iter().all(|&v| v == 0.0),
        "padding row must get no gradient"
    );
    let mut total = 0.0f64;
    let mut worst = 0.0f32;
    let mut n_norms = 0;
    for (key, t) in &want.tensors {
        let Some(param) = key.strip_prefix("gradnorm.") else {
            continue;
        };
        if param == "__total__" {
            continue;
        }
        n_norms += 1;
        let w = t.to_f32()[0];
        let got = g
            .get(param)
            .unwrap_or_else(|| panic!("no gradient for {param}"))
            .to_f32();
        let norm = got.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt() as f32;
        total += (norm as f64).powi(2);
        if param.contains("to_k.bias") {
            assert!((norm - w).abs() < 1e-5, "{param}: {norm} vs {w}");
        } else {
            let rel = (norm - w).abs() / w.abs().max(1e-30);
            worst = worst.max(rel);
            assert!(
                rel <= 1e-4 * tol_scale(),
                "{param}: grad norm {norm} vs {w} (rel {rel:.3e})"
            );
        }
    }
    println!("parity A.gradnorm.*: {n_norms} norms, worst rel err {worst:.3e}");
    assert_eq!(n_norms, g.tensors.len(), "parameters with a gradient");
    for p in ["learn_reduction_feats.weight", "projection_head.0.weight"] {
        assert!(g.get(p).is_none(), "{p} must get no gradient");
    }
    assert_rel(
        "A.gradnorm.__total__",
        total.sqrt() as f32,
        f32s(&want, "gradnorm.__total__")[0],
        1e-4,
    );
}
