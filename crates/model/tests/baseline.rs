//! The RedMotion baseline (d 192) and its comparison pre-training methods (PreTraM, Traj-MAE,
//! GraphDINO): exact parameter counts, reference key names, forward shapes on edge-case rows,
//! losses that are finite, reach the encoder and decrease under AdamW, the GraphDINO moving
//! averages, deterministic Traj-MAE masking and exact save/load round trips.

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use model::baseline::{BaselineConfig, BaselineModel, BaselinePretrain};
use model::pretrain_baselines::{dino_loss, info_nce, semantic_mask};
use model::{Device, ModelAInputs, TensorMap, to_vec};

/// burn's generator is shared by the whole process: tests that seed it (or draw from it) run
/// one at a time so that a seed fixes the numbers.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    RNG.lock().unwrap_or_else(|e| e.into_inner())
}

const METHODS: [BaselinePretrain; 3] = [
    BaselinePretrain::PreTraM,
    BaselinePretrain::TrajMae,
    BaselinePretrain::GraphDino,
];

/// `b` rows of `n` tokens with view B (rotated by 5° and shifted by (0.5, -0.3) m). Row 0 is
/// all padding, row 1 has a single real token, the others are all real.
fn inputs(b: usize, n: usize) -> ModelAInputs {
    let mut x = model::bench::synthetic_a(b, n);
    for j in 0..n {
        x.env_mask[j] = false;
        x.env_idx[j] = 10;
        x.env_pos[2 * j] = 0.0;
        x.env_pos[2 * j + 1] = 0.0;
    }
    if b > 1 {
        for j in 1..n {
            x.env_mask[n + j] = false;
            x.env_idx[n + j] = 10;
            x.env_pos[2 * (n + j)] = 0.0;
            x.env_pos[2 * (n + j) + 1] = 0.0;
        }
    }
    let (s, c) = 5f32.to_radians().sin_cos();
    let pos_b = x
        .env_pos
        .chunks(2)
        .flat_map(|p| [p[0] * c - p[1] * s + 0.5, p[1] * c + p[0] * s - 0.3])
        .collect();
    x.env_pos_b = Some(pos_b);
    x.env_idx_b = Some(x.env_idx.clone());
    x
}

fn small(method: BaselinePretrain) -> BaselineConfig {
    BaselineConfig::small_baseline().with_pretrain(method)
}

fn outputs(m: &BaselineModel, x: &ModelAInputs, device: &Device) -> Vec<f32> {
    let out = m.forward(&m.to_batch(x, device).unwrap());
    let mut v = to_vec(out.conf_logits);
    v.extend(to_vec(out.traj));
    v
}

fn scalar(t: Tensor<1>) -> f32 {
    to_vec(t)[0]
}

fn temp_file(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("redmotion-{}-{name}", std::process::id()))
}

#[test]
fn baseline_parameter_count_is_exact() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let mut c = BaselineConfig::paper_baseline();
    let m = BaselineModel::new(&c, &device).unwrap();
    assert_eq!(m.num_params(), 10_067_850);
    assert_eq!(m.num_params_core(), 10_067_850);
    c.horizon = 50;
    assert_eq!(
        BaselineModel::new(&c, &device).unwrap().num_params_core(),
        9_998_370
    );

    // the heads add exactly their layers (spec 3): two Linear-BN-Linear projectors, three
    // block-local layers with FFN 4·d, one copy of the env encoder
    let d = 192;
    let proj = (d * 1024 + 1024) + 2 * 1024 + (1024 * 512 + 512);
    let mae_layer = 3 * (d * d + d) + 2 * d + (d * 768 + 768) + (768 * d + d) + 2 * d;
    let env_encoder =
        11 * 4 + (6 * d + d) + 6 * (3 * (d * d + d) + 4 * d + 2 * d * 2048 + 2048 + d);
    for (method, extra) in [
        (BaselinePretrain::PreTraM, 2 * proj),
        (BaselinePretrain::TrajMae, 3 * mae_layer),
        (BaselinePretrain::GraphDino, env_encoder),
    ] {
        let cm = BaselineConfig::paper_baseline().with_pretrain(method);
        let m = BaselineModel::new(&cm, &device).unwrap();
        assert_eq!(m.num_params_core(), 10_067_850, "{method:?}");
        assert_eq!(m.num_params(), 10_067_850 + extra, "{method:?}");
    }
}

#[test]
fn baseline_keys_follow_the_reference_names() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let c = BaselineConfig::paper_baseline().with_pretrain(BaselinePretrain::GraphDino);
    let keys = BaselineModel::new(&c, &device).unwrap().keys();
    let shape = |k: &str| {
        keys.iter()
            .find(|(n, _)| n == k)
            .map(|(_, s)| s.clone())
            .unwrap_or_else(|| panic!("no key {k}"))
    };
    assert_eq!(
        shape("road_env_encoder.encoder_semantic_embedding.weight"),
        [11, 4]
    );
    assert_eq!(shape("road_env_encoder.to_dim_model.weight"), [192, 6]);
    assert_eq!(
        shape("road_env_encoder.encoder.layers.5.attention.sublayer.to_v.bias"),
        [192]
    );
    assert_eq!(
        shape("road_env_encoder.encoder.layers.0.feed_forward.sublayer.0.weight"),
        [2048, 192]
    );
    assert_eq!(
        shape("ego_trajectory_encoder.to_dim_model.weight"),
        [128, 7]
    );
    assert_eq!(
        shape("ego_trajectory_encoder.layers.5.attn.sublayer.in_proj_weight"),
        [384, 128]
    );
    assert_eq!(shape("ego_trajectory_encoder.linear.weight"), [192, 128]);
    assert_eq!(
        shape("fusion_block.layers.5.feed_forward.sublayer.2.weight"),
        [192, 1024]
    );
    assert_eq!(shape("motion_head.1.weight"), [966, 192]);
    assert_eq!(
        shape("graph_dino_env_teacher.encoder.layers.5.attention.norm.weight"),
        [192]
    );
    assert_eq!(shape("teacher_centers"), [1, 192]);
    assert_eq!(shape("previous_centers"), [1, 192]);
    // env encoder 3 + 6·14, trajectory encoder 5 + 6·12, fusion 6·12, head 4, teacher, 2 centres
    assert_eq!(keys.len(), 87 + 77 + 72 + 4 + 87 + 2);

    let c = BaselineConfig::paper_baseline().with_pretrain(BaselinePretrain::PreTraM);
    let keys = BaselineModel::new(&c, &device).unwrap().keys();
    for k in [
        "env_projector.0.weight",
        "env_projector.1.running_var",
        "env_projector.1.num_batches_tracked",
        "traj_projector.3.weight",
    ] {
        assert!(keys.iter().any(|(n, _)| n == k), "no key {k}");
    }
    let c = BaselineConfig::paper_baseline().with_pretrain(BaselinePretrain::TrajMae);
    let keys = BaselineModel::new(&c, &device).unwrap().keys();
    assert!(keys.iter().any(|(n, s)| n
        == "traj_mae_decoder.layers.2.feed_forward.sublayer.0.weight"
        && s == &[768, 192]));
}

#[test]
fn baseline_config_serde_and_validation() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let c = BaselineConfig::paper_baseline().with_pretrain(BaselinePretrain::GraphDino);
    let text = serde_json::to_string(&c).unwrap();
    assert!(text.contains("\"graph-dino\""), "{text}");
    assert_eq!(serde_json::from_str::<BaselineConfig>(&text).unwrap(), c);
    let pretram = serde_json::to_string(&BaselinePretrain::PreTraM).unwrap();
    let mae = serde_json::to_string(&BaselinePretrain::TrajMae).unwrap();
    assert_eq!(
        (pretram.as_str(), mae.as_str()),
        ("\"pretram\"", "\"traj-mae\"")
    );
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["bogus"] = serde_json::json!(1);
    assert!(serde_json::from_value::<BaselineConfig>(v).is_err());

    let mut bad = BaselineConfig::paper_baseline();
    bad.subsampling = 3;
    assert!(bad.validate().is_err());
    let mut bad = BaselineConfig::paper_baseline();
    bad.fusion_heads = 7;
    assert!(BaselineModel::new(&bad, &model::cpu()).is_err());
}

#[test]
fn baseline_forward_shapes_with_empty_and_single_token_rows() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let c = small(BaselinePretrain::None);
    device.seed(1);
    let m = BaselineModel::new(&c, &device).unwrap();
    // 10 tokens: not a multiple of the window 4
    let x = inputs(4, 10);
    let batch = m.to_batch(&x, &device).unwrap();
    for out in [m.forward(&batch), m.forward_train(&batch)] {
        assert_eq!(out.conf_logits.dims(), [4, 3]);
        assert_eq!(out.traj.dims(), [4, 3, 10, 2]);
        assert!(to_vec(out.conf_logits).iter().all(|v| v.is_finite()));
        assert!(to_vec(out.traj).iter().all(|v| v.is_finite()));
    }
    // inference is deterministic and the chunked batch equals one row at a time
    let all = outputs(&m, &x, &device);
    assert_eq!(all, outputs(&m, &x, &device));
    let (k, p) = (3, 10);
    for r in 0..4 {
        let one = m.forward(&m.to_batch(&x.select_rows(&[r]).unwrap(), &device).unwrap());
        let conf = to_vec(one.conf_logits);
        for (i, v) in conf.iter().enumerate() {
            assert!((v - all[r * k + i]).abs() < 1e-5);
        }
        let traj = to_vec(one.traj);
        let base = 4 * k + r * k * p * 2;
        for (i, v) in traj.iter().enumerate() {
            assert!((v - all[base + i]).abs() < 1e-5);
        }
    }
    // the training forward drops (p = 0.1) and equals inference with p = 0
    let mut train = to_vec(m.forward_train(&batch).traj);
    let eval = to_vec(m.forward(&batch).traj);
    let diff = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    };
    assert!(diff(&train, &eval) > 1e-4);
    let mut c0 = c.clone();
    c0.dropout = 0.0;
    let m0 = BaselineModel::from_tensors(&c0, &m.to_tensors(), &device).unwrap();
    train = to_vec(m0.forward_train(&batch).traj);
    assert!(diff(&train, &eval) < 1e-5);
    // bad inputs are an error, not a panic
    let mut wrong = x.clone();
    wrong.env_idx.pop();
    assert!(m.to_batch(&wrong, &device).is_err());
}

#[test]
fn pretrain_losses_are_finite_and_reach_the_encoder() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu().autodiff();
    let x = inputs(4, 12);
    for method in METHODS {
        device.seed(2);
        let m = BaselineModel::new(&small(method), &device).unwrap();
        let batch = m.to_batch(&x, &device).unwrap();
        for training in [false, true] {
            let l = m.pretrain_loss(&batch, training).unwrap();
            let v = scalar(l.loss.clone());
            assert!(v.is_finite(), "{method:?} loss {v}");
            assert!(!l.parts.is_empty());
            for (name, p) in &l.parts {
                assert!(scalar(p.clone()).is_finite(), "{method:?} {name}");
            }
            let grads = l.loss.backward();
            let g = m.grads(&grads);
            for key in [
                "road_env_encoder.to_dim_model.weight",
                "road_env_encoder.encoder.layers.0.attention.sublayer.to_q.weight",
            ] {
                let gv = g
                    .get(key)
                    .unwrap_or_else(|| panic!("{method:?}: no grad {key}"));
                assert!(
                    gv.to_f32().iter().any(|v| *v != 0.0),
                    "{method:?}: zero gradient for {key}"
                );
            }
            // the pad row of the type embedding starts at zero and never learns
            let emb = g
                .get("road_env_encoder.encoder_semantic_embedding.weight")
                .unwrap()
                .to_f32();
            assert!(emb[..40].iter().any(|v| *v != 0.0) && emb[40..].iter().all(|v| *v == 0.0));
            let w = m.to_tensors();
            let w = w
                .get("road_env_encoder.encoder_semantic_embedding.weight")
                .unwrap();
            assert!(w.to_f32()[40..].iter().all(|v| *v == 0.0));
            // the teacher never learns by gradient
            assert!(
                !g.tensors
                    .keys()
                    .any(|k| k.starts_with("graph_dino_env_teacher"))
            );
        }
    }
}

#[test]
fn pretrain_losses_decrease_under_adamw() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu().autodiff();
    let x = inputs(6, 12);
    for method in METHODS {
        device.seed(3);
        let mut m = BaselineModel::new(&small(method), &device).unwrap();
        let batch = m.to_batch(&x, &device).unwrap();
        let mut optim = AdamWConfig::new().init();
        let mut losses = Vec::new();
        for _ in 0..20 {
            // the same Traj-MAE mask every step: a fixed objective
            device.seed(4);
            let l = m.pretrain_loss(&batch, false).unwrap();
            losses.push(scalar(l.loss.clone()));
            let grads = GradientsParams::from_grads(l.loss.backward(), &m);
            // no after_step: GraphDINO's teacher and centre stay put, so every method
            // minimises one fixed objective (a moving centre raises the teacher's entropy and
            // with it the loss, by design)
            m = optim.step(1e-3, m, grads);
        }
        let (first, last) = (losses[0], losses[losses.len() - 1]);
        println!("{method:?}: loss {first} -> {last}");
        assert!(
            losses.iter().all(|v| v.is_finite()),
            "{method:?} {losses:?}"
        );
        assert!(
            last < 0.9 * first,
            "{method:?} did not decrease: {losses:?}"
        );
    }
}

#[test]
fn graph_dino_trains_with_moving_averages() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu().autodiff();
    let x = inputs(6, 12);
    device.seed(7);
    let c = small(BaselinePretrain::GraphDino);
    // as a resumed run: every parameter (the teacher's too) comes from a weight file
    let fresh = BaselineModel::new(&c, &device).unwrap();
    let mut m = BaselineModel::from_tensors(&c, &fresh.to_tensors(), &device).unwrap();
    let batch = m.to_batch(&x, &device).unwrap();
    let mut optim = AdamWConfig::new().init();
    // the optimiser (weight decay included) never touches the teacher
    let teacher = |m: &BaselineModel| {
        let t = m.to_tensors();
        t.tensors
            .into_iter()
            .filter(|(k, _)| k.starts_with("graph_dino_env_teacher."))
            .collect::<Vec<_>>()
    };
    let before = teacher(&m);
    let l = m.pretrain_loss(&batch, true).unwrap();
    let grads = GradientsParams::from_grads(l.loss.backward(), &m);
    m = optim.step(1e-3, m, grads);
    assert_eq!(before, teacher(&m));
    for _ in 0..20 {
        let l = m.pretrain_loss(&batch, true).unwrap();
        assert!(scalar(l.loss.clone()).is_finite());
        let grads = GradientsParams::from_grads(l.loss.backward(), &m);
        // the reference's order: moving averages first, then the optimiser step
        m = optim.step(1e-3, m.after_step(l.state), grads);
    }
    let pairs = teacher_student(&m.to_tensors());
    assert!(
        pairs.iter().any(|(_, t, s)| t != s),
        "the teacher must follow the student"
    );
    let centre = m.dino_centre().unwrap();
    assert!(centre.iter().all(|v| v.is_finite()) && centre.iter().any(|v| *v != 0.0));
}

#[test]
fn pretrain_methods_need_view_b_and_a_method() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let mut x = inputs(3, 8);
    x.env_idx_b = None;
    x.env_pos_b = None;
    for method in [BaselinePretrain::PreTraM, BaselinePretrain::GraphDino] {
        let m = BaselineModel::new(&small(method), &device).unwrap();
        let batch = m.to_batch(&x, &device).unwrap();
        let err = m.pretrain_loss(&batch, false).unwrap_err().to_string();
        assert!(err.contains("view B"), "{err}");
    }
    let m = BaselineModel::new(&small(BaselinePretrain::TrajMae), &device).unwrap();
    let batch = m.to_batch(&x, &device).unwrap();
    assert!(
        m.pretrain_loss(&batch, false).is_ok(),
        "Traj-MAE uses view A only"
    );
    let m = BaselineModel::new(&small(BaselinePretrain::None), &device).unwrap();
    assert!(m.pretrain_loss(&batch, false).is_err());
}

/// Teacher and student tensors of a GraphDINO model, paired by key.
fn teacher_student(map: &TensorMap) -> Vec<(String, Vec<f32>, Vec<f32>)> {
    map.tensors
        .iter()
        .filter_map(|(k, t)| {
            let rest = k.strip_prefix("graph_dino_env_teacher.")?;
            let s = map.get(&format!("road_env_encoder.{rest}"))?;
            Some((k.clone(), t.to_f32(), s.to_f32()))
        })
        .collect()
}

#[test]
fn graph_dino_after_step_is_the_ema_formula() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let c = small(BaselinePretrain::GraphDino);
    let m = BaselineModel::new(&c, &device).unwrap();
    // the teacher starts as an exact copy of the student
    let pairs = teacher_student(&m.to_tensors());
    assert_eq!(pairs.len(), 3 + 14 * c.env_layers);
    assert!(pairs.iter().all(|(_, t, s)| t == s));
    assert_eq!(m.dino_centre().unwrap(), vec![0.0; c.dim].as_slice());

    // move the student away from the teacher
    let mut map = m.to_tensors();
    for (k, t) in map.tensors.iter_mut() {
        if k.starts_with("road_env_encoder.") {
            let v: Vec<f32> = t
                .to_f32()
                .iter()
                .enumerate()
                .map(|(i, x)| x + 0.01 * (i % 7) as f32 + 0.3)
                .collect();
            *t = model::HostTensor::f32(t.shape.clone(), v);
        }
    }
    let m = BaselineModel::from_tensors(&c, &map, &device).unwrap();
    let before = teacher_student(&m.to_tensors());
    let state: Tensor<1> = Tensor::from_data(
        TensorData::new((0..c.dim).map(|i| i as f32).collect::<Vec<f32>>(), [c.dim]),
        &device,
    );
    let m = m.after_step(Some(state));
    let after = teacher_student(&m.to_tensors());
    let mut max_err = 0.0f32;
    for ((k, t0, s0), (_, t1, s1)) in before.iter().zip(&after) {
        assert_eq!(s0, s1, "the student must not change: {k}");
        for ((a, s), b) in t0.iter().zip(s0).zip(t1) {
            let want = 0.999 * a + 0.001 * s;
            max_err = max_err.max((b - want).abs());
        }
    }
    assert!(max_err < 1e-6, "EMA error {max_err}");
    // centre: 0.9 · 0 + 0.1 · state
    let centre = m.dino_centre().unwrap();
    for (i, v) in centre.iter().enumerate() {
        assert!((v - 0.1 * i as f32).abs() < 1e-5);
    }
    // a second step without new state reuses the stored previous centre
    let m = m.after_step(None);
    for (i, v) in m.dino_centre().unwrap().iter().enumerate() {
        assert!((v - 0.19 * i as f32).abs() < 1e-4);
    }
}

#[test]
fn save_load_round_trip_is_exact() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let x = inputs(3, 9);
    for method in [BaselinePretrain::None].into_iter().chain(METHODS) {
        let c = small(method);
        device.seed(5);
        let mut m = BaselineModel::new(&c, &device).unwrap();
        let batch = m.to_batch(&x, &device).unwrap();
        if method == BaselinePretrain::GraphDino {
            // a non-trivial centre must survive the round trip
            let l = m.pretrain_loss(&batch, false).unwrap();
            m = m.after_step(l.state);
        }
        let path = temp_file(&format!("{method:?}.safetensors"));
        m.save(&path).unwrap();
        let loaded = BaselineModel::load(&c, &path, &device).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(outputs(&m, &x, &device), outputs(&loaded, &x, &device));
        assert_eq!(m.to_tensors().tensors, loaded.to_tensors().tensors);
        if method != BaselinePretrain::None {
            device.seed(6);
            let a = scalar(m.pretrain_loss(&batch, false).unwrap().loss);
            device.seed(6);
            let b = scalar(loaded.pretrain_loss(&batch, false).unwrap().loss);
            assert_eq!(a, b, "{method:?}");
        }
    }
    // a model without heads does not load a checkpoint that has them
    let c = small(BaselinePretrain::PreTraM);
    let m = BaselineModel::new(&c, &device).unwrap();
    let err = BaselineModel::from_tensors(&small(BaselinePretrain::None), &m.to_tensors(), &device);
    assert!(err.is_err());
}

#[test]
fn traj_mae_masking_is_seeded() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    let (b, n) = (3, 20);
    let idx = || {
        let v: Vec<i64> = (0..b * n).map(|i| (i % 10) as i64).collect();
        Tensor::<2, burn::tensor::Int>::from_data(TensorData::new(v, [b, n]), &device)
    };
    let masked = |seed: u64| {
        device.seed(seed);
        semantic_mask(idx(), 0.6)
            .into_data()
            .convert::<i64>()
            .try_to_vec::<i64>()
            .unwrap()
    };
    let a = masked(11);
    assert_eq!(a, masked(11));
    assert_ne!(a, masked(12));
    for r in 0..b {
        let row = &a[r * n..(r + 1) * n];
        assert_eq!(
            row.iter().filter(|&&v| v == 10).count(),
            12,
            "floor(0.6 · 20)"
        );
        // unmasked positions keep their type
        for (j, v) in row.iter().enumerate() {
            assert!(*v == 10 || *v == ((r * n + j) % 10) as i64);
        }
    }
    // the whole loss is reproducible for a seed
    let m = BaselineModel::new(&small(BaselinePretrain::TrajMae), &device).unwrap();
    let batch = m.to_batch(&inputs(3, 12), &device).unwrap();
    let loss = |seed: u64| {
        device.seed(seed);
        scalar(m.pretrain_loss(&batch, false).unwrap().loss)
    };
    assert_eq!(loss(21), loss(21));
    assert_ne!(loss(21), loss(22));
}

#[test]
fn info_nce_and_dino_loss_match_closed_forms() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu();
    // z_i = z_j = [e1; e2]: every row has one positive (cos 1) and two negatives (cos 0),
    // so the loss is log(1 + 2 e^{-1/τ})
    let z: Tensor<2> = Tensor::from_data(
        TensorData::new(vec![1.0f32, 0.0, 0.0, 2.0], [2, 2]),
        &device,
    );
    let tau = 0.5f32;
    let got = scalar(info_nce(z.clone(), z, tau));
    let want = (1.0 + 2.0 * (-1.0 / tau).exp()).ln();
    assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    // a uniform student costs log(D) against any teacher
    let d = 8;
    let t: Tensor<2> = Tensor::from_data(
        TensorData::new(
            (0..2 * d).map(|i| i as f32 * 0.3).collect::<Vec<f32>>(),
            [2, d],
        ),
        &device,
    );
    let s = Tensor::<2>::zeros([2, d], &device);
    let got = scalar(dino_loss(t, s, Tensor::zeros([1, d], &device), 0.06, 0.9));
    assert!((got - (d as f32).ln()).abs() < 1e-5, "{got}");
}

#[test]
fn paper_size_forward_and_pretraining_run() {
    let _rng = model::seeded_rng::exclusive();
    let _rng = rng_lock();
    let device = model::cpu().autodiff();
    // two rows of the reference's 1200 tokens, a quarter of them padding
    let mut x = inputs(2, 1200);
    for j in 0..1200 {
        let real = j < 900;
        x.env_mask[j] = real;
        x.env_idx[j] = if real { (j % 10) as i32 } else { 10 };
    }
    x.env_idx_b = Some(x.env_idx.clone());
    for method in [BaselinePretrain::None].into_iter().chain(METHODS) {
        device.seed(8);
        let c = BaselineConfig::paper_baseline().with_pretrain(method);
        let m = BaselineModel::new(&c, &device).unwrap();
        let batch = m.to_batch(&x, &device).unwrap();
        let t0 = std::time::Instant::now();
        if method == BaselinePretrain::None {
            let out = m.forward_train(&batch);
            assert_eq!(out.traj.dims(), [2, 6, 80, 2]);
            assert!(to_vec(out.traj).iter().all(|v| v.is_finite()));
        } else {
            let l = m.pretrain_loss(&batch, true).unwrap();
            let v = scalar(l.loss.clone());
            let grads = l.loss.backward();
            assert!(v.is_finite(), "{method:?}");
            assert!(
                m.grads(&grads)
                    .get("road_env_encoder.to_dim_model.weight")
                    .is_some()
            );
        }
        println!("paper size {method:?}: {:.2} s", t0.elapsed().as_secs_f64());
    }
}
