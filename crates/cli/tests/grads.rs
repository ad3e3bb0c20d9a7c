//! `redmotion infer --grads`: one training step of the reference weights, written under the
//! fixture names, equals the reference's `a-grads` / `b-grads` (fixture README 6.4 / 7.4).

use assert_cmd::Command;
use model::TensorMap;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

fn rel(got: f32, want: f32) -> f32 {
    (got - want).abs() / want.abs().max(1e-30)
}

fn rel_l2(got: &[f32], want: &[f32]) -> f32 {
    assert_eq!(got.len(), want.len());
    let num: f64 = got
        .iter()
        .zip(want)
        .map(|(g, w)| ((g - w) as f64).powi(2))
        .sum();
    let den: f64 = want.iter().map(|w| (*w as f64).powi(2)).sum();
    (num.sqrt() / den.sqrt().max(1e-30)) as f32
}

/// Runs `infer --grads` and compares every fixture entry: losses relative 1e-5, gradient norms
/// relative 1e-4 (`zero_grad(key)`: absolute 1e-5, the mathematically zero ones), full
/// gradients relative L2 1e-3; every parameter the fixture has a norm of, and no other, must
/// have a gradient.
fn check(variant: &str, weights: &str, inputs: &str, fixture: &str, zero_grad: fn(&str) -> bool) {
    let weights = testdata::require_shared!(weights);
    let inputs = testdata::require_shared!(inputs);
    let fixture = testdata::require_shared!(fixture);
    let dir = testdata::temp_dir(&format!("infer-grads-{variant}"));
    let (out, grads) = (dir.join("out.safetensors"), dir.join("grads.safetensors"));
    let run = redmotion()
        .args(["infer", "--variant", variant, "--weights"])
        .arg(&weights)
        .arg("--inputs")
        .arg(&inputs)
        .arg("--out")
        .arg(&out)
        .arg("--grads")
        .arg(&grads)
        .assert()
        .success();
    let text = String::from_utf8(run.get_output().stdout.clone()).unwrap();
    assert!(text.contains("gradients of"), "{text}");
    let got = TensorMap::read_safetensors(&grads).unwrap();
    let want = TensorMap::read_safetensors(&fixture).unwrap();
    let (mut losses, mut norms, mut full) = (0, 0, 0);
    for (key, w) in &want.tensors {
        let g = || {
            got.get(key)
                .unwrap_or_else(|| panic!("{variant}: {key} not written"))
                .to_f32()
        };
        if key.starts_with("loss.") && !key.starts_with("loss.per_agent.") {
            losses += 1;
            let (g, w) = (g()[0], w.to_f32()[0]);
            assert!(rel(g, w) <= 1e-5, "{variant} {key}: {g} vs {w}");
        } else if let Some(param) = key.strip_prefix("gradnorm.") {
            norms += 1;
            let (g, w) = (g()[0], w.to_f32()[0]);
            if zero_grad(param) {
                assert!((g - w).abs() <= 1e-5, "{variant} {key}: {g} vs {w}");
            } else {
                assert!(rel(g, w) <= 1e-4, "{variant} {key}: {g} vs {w}");
            }
        } else if key.starts_with("grad.") {
            full += 1;
            let e = rel_l2(&g(), &w.to_f32());
            assert!(e <= 1e-3, "{variant} {key}: relative L2 error {e}");
        }
    }
    if let Some(w) = want.get("loss.per_agent.winner") {
        assert_eq!(
            got.get("loss.per_agent.winner").unwrap().to_i64(),
            w.to_i64(),
            "{variant}: hard1 winners"
        );
    }
    let written_norms = got
        .tensors
        .keys()
        .filter(|k| k.starts_with("gradnorm."))
        .count();
    assert_eq!(
        written_norms, norms,
        "{variant}: parameters with a gradient"
    );
    println!("{variant}: {losses} losses, {norms} norms, {full} full gradients match");
    assert!(losses >= 1 && full >= 6);
}

#[test]
fn infer_grads_a_equals_a_grads() {
    check(
        "a",
        "fixtures/model/model-a.safetensors",
        "fixtures/model/a-inputs.safetensors",
        "fixtures/model/a-grads.safetensors",
        |p| p.contains("to_k.bias"),
    );
}

#[test]
fn infer_grads_b_equals_b_grads() {
    check(
        "b",
        "fixtures/model/model-b.safetensors",
        "fixtures/model/b-inputs.safetensors",
        "fixtures/model/b-grads.safetensors",
        |p| p == "decoder._decoders.0.mlp_head.mlp_conf._decoders.0.fc_layers.4.bias",
    );
}

#[test]
fn infer_grads_without_ground_truth_says_what_is_missing() {
    let weights = testdata::require_shared!("fixtures/model/model-b.safetensors");
    let inputs = testdata::require_shared!("fixtures/model/b-inputs.safetensors");
    let dir = testdata::temp_dir("infer-grads-no-gt");
    let mut map = TensorMap::read_safetensors(&inputs).unwrap();
    map.tensors.retain(|k, _| !k.starts_with("gt_"));
    let stripped = dir.join("no-gt.safetensors");
    map.write_safetensors(&stripped).unwrap();
    let run = redmotion()
        .args(["infer", "--variant", "b", "--weights"])
        .arg(&weights)
        .arg("--inputs")
        .arg(&stripped)
        .arg("--out")
        .arg(dir.join("out.safetensors"))
        .arg("--grads")
        .arg(dir.join("g.safetensors"))
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("gt_pos"), "{err}");
}
