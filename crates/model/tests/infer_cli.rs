//! `model::infer::run` end to end on the fixtures (what `redmotion infer` calls).

use model::TensorMap;
use model::device::DeviceSpec;
use model::infer::{Variant, run};
use model::precision::Precision;

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn infer_a_and_b_write_fixture_named_outputs() {
    let Some(wa) = testdata::shared_file("fixtures/model/model-a.safetensors") else {
        return;
    };
    let ia = testdata::require_shared!("fixtures/model/a-inputs.safetensors");
    let fa = testdata::require_shared!("fixtures/model/a-outputs-fixed.safetensors");
    let wb = testdata::require_shared!("fixtures/model/model-b.ckpt");
    let ib = testdata::require_shared!("fixtures/model/b-inputs.safetensors");
    let fb = testdata::require_shared!("fixtures/model/b-outputs.safetensors");
    let dir = std::env::temp_dir().join(format!("model-infer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let oa = dir.join("a.safetensors");
    let s = run(
        Variant::A,
        &wa,
        &ia,
        &oa,
        false,
        DeviceSpec::Cpu,
        Precision::F32,
    )
    .unwrap();
    assert_eq!(s.written, vec!["conf_logits", "conf_softmax", "traj"]);
    assert!(s.non_finite_rows.is_empty());
    let got = TensorMap::read_safetensors(&oa).unwrap();
    let want = TensorMap::read_safetensors(&fa).unwrap();
    for n in ["conf_logits", "conf_softmax", "traj"] {
        let e = max_abs(
            &got.get(n).unwrap().to_f32(),
            &want.get(n).unwrap().to_f32(),
        );
        println!("infer A {n}: max abs err {e:.3e}");
        assert!(e < 1e-3, "{n}: {e}");
    }
    let ol = dir.join("al.safetensors");
    let s = run(
        Variant::A,
        &wa,
        &ia,
        &ol,
        true,
        DeviceSpec::Cpu,
        Precision::F32,
    )
    .unwrap();
    assert_eq!(
        s.non_finite_rows,
        vec![1],
        "the sample without padding is NaN under the legacy mask"
    );

    let ob = dir.join("b.safetensors");
    let s = run(
        Variant::B,
        &wb,
        &ib,
        &ob,
        false,
        DeviceSpec::Cpu,
        Precision::F32,
    )
    .unwrap();
    assert_eq!(
        s.written,
        vec!["conf_logits", "conf_softmax", "pred", "valid"]
    );
    let got = TensorMap::read_safetensors(&ob).unwrap();
    let want = TensorMap::read_safetensors(&fb).unwrap();
    for n in ["conf_logits", "conf_softmax", "pred"] {
        let e = max_abs(
            &got.get(n).unwrap().to_f32(),
            &want.get(n).unwrap().to_f32(),
        );
        println!("infer B {n}: max abs err {e:.3e}");
        assert!(e < 1e-3, "{n}: {e}");
    }
    assert_eq!(
        got.get("valid").unwrap().to_bool(),
        want.get("valid").unwrap().to_bool()
    );
    assert!(
        run(
            Variant::B,
            &wa,
            &ib,
            &ob,
            false,
            DeviceSpec::Cpu,
            Precision::F32
        )
        .is_err(),
        "A weights into B must be a typed error"
    );
    std::fs::remove_dir_all(&dir).ok();
}
