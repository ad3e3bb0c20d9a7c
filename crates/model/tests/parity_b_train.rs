//! Model B training-side parity (fixture README 7.4): the train-mode forward with every
//! dropout at 0 on the autodiff backend — burn's differentiable tensor path, not the host
//! inference kernels, the rotary LocalMHA tensor branch among it — the HPTR NLL, the hard1
//! winners, all 465 gradient norms and eleven full gradients against `b-grads`.

mod common;

use common::*;
use features::b::batch::BNetworkInputs;
use model::{BTensors, ModelBConfig, RedMotionB, TensorMap, read_b_inputs, to_vec};

/// The fixture model (dropout 0), its inputs and both fixture files, on the autodiff device.
/// `tamper` may change the weights before they are loaded (the sabotage test).
fn setup(
    tamper: impl FnOnce(&mut TensorMap),
) -> Option<(RedMotionB, BNetworkInputs, TensorMap, TensorMap)> {
    let w = testdata::shared_file("fixtures/model/model-b.safetensors")?;
    let i = testdata::shared_file("fixtures/model/b-inputs.safetensors")?;
    let g = testdata::shared_file("fixtures/model/b-grads.safetensors")?;
    let mut cfg = ModelBConfig::tra_dec_b();
    cfg.dropout = 0.0;
    cfg.geglu_dropout = 0.0;
    let mut weights = TensorMap::read_weights(&w).expect("weights");
    tamper(&mut weights);
    let device = common::device().autodiff();
    let m = RedMotionB::from_tensors(&cfg, &weights, &device).expect("load model B");
    let inputs = read(&i);
    let x = read_b_inputs(&inputs, &cfg).expect("inputs");
    Some((m, x, inputs, read(&g)))
}

/// `|got - want| <= atol + rtol |want|` everywhere, else a failure line.
fn close(name: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32, fails: &mut Vec<String>) {
    let (atol, rtol) = (atol * tol_scale(), rtol * tol_scale());
    if got.len() != want.len() {
        fails.push(format!(
            "{name}: {} values, fixture {}",
            got.len(),
            want.len()
        ));
        return;
    }
    let mut worst = 0f32;
    let mut bad = 0usize;
    for (g, w) in got.iter().zip(want) {
        let d = (g - w).abs();
        worst = worst.max(d);
        if d.is_nan() || d > atol + rtol * w.abs() {
            bad += 1;
        }
    }
    println!("parity {name}: max abs err {worst:.3e}");
    if bad > 0 {
        fails.push(format!(
            "{name}: {bad} values out of tolerance (max |d| {worst:.3e})"
        ));
    }
}

fn rel(name: &str, got: f32, want: f32, tol: f32, fails: &mut Vec<String>) {
    let e = (got - want).abs() / want.abs().max(1e-30);
    println!("parity {name}: {got} vs {want} (rel {e:.3e})");
    if e.is_nan() || e > tol * tol_scale() {
        fails.push(format!("{name}: {got} vs {want} (rel {e:.3e} > {tol:e})"));
    }
}

/// Every check of section 7.4; returns the failures (empty: parity holds).
fn check_training_step(
    m: &RedMotionB,
    x: &BNetworkInputs,
    inputs: &TensorMap,
    want: &TensorMap,
) -> Vec<String> {
    let mut fails = Vec::new();
    let device = common::device().autodiff();
    let out = m.forward_train(&BTensors::new(x, m.config(), &device).unwrap());
    if out.valid != bools(want, "valid") {
        fails.push("valid differs".into());
    }
    let (fa, fr) = (1e-4, 1e-4);
    close(
        "B.train.conf_logits",
        &to_vec(out.conf_logits.clone()),
        &f32s(want, "conf_logits"),
        fa,
        fr,
        &mut fails,
    );
    close(
        "B.train.pred",
        &to_vec(out.pred.clone()),
        &f32s(want, "pred"),
        fa,
        fr,
        &mut fails,
    );

    let role: Vec<bool> = bools(inputs, "ref_role")
        .chunks(3)
        .map(|c| c.iter().any(|&b| b))
        .collect();
    let nll = model::loss::hptr_nll(
        out.pred.clone().reshape([16, 6, 80, 5]),
        out.conf_logits.clone().reshape([16, 6]),
        &f32s(inputs, "gt_pos"),
        &bools(inputs, "gt_valid"),
        &role,
        &device,
    )
    .unwrap();
    if nll.winner != i64s(want, "loss.per_agent.winner") {
        fails.push(format!(
            "hard1 winners differ: {:?} vs {:?}",
            nll.winner,
            i64s(want, "loss.per_agent.winner")
        ));
    }
    close(
        "B.train.loss.per_agent.sum_dist_per_mode",
        &nll.sum_dist_per_mode,
        &f32s(want, "loss.per_agent.sum_dist_per_mode"),
        1e-3,
        1e-5,
        &mut fails,
    );
    for (name, got) in [
        ("counter_traj", nll.counter_traj),
        ("counter_conf", nll.counter_conf),
    ] {
        let w = f32s(want, &format!("loss.hptr_nll.{name}"))[0];
        if got != w {
            fails.push(format!("loss.hptr_nll.{name}: {got} vs {w}"));
        }
    }
    for (name, t) in [
        ("error_pos", nll.error_pos.clone()),
        ("error_conf", nll.error_conf.clone()),
        ("loss", nll.loss.clone()),
    ] {
        rel(
            &format!("B.train.loss.hptr_nll.{name}"),
            to_vec(t)[0],
            f32s(want, &format!("loss.hptr_nll.{name}"))[0],
            1e-5,
            &mut fails,
        );
    }

    let g = m.grads(&nll.loss.backward());
    let mut full = 0;
    for (key, t) in &want.tensors {
        let Some(param) = key.strip_prefix("grad.") else {
            continue;
        };
        full += 1;
        let Some(got) = g.get(param) else {
            fails.push(format!("no gradient for {param}"));
            continue;
        };
        let e = rel_l2(&got.to_f32(), &t.to_f32());
        println!("parity B.grad.{param}: rel L2 err {e:.3e}");
        if e.is_nan() || e > 1e-3 * tol_scale() {
            fails.push(format!("grad {param}: relative L2 error {e:.3e}"));
        }
    }
    if full != 11 {
        fails.push(format!(
            "the fixture holds {full} full gradients, expected 11"
        ));
    }
    // The conf head's last bias adds one scalar to all six logits: its gradient is zero up
    // to rounding, so it is compared absolutely (README 7.4).
    let zero_grad = "decoder._decoders.0.mlp_head.mlp_conf._decoders.0.fc_layers.4.bias";
    let (mut total, mut worst, mut norms) = (0f64, (0f32, ""), 0usize);
    for (key, t) in &want.tensors {
        let Some(param) = key.strip_prefix("gradnorm.") else {
            continue;
        };
        if param == "__total__" {
            continue;
        }
        norms += 1;
        let w = t.to_f32()[0];
        let Some(got) = g.get(param) else {
            fails.push(format!("no gradient for {param}"));
            continue;
        };
        let sq: f64 = got.to_f32().iter().map(|v| (*v as f64).powi(2)).sum();
        total += sq;
        let norm = sq.sqrt() as f32;
        if param == zero_grad {
            if (norm - w).abs() > 1e-5 * tol_scale() {
                fails.push(format!("{param}: grad norm {norm} vs {w} (absolute)"));
            }
        } else {
            let e = (norm - w).abs() / w.abs().max(1e-30);
            if e > worst.0 {
                worst = (e, param);
            }
            if e.is_nan() || e > 1e-4 * tol_scale() {
                fails.push(format!("{param}: grad norm {norm} vs {w} (rel {e:.3e})"));
            }
        }
    }
    println!(
        "parity B.gradnorm.*: {norms} norms, worst rel err {:.3e} ({})",
        worst.0, worst.1
    );
    if norms != 465 || g.tensors.len() != 465 {
        fails.push(format!(
            "{norms} fixture norms and {} parameters with a gradient, expected 465 each",
            g.tensors.len()
        ));
    }
    rel(
        "B.train.gradnorm.__total__",
        total.sqrt() as f32,
        f32s(want, "gradnorm.__total__")[0],
        1e-4,
        &mut fails,
    );
    fails
}

#[test]
fn model_b_hptr_nll_gradients() {
    testdata::require_shared!("fixtures/model/b-grads.safetensors");
    let Some((m, x, inputs, want)) = setup(|_| {}) else {
        return;
    };
    let fails = check_training_step(&m, &x, &inputs, &want);
    assert!(fails.is_empty(), "B training parity:\n{}", fails.join("\n"));
}

/// Sabotage: the rotary positions of the first LocalMHA scaled by 3% (what a wrong offset or
/// frequency in the tensor branch does) must fail the check — in the forward, the loss and
/// the gradients — so the check above is not vacuous.
#[test]
fn model_b_training_check_catches_a_wrong_rotary_embedding() {
    testdata::require_shared!("fixtures/model/b-grads.safetensors");
    let key = "intra_class_encoder.local_encoder.blocks.0.0.attn_fn.rel_pos.inv_freq";
    let Some((m, x, inputs, want)) = setup(|w| {
        let t = w.get(key).expect("rotary frequencies in the weights");
        let scaled: Vec<f32> = t.to_f32().iter().map(|f| f * 1.03).collect();
        let shape = t.shape.clone();
        w.insert(key, model::store::HostTensor::f32(shape, scaled));
    }) else {
        return;
    };
    let fails = check_training_step(&m, &x, &inputs, &want);
    println!("sabotaged: {}", fails.join("\n"));
    assert!(
        fails.iter().any(|f| f.starts_with("B.train.pred")),
        "the forward check missed it: {fails:?}"
    );
    assert!(
        fails.iter().any(|f| f.starts_with("grad ")),
        "the full-gradient check missed it: {fails:?}"
    );
}

/// Float32 robustness of the whole training step: every float weight perturbed by up to one
/// ulp (x·(1 + u·2ε), u uniform in ±1/2; 11 seeds) must still pass every check. A few of the
/// fixture's gradient norms (LayerNorm weights of the decoder's anchor transformer, ~0.03
/// beside neighbours of 50-2500) sit near float32's limit: with an f32 row sum in the softmax
/// backward, three of these 11 perturbations failed the 1e-4 tolerance. About 75 s, so it runs
/// on demand: `cargo test --release -p model --test parity_b_train -- --ignored`.
#[test]
#[ignore = "75 s; run when changing a training kernel"]
fn model_b_training_step_passes_under_one_ulp_weight_perturbations() {
    testdata::require_shared!("fixtures/model/b-grads.safetensors");
    let mut failed = Vec::new();
    for seed in 1..=11u64 {
        let Some((m, x, inputs, want)) = setup(|w| {
            let mut state = seed;
            for (name, t) in w.tensors.iter_mut() {
                // The rotary frequencies are buffers the reference computes, not weights.
                if name.contains("inv_freq") || !matches!(t.data, model::HostData::F32(_)) {
                    continue;
                }
                let perturbed: Vec<f32> = t
                    .to_f32()
                    .iter()
                    .map(|&v| {
                        state = state
                            .wrapping_mul(6_364_136_223_846_793_005)
                            .wrapping_add(1_442_695_040_888_963_407);
                        let u = (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
                        v * (1.0 + u * 2.0 * f32::EPSILON)
                    })
                    .collect();
                *t = model::HostTensor::f32(t.shape.clone(), perturbed);
            }
        }) else {
            return;
        };
        let fails = check_training_step(&m, &x, &inputs, &want);
        if !fails.is_empty() {
            failed.push(format!("seed {seed}: {}", fails.join("; ")));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
