//! Model A parity against the reference fixtures (README tolerances).

mod common;

use burn::tensor::activation::softmax;
use common::*;
use model::model_a::AOutput;
use model::{ModelAConfig, ModelAInputs, RedMotionA, TensorMap, to_vec};

fn setup(legacy: bool) -> Option<(RedMotionA, ModelAInputs, TensorMap)> {
    let w = testdata::shared_file("fixtures/model/model-a.safetensors")?;
    let i = testdata::shared_file("fixtures/model/a-inputs.safetensors")?;
    let mut cfg = ModelAConfig::paper_a();
    cfg.legacy_inverted_red_mask = legacy;
    let m = RedMotionA::load(&cfg, &w, &common::device()).expect("load model A");
    let inputs = read(&i);
    let x = ModelAInputs::from_tensors(&inputs).expect("inputs");
    Some((m, x, inputs))
}

fn nll(out: &AOutput, inputs: &TensorMap, rows: &[usize]) -> Vec<f32> {
    let device = common::device();
    let gt = pick_rows(&f32s(inputs, "future_ego_trajectory.trajectory"), 160, rows);
    let av = pick_rows(
        &f32s(inputs, "future_ego_trajectory.is_available"),
        80,
        rows,
    );
    let b = rows.len();
    let gt = burn::tensor::Tensor::<3>::from_data(
        burn::tensor::TensorData::new(gt, [b, 80, 2]),
        &device,
    );
    let av =
        burn::tensor::Tensor::<2>::from_data(burn::tensor::TensorData::new(av, [b, 80]), &device);
    to_vec(model::loss::motion_cnn_nll(
        gt,
        out.traj.clone(),
        out.conf_logits.clone(),
        av,
    ))
}

#[test]
fn model_a_fixed_mask_outputs_intermediates_and_nll() {
    let Some((m, x, inputs)) = setup(false) else {
        return;
    };
    let p = testdata::require_shared!("fixtures/model/a-outputs-fixed.safetensors");
    let want = read(&p);
    let out = m.forward(&x.to_batch(m.config(), &common::device()).unwrap());
    assert_fwd(
        "A.fixed.conf_logits",
        &to_vec(out.conf_logits.clone()),
        &f32s(&want, "conf_logits"),
    );
    assert_fwd(
        "A.fixed.conf_softmax",
        &to_vec(softmax(out.conf_logits.clone(), 1)),
        &f32s(&want, "conf_softmax"),
    );
    assert_fwd(
        "A.fixed.traj",
        &to_vec(out.traj.clone()),
        &f32s(&want, "traj"),
    );
    let i = &out.inter;
    assert_fwd(
        "A.fixed.inter.head_out",
        &to_vec(i.head_out.clone()),
        &f32s(&want, "inter.head_out"),
    );
    assert_fwd(
        "A.fixed.inter.pooled",
        &to_vec(i.pooled.clone()),
        &f32s(&want, "inter.pooled"),
    );
    assert_fwd(
        "A.fixed.inter.cross_fusion_small",
        &to_vec(i.cross_fusion_small.clone()),
        &f32s(&want, "inter.cross_fusion_small"),
    );
    assert_fwd(
        "A.fixed.inter.cross_fusion_large_cls",
        &to_vec(i.cross_fusion_large_cls.clone()),
        &f32s(&want, "inter.cross_fusion_large_cls"),
    );
    assert_fwd(
        "A.fixed.inter.fused_traj_tokens",
        &to_vec(i.fused_traj_tokens.clone()),
        &f32s(&want, "inter.fused_traj_tokens"),
    );
    assert_fwd(
        "A.fixed.inter.traj_tokens",
        &to_vec(i.traj_tokens.clone()),
        &f32s(&want, "inter.traj_tokens"),
    );
    assert_fwd(
        "A.fixed.inter.red_tokens",
        &to_vec(i.red_tokens.clone()),
        &f32s(&want, "inter.red_tokens"),
    );
    let emb = to_vec(i.token_embeddings.clone());
    assert_fwd(
        "A.fixed.inter.token_embeddings.sum",
        &row_sums(&emb, 128),
        &f32s(&want, "inter.token_embeddings.sum"),
    );
    assert_fwd(
        "A.fixed.inter.token_embeddings.sumsq",
        &row_sumsq(&emb, 128),
        &f32s(&want, "inter.token_embeddings.sumsq"),
    );
    let local = to_vec(i.local_tokens.clone());
    assert_fwd(
        "A.fixed.inter.local_tokens.sum",
        &row_sums(&local, 128),
        &f32s(&want, "inter.local_tokens.sum"),
    );
    assert_fwd(
        "A.fixed.inter.local_tokens.sumsq",
        &row_sumsq(&local, 128),
        &f32s(&want, "inter.local_tokens.sumsq"),
    );
    let samples: Vec<usize> = i64s(&want, "inter.local_tokens.slice_samples")
        .iter()
        .map(|&v| v as usize)
        .collect();
    let tokens: Vec<usize> = i64s(&want, "inter.local_tokens.slice_tokens")
        .iter()
        .map(|&v| v as usize)
        .collect();
    let rows: Vec<usize> = samples
        .iter()
        .flat_map(|&s| tokens.iter().map(move |&t| s * 1200 + t))
        .collect();
    assert_fwd(
        "A.fixed.inter.local_tokens.slice",
        &pick_rows(&local, 128, &rows),
        &f32s(&want, "inter.local_tokens.slice"),
    );
    let per = nll(&out, &inputs, &[0, 1, 2, 3, 4, 5]);
    let want_per = f32s(&want, "loss.nll_per_sample");
    for (k, (g, w)) in per.iter().zip(&want_per).enumerate() {
        assert_rel(&format!("A.fixed.loss.nll_per_sample[{k}]"), *g, *w, 1e-5);
    }
    let mean = per.iter().sum::<f32>() / per.len() as f32;
    assert_rel(
        "A.fixed.loss.nll_mean_all",
        mean,
        f32s(&want, "loss.nll_mean_all")[0],
        1e-5,
    );
    assert!(bools(&want, "sample_is_finite").iter().all(|&b| b));
    assert!(to_vec(out.traj).iter().all(|v| v.is_finite()));
}

#[test]
fn model_a_toy_nll() {
    let p = testdata::require_shared!("fixtures/model/a-outputs-fixed.safetensors");
    let want = read(&p);
    let device = common::device();
    let t = |n: &str, s: Vec<usize>| {
        burn::tensor::Tensor::<1>::from_data(
            burn::tensor::TensorData::new(f32s(&want, n), [s.iter().product::<usize>()]),
            &device,
        )
    };
    let gt = t("toy.nll.gt", vec![4, 80, 2]).reshape([4, 80, 2]);
    let traj = t("toy.nll.traj", vec![4, 6, 80, 2]).reshape([4, 6, 80, 2]);
    let logits = t("toy.nll.conf_logits", vec![4, 6]).reshape([4, 6]);
    let av = t("toy.nll.avail", vec![4, 80]).reshape([4, 80]);
    let per = to_vec(model::loss::motion_cnn_nll(gt, traj, logits, av));
    let want_per = f32s(&want, "toy.nll.per_sample");
    for (k, (g, w)) in per.iter().zip(&want_per).enumerate() {
        if *w == 0.0 {
            assert!(g.abs() < 1e-6, "toy sample {k}: {g}");
        } else {
            assert_rel(&format!("A.toy.nll.per_sample[{k}]"), *g, *w, 1e-5);
        }
    }
    let mean = per.iter().sum::<f32>() / 4.0;
    assert_rel("A.toy.nll.mean", mean, f32s(&want, "toy.nll.mean")[0], 1e-5);
}

#[test]
fn model_a_legacy_mask_finite_subset_and_nan_pattern() {
    let Some((m, x, inputs)) = setup(true) else {
        return;
    };
    let p = testdata::require_shared!("fixtures/model/a-outputs-legacy.safetensors");
    let want = read(&p);
    let device = common::device();
    let out = m.forward(&x.to_batch(m.config(), &device).unwrap());
    let finite = bools(&want, "sample_is_finite");
    let logits = to_vec(out.conf_logits.clone());
    let traj = to_vec(out.traj.clone());
    let want_logits = f32s(&want, "conf_logits");
    let want_traj = f32s(&want, "traj");
    let rows: Vec<usize> = (0..6).filter(|&r| finite[r]).collect();
    for r in 0..6 {
        let ours = logits[r * 6..(r + 1) * 6].iter().all(|v| v.is_finite())
            && traj[r * 960..(r + 1) * 960].iter().all(|v| v.is_finite());
        assert_eq!(ours, finite[r], "finiteness of sample {r}");
    }
    assert_fwd(
        "A.legacy.conf_logits[finite]",
        &pick_rows(&logits, 6, &rows),
        &pick_rows(&want_logits, 6, &rows),
    );
    assert_fwd(
        "A.legacy.traj[finite]",
        &pick_rows(&traj, 960, &rows),
        &pick_rows(&want_traj, 960, &rows),
    );
    for (name, got, w) in [
        (
            "inter.red_tokens",
            to_vec(out.inter.red_tokens.clone()),
            12800,
        ),
        ("inter.head_out", to_vec(out.inter.head_out.clone()), 966),
        ("inter.pooled", to_vec(out.inter.pooled.clone()), 128),
        (
            "inter.cross_fusion_large_cls",
            to_vec(out.inter.cross_fusion_large_cls.clone()),
            128,
        ),
        (
            "inter.cross_fusion_small",
            to_vec(out.inter.cross_fusion_small.clone()),
            12 * 128,
        ),
    ] {
        assert_fwd(
            &format!("A.legacy.{name}[finite]"),
            &pick_rows(&got, w, &rows),
            &pick_rows(&f32s(&want, name), w, &rows),
        );
    }
    // legacy_subset: the same model on the finite rows only
    let idx: Vec<usize> = i64s(&want, "legacy_subset_indices")
        .iter()
        .map(|&v| v as usize)
        .collect();
    let sub = x.select_rows(&idx).unwrap();
    let out_s = m.forward(&sub.to_batch(m.config(), &device).unwrap());
    assert_fwd(
        "A.legacy_subset.conf_logits",
        &to_vec(out_s.conf_logits.clone()),
        &f32s(&want, "legacy_subset.conf_logits"),
    );
    assert_fwd(
        "A.legacy_subset.traj",
        &to_vec(out_s.traj.clone()),
        &f32s(&want, "legacy_subset.traj"),
    );
    let per = nll(&out_s, &inputs, &idx);
    let mean = per.iter().sum::<f32>() / per.len() as f32;
    assert_rel(
        "A.legacy_subset.loss.nll_mean",
        mean,
        f32s(&want, "legacy_subset.loss.nll_mean")[0],
        1e-5,
    );
    assert_rel(
        "A.legacy.loss.nll_mean_over_finite",
        mean,
        f32s(&want, "loss.nll_mean_over_finite")[0],
        1e-5,
    );
    let want_per = f32s(&want, "loss.nll_per_sample");
    for (k, &r) in idx.iter().enumerate() {
        assert_rel(
            &format!("A.legacy.loss.nll_per_sample[{r}]"),
            per[k],
            want_per[r],
            1e-5,
        );
    }
}
