//! Model B parity: outputs, intermediates, HPTR NLL, MPA rescoring; both weight formats.

mod common;

use burn::tensor::activation::softmax;
use common::*;
use features::b::batch::BNetworkInputs;
use model::{BTensors, ModelBConfig, RedMotionB, TensorMap, read_b_inputs, to_vec};

fn setup(weights: &str) -> Option<(RedMotionB, BNetworkInputs, TensorMap, TensorMap)> {
    let w = testdata::shared_file(weights)?;
    let i = testdata::shared_file("fixtures/model/b-inputs.safetensors")?;
    let o = testdata::shared_file("fixtures/model/b-outputs.safetensors")?;
    let cfg = ModelBConfig::tra_dec_b();
    let m = RedMotionB::load(&cfg, &w, &common::device()).expect("load model B");
    let inputs = read(&i);
    let x = read_b_inputs(&inputs, &cfg).expect("inputs");
    Some((m, x, inputs, read(&o)))
}

#[test]
fn model_b_ckpt_and_safetensors_hold_the_same_weights() {
    let Some(a) = testdata::shared_file("fixtures/model/model-b.ckpt") else {
        return;
    };
    let Some(b) = testdata::shared_file("fixtures/model/model-b.safetensors") else {
        return;
    };
    let ck = TensorMap::read_weights(&a).unwrap();
    let st = TensorMap::read_weights(&b).unwrap();
    assert_eq!(ck.tensors.len(), 468);
    assert_eq!(ck.tensors, st.tensors);
}

// The weights come from the safetensors copy so that the device check can carry them without
// the 24 MiB Lightning checkpoint; `model_b_ckpt_and_safetensors_hold_the_same_weights` and the
// CLI's `infer_b_from_the_lightning_checkpoint_matches_the_reference` cover the `.ckpt` path.
#[test]
fn model_b_outputs_intermediates_loss_and_mpa() {
    let Some((m, x, inputs, want)) = setup("fixtures/model/model-b.safetensors") else {
        return;
    };
    let device = common::device();
    let out = m.forward(&BTensors::new(&x, m.config(), &device).unwrap());
    assert_eq!(out.valid, bools(&want, "valid"), "valid");
    let logits = to_vec(out.conf_logits.clone());
    assert_fwd("B.conf_logits", &logits, &f32s(&want, "conf_logits"));
    assert_fwd(
        "B.conf_softmax",
        &to_vec(softmax(out.conf_logits.clone(), 3)),
        &f32s(&want, "conf_softmax"),
    );
    let pred = to_vec(out.pred.clone());
    assert_fwd("B.pred", &pred, &f32s(&want, "pred"));

    let i = &out.inter;
    let d = 128;
    let samples: Vec<usize> = i64s(&want, "inter.sample_indices")
        .iter()
        .map(|&v| v as usize)
        .collect();
    assert_fwd(
        "B.inter.fc_target",
        &to_vec(i.fc_target.clone()),
        &f32s(&want, "inter.fc_target"),
    );
    assert_fwd(
        "B.inter.fc_other",
        &to_vec(i.fc_other.clone()),
        &f32s(&want, "inter.fc_other"),
    );
    let fc_map = to_vec(i.fc_map.clone());
    assert_fwd(
        "B.inter.fc_map.sum",
        &row_sums(&fc_map, d),
        &f32s(&want, "inter.fc_map.sum"),
    );
    assert_fwd(
        "B.inter.fc_map.sumsq",
        &row_sumsq(&fc_map, d),
        &f32s(&want, "inter.fc_map.sumsq"),
    );
    let rows: Vec<usize> = samples
        .iter()
        .flat_map(|&s| (0..16 * 20).map(move |j| s * 2560 + j))
        .collect();
    assert_fwd(
        "B.inter.fc_map.slice",
        &pick_rows(&fc_map, d, &rows),
        &f32s(&want, "inter.fc_map.slice"),
    );
    let fc_tl = to_vec(i.fc_tl.clone());
    assert_fwd(
        "B.inter.fc_tl.sum",
        &row_sums(&fc_tl, d),
        &f32s(&want, "inter.fc_tl.sum"),
    );
    assert_fwd(
        "B.inter.fc_tl.sumsq",
        &row_sumsq(&fc_tl, d),
        &f32s(&want, "inter.fc_tl.sumsq"),
    );
    assert_fwd(
        "B.inter.fc_tl.samples",
        &pick_rows(&fc_tl, 264 * d, &samples),
        &f32s(&want, "inter.fc_tl.samples"),
    );
    assert_fwd(
        "B.inter.traj_tokens",
        &to_vec(i.traj_tokens.clone()),
        &f32s(&want, "inter.traj_tokens"),
    );
    let local = to_vec(i.local_tokens.clone());
    assert_fwd(
        "B.inter.local_tokens.sum",
        &row_sums(&local, d),
        &f32s(&want, "inter.local_tokens.sum"),
    );
    assert_fwd(
        "B.inter.local_tokens.sumsq",
        &row_sumsq(&local, d),
        &f32s(&want, "inter.local_tokens.sumsq"),
    );
    let toks: Vec<usize> = i64s(&want, "inter.local_tokens.slice_tokens")
        .iter()
        .map(|&v| v as usize)
        .collect();
    let rows: Vec<usize> = samples
        .iter()
        .flat_map(|&s| toks.iter().map(move |&t| s * 2608 + t))
        .collect();
    assert_fwd(
        "B.inter.local_tokens.slice",
        &pick_rows(&local, d, &rows),
        &f32s(&want, "inter.local_tokens.slice"),
    );
    let red = to_vec(i.red_tokens.clone());
    assert_fwd(
        "B.inter.red_tokens.sum",
        &row_sums(&red, d),
        &f32s(&want, "inter.red_tokens.sum"),
    );
    assert_fwd(
        "B.inter.red_tokens.sumsq",
        &row_sumsq(&red, d),
        &f32s(&want, "inter.red_tokens.sumsq"),
    );
    assert_fwd(
        "B.inter.red_tokens.samples",
        &pick_rows(&red, 100 * d, &samples),
        &f32s(&want, "inter.red_tokens.samples"),
    );
    assert_fwd(
        "B.inter.cross_fusion_small",
        &to_vec(i.cross_fusion_small.clone()),
        &f32s(&want, "inter.cross_fusion_small"),
    );
    assert_fwd(
        "B.inter.cross_fusion_large_cls",
        &to_vec(i.cross_fusion_large_cls.clone()),
        &f32s(&want, "inter.cross_fusion_large_cls"),
    );
    let ctx = to_vec(i.context_tokens.clone());
    assert_fwd(
        "B.inter.context_tokens.sum",
        &row_sums(&ctx, d),
        &f32s(&want, "inter.context_tokens.sum"),
    );
    let first13: Vec<usize> = (0..16)
        .flat_map(|r| (0..13).map(move |j| r * 2985 + j))
        .collect();
    assert_fwd(
        "B.inter.context_tokens_first13",
        &pick_rows(&ctx, d, &first13),
        &f32s(&want, "inter.context_tokens_first13"),
    );
    let batch = BTensors::new(&x, m.config(), &device).unwrap();
    let invalid: Vec<bool> = batch.context_valid.iter().map(|&v| !v).collect();
    assert_eq!(
        invalid,
        bools(&want, "inter.context_invalid"),
        "context_invalid"
    );
    for (name, t) in [
        ("latents_after_cross", i.latents_after_cross.clone()),
        ("latents", i.latents.clone()),
    ] {
        let v = to_vec(t);
        assert_fwd(
            &format!("B.inter.{name}.sum"),
            &row_sums(&v, d),
            &f32s(&want, &format!("inter.{name}.sum")),
        );
        assert_fwd(
            &format!("B.inter.{name}.sumsq"),
            &row_sumsq(&v, d),
            &f32s(&want, &format!("inter.{name}.sumsq")),
        );
        assert_fwd(
            &format!("B.inter.{name}.samples"),
            &pick_rows(&v, 192 * d, &samples),
            &f32s(&want, &format!("inter.{name}.samples")),
        );
    }
    assert_fwd(
        "B.inter.anchor_tokens",
        &to_vec(i.anchor_tokens.clone()),
        &f32s(&want, "inter.anchor_tokens"),
    );

    // HPTR NLL
    let role: Vec<bool> = bools(&inputs, "ref_role")
        .chunks(3)
        .map(|c| c.iter().any(|&b| b))
        .collect();
    let nll = model::loss::hptr_nll(
        out.pred.clone().reshape([16, 6, 80, 5]),
        out.conf_logits.clone().reshape([16, 6]),
        &f32s(&inputs, "gt_pos"),
        &bools(&inputs, "gt_valid"),
        &role,
        &device,
    )
    .unwrap();
    assert_eq!(nll.winner, i64s(&want, "loss.per_agent.winner"), "winner");
    assert_eq!(nll.used, bools(&want, "loss.per_agent.used"), "used");
    assert_eq!(
        nll.n_steps,
        i64s(&want, "loss.per_agent.n_steps"),
        "n_steps"
    );
    assert_close(
        "B.loss.per_agent.sum_dist_per_mode",
        &nll.sum_dist_per_mode,
        &f32s(&want, "loss.per_agent.sum_dist_per_mode"),
        1e-3,
        1e-5,
    );
    assert_close(
        "B.loss.per_agent.pos_nll_sum",
        &to_vec(nll.pos_nll_sum.clone()),
        &f32s(&want, "loss.per_agent.pos_nll_sum"),
        1e-4,
        1e-5,
    );
    assert_close(
        "B.loss.per_agent.conf_ce",
        &to_vec(nll.conf_ce.clone()),
        &f32s(&want, "loss.per_agent.conf_ce"),
        1e-5,
        1e-5,
    );
    assert_eq!(
        nll.counter_traj,
        f32s(&want, "loss.hptr_nll.counter_traj")[0]
    );
    assert_eq!(
        nll.counter_conf,
        f32s(&want, "loss.hptr_nll.counter_conf")[0]
    );
    assert_rel(
        "B.loss.hptr_nll.error_pos",
        to_vec(nll.error_pos)[0],
        f32s(&want, "loss.hptr_nll.error_pos")[0],
        1e-5,
    );
    assert_rel(
        "B.loss.hptr_nll.error_conf",
        to_vec(nll.error_conf)[0],
        f32s(&want, "loss.hptr_nll.error_conf")[0],
        1e-5,
    );
    assert_rel(
        "B.loss.hptr_nll.loss",
        to_vec(nll.loss)[0],
        f32s(&want, "loss.hptr_nll.loss")[0],
        1e-5,
    );

    // MPA on the model's scores
    let before = to_vec(softmax(out.conf_logits.clone(), 3));
    assert_fwd(
        "B.post.mpa.scores_before",
        &before,
        &f32s(&want, "post.mpa.scores_before"),
    );
    let trajs: Vec<f32> = pred.chunks(5).flat_map(|c| [c[0], c[1]]).collect();
    let rescored = metrics::mpa::mpa_rescore(
        &f32s(&want, "post.mpa.scores_before"),
        &trajs,
        &bools(&inputs, "ref_type"),
        &out.valid,
        6,
        80,
        metrics::mpa::MPA_THRESHOLDS,
    )
    .unwrap();
    assert_close(
        "B.post.mpa.scores_rescored",
        &rescored,
        &f32s(&want, "post.mpa.scores_rescored"),
        1e-6,
        1e-5,
    );
}

#[test]
fn model_b_loads_from_safetensors_too() {
    let Some((m, x, _, want)) = setup("fixtures/model/model-b.safetensors") else {
        return;
    };
    let out = m.forward(&BTensors::new(&x, m.config(), &common::device()).unwrap());
    assert_fwd(
        "B(safetensors).conf_logits",
        &to_vec(out.conf_logits),
        &f32s(&want, "conf_logits"),
    );
}

#[test]
fn tolerances_scale_only_on_a_gpu() {
    assert_eq!(common::tol_scale_for(false, ""), 1.0);
    assert_eq!(common::tol_scale_for(false, "1"), 1.0);
    assert_eq!(common::tol_scale_for(true, "4"), 4.0);
    assert_eq!(common::tol_scale_for(true, ""), 1.0);
    let cpu = std::panic::catch_unwind(|| common::tol_scale_for(false, "4"));
    assert!(
        cpu.is_err(),
        "a CPU run must not loosen the fixture tolerances"
    );
    assert!(std::panic::catch_unwind(|| common::tol_scale_for(true, "0.5")).is_err());
}
