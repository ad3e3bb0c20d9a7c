//! MPA rescoring against the reference (`WaymoPostProcessing.mpa_nms`) on the model fixture's
//! toy case (`toy.mpa.*` in `../shared/fixtures/model/b-outputs.safetensors`, README 7.2): a
//! model-free case whose suppression is non-trivial and depends on the visiting order.

use metrics::mpa::{MPA_THRESHOLDS, mpa_rescore};
use safetensors::{Dtype, SafeTensors};

fn f32s(st: &SafeTensors, name: &str) -> (Vec<f32>, Vec<usize>) {
    let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(t.dtype(), Dtype::F32, "{name}");
    let v = t
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    (v, t.shape().to_vec())
}

fn bools(st: &SafeTensors, name: &str) -> Vec<bool> {
    let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(t.dtype(), Dtype::BOOL, "{name}");
    t.data().iter().map(|&b| b != 0).collect()
}

#[test]
fn mpa_equals_the_reference_on_the_toy_case() {
    let path = testdata::require_shared!("fixtures/model/b-outputs.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (scores, shape) = f32s(&st, "toy.mpa.scores");
    let (trajs, tshape) = f32s(&st, "toy.mpa.trajs");
    let (want, _) = f32s(&st, "toy.mpa.scores_rescored");
    let (k, t) = (shape[shape.len() - 1], tshape[tshape.len() - 2]);
    let got = mpa_rescore(
        &scores,
        &trajs,
        &bools(&st, "toy.mpa.type"),
        &bools(&st, "toy.mpa.valid"),
        k,
        t,
        MPA_THRESHOLDS,
    )
    .unwrap();
    assert_eq!(got.len(), want.len());
    let mut worst = 0f32;
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        let d = (g - w).abs();
        assert!(d <= 1e-6 + 1e-5 * w.abs(), "score {i}: {g} vs {w}");
        worst = worst.max(d);
    }
    // The case must exercise suppression: some scores change.
    let changed = scores
        .iter()
        .zip(&want)
        .filter(|(a, b)| (*a - *b).abs() > 1e-4)
        .count();
    assert!(changed > 0, "the toy case suppresses nothing");
    println!(
        "toy MPA: max |d| {worst:.2e} over {} scores, {changed} changed",
        got.len()
    );
}
