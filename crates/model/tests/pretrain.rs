//! Road Barlow Twins pre-training objectives of model A: parameter counts of the heads, finite
//! losses whose gradients reach the encoder, training on a fixed batch lowers them, and red-mae's
//! masking is deterministic under a seeded device.

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use model::bench::synthetic_a;
use model::{ModelAConfig, ModelAInputs, Projector, RedMotionA, to_vec};

const METHODS: [Projector; 4] = [
    Projector::MeanVar,
    Projector::Learned,
    Projector::TrajEnv,
    Projector::RedMae,
];

/// Inputs with padding at the end of every row and a view B = the positions rotated by 5° and
/// shifted (the real augmentation lives in the features crate; any other view works here).
fn two_view_inputs(b: usize, n: usize) -> ModelAInputs {
    let mut x = synthetic_a(b, n);
    for r in 0..b {
        for t in n - 3 - r..n {
            x.env_mask[r * n + t] = false;
            x.env_idx[r * n + t] = 10;
            x.env_pos[(r * n + t) * 2] = 0.0;
            x.env_pos[(r * n + t) * 2 + 1] = 0.0;
        }
    }
    let (c, s) = (5f32.to_radians().cos(), 5f32.to_radians().sin());
    let mut pb = x.env_pos.clone();
    for i in 0..b * n {
        if x.env_mask[i] {
            let (px, py) = (x.env_pos[2 * i], x.env_pos[2 * i + 1]);
            pb[2 * i] = px * c - py * s + 0.5;
            pb[2 * i + 1] = py * c + px * s - 0.3;
        }
    }
    x.env_pos_b = Some(pb);
    x
}

fn small(p: Projector) -> ModelAConfig {
    let mut c = ModelAConfig::small_a();
    c.projector = p;
    c.dropout = 0.0;
    c
}

#[test]
fn paper_head_sizes_match_the_spec() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu();
    // spec section 2A: mean-var 2,929,152; learned 8,663,552; traj-env 790,016
    for (p, want) in [
        (Projector::MeanVar, 2_929_152),
        (Projector::Learned, 8_663_552),
        (Projector::TrajEnv, 790_016),
    ] {
        let m = RedMotionA::new(&ModelAConfig::paper_a_pretrain(p), &device).unwrap();
        assert_eq!(m.num_params_core(), 9_181_338, "{p:?}");
        assert_eq!(m.num_params() - m.num_params_core(), want, "{p:?}");
    }
    // red-mae: 1100 seeds of 128 + 3 block-local layers (3·(128·128+128) + 2 LN + FFN 512)
    let m = RedMotionA::new(&ModelAConfig::paper_a_pretrain(Projector::RedMae), &device).unwrap();
    let layer = 3 * (128 * 128 + 128) + 2 * 256 + (128 * 512 + 512) + (512 * 128 + 128);
    assert_eq!(m.num_params() - m.num_params_core(), 1100 * 128 + 3 * layer);
}

#[test]
fn every_objective_is_finite_and_reaches_the_encoder() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu().autodiff();
    for p in METHODS {
        let cfg = small(p);
        device.seed(7);
        let m = RedMotionA::new(&cfg, &device).unwrap();
        let batch = two_view_inputs(4, 24).to_batch(&cfg, &device).unwrap();
        let out = m.pretrain_loss(&batch, true).unwrap();
        let v = to_vec(out.loss.clone())[0];
        assert!(v.is_finite() && v > 0.0, "{p:?}: loss {v}");
        assert!(!out.parts.is_empty());
        let grads = GradientsParams::from_grads(out.loss.backward(), &m);
        let mut any = false;
        struct Probe<'a>(&'a GradientsParams, &'a mut bool);
        impl burn::module::ModuleVisitor for Probe<'_> {
            fn visit_float<const D: usize>(
                &mut self,
                p: &burn::module::Param<burn::tensor::Tensor<D>>,
            ) {
                if let Some(g) = self.0.get::<D>(p.id) {
                    let s: f32 = to_vec(g.abs().sum())[0];
                    if s > 0.0 {
                        *self.1 = true;
                    }
                }
            }
        }
        // the local transformer (the encoder every objective trains) must get a gradient
        m.visit_local_encoder(&mut Probe(&grads, &mut any));
        assert!(any, "{p:?}: no gradient in the local transformer");
    }
}

#[test]
fn a_few_steps_lower_every_objective_on_a_fixed_batch() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu().autodiff();
    for p in METHODS {
        let cfg = small(p);
        device.seed(11);
        let mut m = RedMotionA::new(&cfg, &device).unwrap();
        let batch = two_view_inputs(6, 24).to_batch(&cfg, &device).unwrap();
        let mut optim = AdamWConfig::new().init();
        let mut losses = Vec::new();
        for step in 0..25 {
            device.seed(100 + step % 2);
            let out = m.pretrain_loss(&batch, true).unwrap();
            losses.push(to_vec(out.loss.clone())[0]);
            let grads = GradientsParams::from_grads(out.loss.backward(), &m);
            m = optim.step(3e-3, m, grads);
        }
        let first = losses[..3].iter().sum::<f32>() / 3.0;
        let last = losses[losses.len() - 3..].iter().sum::<f32>() / 3.0;
        assert!(last < first * 0.9, "{p:?}: {losses:?}");
    }
}

#[test]
fn red_mae_masking_follows_the_device_seed_and_view_b_is_required() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu();
    let cfg = small(Projector::RedMae);
    let m = RedMotionA::new(&cfg, &device).unwrap();
    let batch = two_view_inputs(3, 24).to_batch(&cfg, &device).unwrap();
    let run = |seed| {
        device.seed(seed);
        to_vec(m.pretrain_loss(&batch, false).unwrap().loss)[0]
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));

    let mut one_view = two_view_inputs(3, 24);
    one_view.env_pos_b = None;
    let b = one_view.to_batch(&cfg, &device).unwrap();
    let err = m.pretrain_loss(&b, false).unwrap_err().to_string();
    assert!(err.contains("view B"), "{err}");
    let none = RedMotionA::new(&small(Projector::None), &device).unwrap();
    assert!(none.pretrain_loss(&batch, false).is_err());
}
