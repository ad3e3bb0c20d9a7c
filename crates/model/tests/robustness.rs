//! No NaN with the correct mask, typed errors on bad input, weight I/O round trips.

use model::bench::{synthetic_a, synthetic_b};
use model::{
    BTensors, ModelAConfig, ModelAInputs, ModelBConfig, ModelError, RedMotionA, RedMotionB,
    TensorMap, to_vec,
};

fn model_a(cfg: &ModelAConfig) -> RedMotionA {
    let device = model::cpu();
    match testdata::shared_file("fixtures/model/model-a.safetensors") {
        Some(p) if cfg.dim == 128 => RedMotionA::load(cfg, &p, &device).expect("load"),
        _ => RedMotionA::new(cfg, &device).expect("new"),
    }
}

fn finite_a(m: &RedMotionA, x: &ModelAInputs) -> bool {
    let out = m.forward(&x.to_batch(m.config(), &model::cpu()).unwrap());
    to_vec(out.conf_logits)
        .iter()
        .chain(to_vec(out.traj).iter())
        .all(|v| v.is_finite())
}

#[test]
fn model_a_fixed_mask_never_nan() {
    let m = model_a(&ModelAConfig::paper_a());
    // all 1200 tokens real (NaN under the legacy mask)
    let full = synthetic_a(1, 1200);
    assert!(finite_a(&m, &full));
    // a single real token, the rest padding
    let mut one = synthetic_a(1, 1200);
    for j in 1..1200 {
        one.env_mask[j] = false;
        one.env_idx[j] = 10;
        one.env_pos[2 * j] = 0.0;
        one.env_pos[2 * j + 1] = 0.0;
    }
    assert!(finite_a(&m, &one));
    // no real token at all: still finite with the fixed mask
    let mut none = one.clone();
    none.env_mask[0] = false;
    none.env_idx[0] = 10;
    assert!(finite_a(&m, &none));
}

#[test]
fn model_a_legacy_mask_gives_nan_without_padding() {
    let mut cfg = ModelAConfig::paper_a();
    cfg.legacy_inverted_red_mask = true;
    let m = model_a(&cfg);
    assert!(!finite_a(&m, &synthetic_a(1, 1200)));
}

#[test]
fn model_b_all_invalid_targets_are_finite_and_zero() {
    let cfg = ModelBConfig::tra_dec_b();
    let device = model::cpu();
    let m = match testdata::shared_file("fixtures/model/model-b.safetensors") {
        Some(p) => RedMotionB::load(&cfg, &p, &device).unwrap(),
        None => RedMotionB::new(&cfg, &device).unwrap(),
    };
    let mut x = synthetic_b(&cfg, 8);
    // targets 2..8 completely invalid, with garbage features
    let t = cfg.history;
    for r in 2..8 {
        x.target_valid[r * t..(r + 1) * t]
            .iter_mut()
            .for_each(|v| *v = false);
        x.target_type[r * 3..(r + 1) * 3]
            .iter_mut()
            .for_each(|v| *v = false);
        let o = x.n_other * t;
        x.other_valid[r * o..(r + 1) * o]
            .iter_mut()
            .for_each(|v| *v = false);
        let mp = x.n_map * cfg.pl_nodes;
        x.map_valid[r * mp..(r + 1) * mp]
            .iter_mut()
            .for_each(|v| *v = false);
        let tl = t * x.n_tl;
        x.tl_valid[r * tl..(r + 1) * tl]
            .iter_mut()
            .for_each(|v| *v = false);
    }
    // target 1: valid only in the first history step, nothing else valid
    x.target_valid[t..2 * t]
        .iter_mut()
        .enumerate()
        .for_each(|(s, v)| *v = s == 0);
    let out = m.forward(&BTensors::new(&x, &cfg, &device).unwrap());
    let conf = to_vec(out.conf_logits);
    let pred = to_vec(out.pred);
    assert!(conf.iter().chain(pred.iter()).all(|v| v.is_finite()));
    let k = cfg.proposals;
    assert!(
        conf[2 * k..].iter().all(|&v| v == 0.0),
        "invalid targets give exactly 0"
    );
    assert_eq!(
        out.valid,
        vec![true, true, false, false, false, false, false, false]
    );
}

#[test]
fn bad_inputs_are_typed_errors() {
    let cfg = ModelAConfig::small_a();
    let device = model::cpu();
    let mut x = synthetic_a(2, 16);
    x.env_idx[3] = 11;
    assert!(matches!(
        x.to_batch(&cfg, &device),
        Err(ModelError::Input { .. })
    ));
    let mut x = synthetic_a(2, 16);
    x.env_pos.pop();
    assert!(matches!(
        x.to_batch(&cfg, &device),
        Err(ModelError::Input { .. })
    ));
    let mut x = synthetic_a(2, 16);
    x.ego_pos[0] = f32::NAN;
    assert!(matches!(
        x.to_batch(&cfg, &device),
        Err(ModelError::Input { .. })
    ));
    assert!(matches!(
        ModelAInputs::from_tensors(&TensorMap::new()),
        Err(ModelError::Input { .. })
    ));
    let mut bad = ModelAConfig::small_a();
    bad.decoder_heads = 5;
    assert!(matches!(
        RedMotionA::new(&bad, &device),
        Err(ModelError::Config(_))
    ));
}

#[test]
fn small_models_run_and_round_trip_through_safetensors() {
    let device = model::cpu();
    let dir = std::env::temp_dir().join(format!("model-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ca = ModelAConfig::small_a();
    let a = RedMotionA::new(&ca, &device).unwrap();
    let pa = dir.join("a.safetensors");
    a.save(&pa).unwrap();
    let a2 = RedMotionA::load(&ca, &pa, &device).unwrap();
    assert_eq!(a.to_tensors().tensors, a2.to_tensors().tensors);
    let x = synthetic_a(2, 16);
    let o1 = to_vec(a.forward(&x.to_batch(&ca, &device).unwrap()).traj);
    let o2 = to_vec(a2.forward(&x.to_batch(&ca, &device).unwrap()).traj);
    assert_eq!(o1, o2);
    assert_eq!(o1.len(), 2 * ca.proposals * ca.n_points() * 2);

    let cb = ModelBConfig::small_b();
    let b = RedMotionB::new(&cb, &device).unwrap();
    let pb = dir.join("b.safetensors");
    b.save(&pb).unwrap();
    let b2 = RedMotionB::load(&cb, &pb, &device).unwrap();
    assert_eq!(b.to_tensors().tensors, b2.to_tensors().tensors);
    let xb = synthetic_b(&cb, 3);
    let out = b2.forward(&BTensors::new(&xb, &cb, &device).unwrap());
    assert_eq!(out.pred.dims(), [1, 1, 3, cb.proposals, cb.horizon, 5]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn weight_mismatches_are_listed() {
    let device = model::cpu();
    let ca = ModelAConfig::small_a();
    let mut map = RedMotionA::new(&ca, &device).unwrap().to_tensors();
    map.tensors.remove("motion_head.1.bias");
    map.insert("bogus.weight", model::HostTensor::f32(vec![1], vec![0.0]));
    let key = "fusion_embeddings.weight".to_string();
    map.insert(
        key.clone(),
        model::HostTensor::f32(vec![3, 32], vec![0.0; 96]),
    );
    let err = RedMotionA::from_tensors(&ca, &map, &device).unwrap_err();
    let ModelError::Weights(w) = err else {
        panic!("expected a weight mismatch, got {err}")
    };
    assert_eq!(w.missing, vec!["motion_head.1.bias".to_string()]);
    assert_eq!(w.unexpected, vec!["bogus.weight".to_string()]);
    assert_eq!(w.mis_shaped, vec![(key, vec![2, 32], vec![3, 32])]);
}

#[test]
fn subsampled_b_upsamples_to_horizon() {
    let device = model::cpu();
    let mut cb = ModelBConfig::small_b();
    cb.subsampling = 2;
    let b = RedMotionB::new(&cb, &device).unwrap();
    let out = b.forward(&BTensors::new(&synthetic_b(&cb, 2), &cb, &device).unwrap());
    assert_eq!(out.pred.dims()[4], cb.horizon);
    assert!(to_vec(out.pred).iter().all(|v| v.is_finite()));
}
