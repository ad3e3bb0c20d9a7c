//! Training-mode dropout: inference is deterministic, the training forward drops with p > 0 and
//! equals inference with p = 0; the batch-parallel inference equals a one-row-at-a-time pass.

use model::bench::{synthetic_a, synthetic_b};
use model::{BTensors, ModelAConfig, ModelBConfig, RedMotionA, RedMotionB, to_vec};

fn a_outputs(out: model::model_a::AOutput) -> Vec<f32> {
    let mut v = to_vec(out.conf_logits);
    v.extend(to_vec(out.traj));
    v
}

fn b_outputs(out: model::model_b::BOutput) -> Vec<f32> {
    let mut v = to_vec(out.conf_logits);
    v.extend(to_vec(out.pred));
    v
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn model_a_dropout_only_in_training_forward() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu();
    let mut cfg = ModelAConfig::small_a();
    cfg.dropout = 0.3;
    let m = RedMotionA::new(&cfg, &device).unwrap();
    let batch = synthetic_a(3, 40).to_batch(&cfg, &device).unwrap();
    let eval1 = a_outputs(m.forward(&batch));
    let eval2 = a_outputs(m.forward(&batch));
    assert_eq!(eval1, eval2, "inference must be deterministic");
    let train = a_outputs(m.forward_train(&batch));
    assert!(train.iter().all(|v| v.is_finite()));
    assert!(
        max_abs_diff(&train, &eval1) > 1e-3,
        "training forward with p = 0.3 must differ from inference"
    );

    let mut cfg0 = cfg.clone();
    cfg0.dropout = 0.0;
    let m0 = RedMotionA::from_tensors(&cfg0, &m.to_tensors(), &device).unwrap();
    let train0 = a_outputs(m0.forward_train(&batch));
    assert!(
        max_abs_diff(&train0, &eval1) <= 1e-5,
        "training forward with p = 0 must equal inference"
    );
}

#[test]
fn model_b_dropout_only_in_training_forward() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu();
    let mut cfg = ModelBConfig::small_b();
    cfg.dropout = 0.3;
    cfg.geglu_dropout = 0.3;
    let m = RedMotionB::new(&cfg, &device).unwrap();
    let batch = BTensors::new(&synthetic_b(&cfg, 3), &cfg, &device).unwrap();
    let eval1 = b_outputs(m.forward(&batch));
    let eval2 = b_outputs(m.forward(&batch));
    assert_eq!(eval1, eval2, "inference must be deterministic");
    let train = b_outputs(m.forward_train(&batch));
    assert!(train.iter().all(|v| v.is_finite()));
    assert!(
        max_abs_diff(&train, &eval1) > 1e-3,
        "training forward with p = 0.3 must differ from inference"
    );

    let mut cfg0 = cfg.clone();
    cfg0.dropout = 0.0;
    cfg0.geglu_dropout = 0.0;
    let m0 = RedMotionB::from_tensors(&cfg0, &m.to_tensors(), &device).unwrap();
    let train0 = b_outputs(m0.forward_train(&batch));
    assert!(
        max_abs_diff(&train0, &eval1) <= 1e-5,
        "training forward with p = 0 must equal inference"
    );
}

#[test]
fn old_configs_without_dropout_fields_still_parse() {
    let _rng = model::seeded_rng::exclusive();
    let mut a = model::ModelConfig::preset("small-a")
        .unwrap()
        .to_toml()
        .unwrap();
    a = a
        .lines()
        .filter(|l| !l.starts_with("dropout"))
        .collect::<Vec<_>>()
        .join("\n");
    match model::ModelConfig::from_toml(&a).unwrap() {
        model::ModelConfig::A(c) => assert_eq!(c.dropout, 0.1),
        other => panic!("expected A, got {other:?}"),
    }
    let mut b = model::ModelConfig::preset("small-b")
        .unwrap()
        .to_toml()
        .unwrap();
    b = b
        .lines()
        .filter(|l| !l.starts_with("dropout") && !l.starts_with("geglu_dropout"))
        .collect::<Vec<_>>()
        .join("\n");
    match model::ModelConfig::from_toml(&b).unwrap() {
        model::ModelConfig::B(c) => {
            assert_eq!(c.dropout, 0.1);
            assert_eq!(c.geglu_dropout, 0.2);
        }
        other => panic!("expected B, got {other:?}"),
    }
}

#[test]
fn parallel_inference_equals_row_by_row() {
    let _rng = model::seeded_rng::exclusive();
    let device = model::cpu();
    let cfg = ModelAConfig::small_a();
    let m = RedMotionA::new(&cfg, &device).unwrap();
    let batch = synthetic_a(5, 40).to_batch(&cfg, &device).unwrap();
    let all = a_outputs(m.forward(&batch));
    let rows: Vec<f32> = (0..5)
        .flat_map(|r| a_outputs(m.forward(&batch.rows(r, r + 1))))
        .collect();
    // conf_logits then traj: reorder the row-by-row parts the same way
    let k = cfg.proposals;
    let per_row = rows.len() / 5;
    let mut conf = Vec::new();
    let mut traj = Vec::new();
    for r in 0..5 {
        conf.extend_from_slice(&rows[r * per_row..r * per_row + k]);
        traj.extend_from_slice(&rows[r * per_row + k..(r + 1) * per_row]);
    }
    conf.extend(traj);
    assert!(max_abs_diff(&all, &conf) <= 1e-5);

    // the dropout-free training forward is one pass over all rows
    let mut cb = ModelBConfig::small_b();
    cb.dropout = 0.0;
    cb.geglu_dropout = 0.0;
    let mb = RedMotionB::new(&cb, &device).unwrap();
    let xb = BTensors::new(&synthetic_b(&cb, 16), &cb, &device).unwrap();
    let all = b_outputs(mb.forward(&xb));
    let one = b_outputs(mb.forward_train(&xb));
    assert!(max_abs_diff(&all, &one) <= 1e-5);
}
