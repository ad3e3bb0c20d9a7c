//! Variant B end to end: `redmotion predict` with the reference weights writes the submission
//! of the reference chain (future-motion + hptr MPA + SubWOMD, `../shared/fixtures/e2e-b/`),
//! and `redmotion eval` takes the same weights.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use metrics::submission::proto::{
    ChallengeScenarioPredictions, MotionChallengeSubmission, PredictionSetKind,
    SingleObjectPrediction,
};
use metrics::submission::womd_file::read_submission;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

/// Records 0-2 of the feature fixtures' synthetic scenes: the public scenes of `e2e-b`.
fn e2e_scenes(dir: &Path) -> Option<PathBuf> {
    let all = testdata::shared_file("fixtures/features/b/synthetic/synthetic_scenarios.tfrecord")?;
    let path = dir.join("e2e-b-scenes.tfrecord");
    let mut w = scene::tfrecord::RecordWriter::create(&path).unwrap();
    for r in scene::tfrecord::RecordReader::open(&all).unwrap().take(3) {
        w.write(&r.unwrap().data).unwrap();
    }
    w.finish().unwrap();
    Some(path)
}

fn singles(s: &ChallengeScenarioPredictions) -> &[SingleObjectPrediction] {
    match &s.prediction_set {
        Some(PredictionSetKind::SinglePredictions(p)) => &p.predictions,
        other => panic!(
            "{:?}: single predictions expected, got {other:?}",
            s.scenario_id
        ),
    }
}

/// Asserts the README's tolerances (section 6): same scenarios and objects in order, 6
/// trajectories of 16 points, world x/y within 2e-3 m and confidences within 1e-5, modes
/// matched as a set (ours are sorted by confidence, the reference's are in model order).
fn assert_matches_reference(
    ours: &MotionChallengeSubmission,
    reference: &MotionChallengeSubmission,
) {
    let ids = |s: &MotionChallengeSubmission| -> Vec<String> {
        s.scenario_predictions
            .iter()
            .map(|p| p.scenario_id.clone().unwrap_or_default())
            .collect()
    };
    assert_eq!(ids(ours), ids(reference), "scenarios");
    assert_eq!(ours.submission_type, Some(1), "MOTION_PREDICTION");
    let (mut worst_xy, mut worst_conf) = (0f32, 0f32);
    for (o, r) in ours
        .scenario_predictions
        .iter()
        .zip(&reference.scenario_predictions)
    {
        let sid = r.scenario_id.as_deref().unwrap_or_default();
        // The same objects in the reference's order (ascending packed slot, the SDC first).
        let objects = |s| -> Vec<i32> { singles(s).iter().map(|p| p.object_id.unwrap()).collect() };
        assert_eq!(objects(o), objects(r), "objects of {sid}");
        for rp in singles(r) {
            let oid = rp.object_id.unwrap();
            let op = singles(o)
                .iter()
                .find(|p| p.object_id == Some(oid))
                .unwrap();
            assert_eq!(op.trajectories.len(), 6, "{sid}/{oid}");
            assert_eq!(rp.trajectories.len(), 6);
            let mut used = [false; 6];
            for rt in &rp.trajectories {
                let rtr = rt.trajectory.as_ref().unwrap();
                // The unused mode of ours nearest to this reference mode (max point distance).
                let dist = |k: usize| -> f32 {
                    let t = op.trajectories[k].trajectory.as_ref().unwrap();
                    assert_eq!(t.center_x.len(), 16, "{sid}/{oid}: points");
                    assert_eq!(t.center_y.len(), 16, "{sid}/{oid}: points");
                    t.center_x
                        .iter()
                        .zip(&rtr.center_x)
                        .chain(t.center_y.iter().zip(&rtr.center_y))
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f32::max)
                };
                let k = (0..6)
                    .filter(|&k| !used[k])
                    .min_by(|&a, &b| dist(a).total_cmp(&dist(b)))
                    .unwrap();
                used[k] = true;
                let d = dist(k);
                let dc = (op.trajectories[k].confidence.unwrap() - rt.confidence.unwrap()).abs();
                assert!(d <= 2e-3, "{sid}/{oid}: world x/y differ by {d} m");
                assert!(dc <= 1e-5, "{sid}/{oid}: confidence differs by {dc}");
                worst_xy = worst_xy.max(d);
                worst_conf = worst_conf.max(dc);
            }
        }
    }
    println!("e2e-b: max |d xy| {worst_xy:.2e} m, max |d confidence| {worst_conf:.2e}");
}

fn predict(weights: &Path, data: &Path, out: &Path) -> String {
    let run = redmotion()
        .arg("predict")
        .arg("--checkpoint")
        .arg(weights)
        .args(["--model", "tra-dec-b", "--data"])
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(["--account", "me@example.invalid", "--affiliation", "tests"])
        .assert()
        .success();
    String::from_utf8(run.get_output().stdout.clone()).unwrap()
}

#[test]
fn predict_b_equals_the_reference_chain_submission() {
    let reference = testdata::require_shared!("fixtures/e2e-b/b-e2e-submission.binproto");
    let safetensors = testdata::require_shared!("fixtures/model/model-b.safetensors");
    let ckpt = testdata::require_shared!("fixtures/model/model-b.ckpt");
    let dir = testdata::temp_dir("e2e-b");
    let Some(data) = e2e_scenes(&dir) else {
        return;
    };
    let reference = read_submission(&reference).unwrap().submission;
    // Both forms of the reference weights: safetensors and the Lightning checkpoint.
    for (name, weights) in [("st", &safetensors), ("ckpt", &ckpt)] {
        let out = dir.join(format!("b-{name}.binproto"));
        let text = predict(weights, &data, &out);
        assert!(text.contains("validator: no errors"), "{text}");
        // Every target of these scenes is one of the network's 8: no fallback.
        assert!(!text.contains("fallback"), "{text}");
        let ours = read_submission(&out).unwrap().submission;
        assert_matches_reference(&ours, &reference);
        // The header states the network's size, as the proto now requires: 6 379 371 (B).
        let n = ours.num_model_parameters.as_deref().unwrap_or_default();
        assert!(metrics::validate::is_parameter_count(n), "{n:?}");
        assert!(n.ends_with('K') && n.len() >= 4, "{n:?}");
    }
}

/// The comparison above is not vacuous: a perturbed submission fails it.
#[test]
#[should_panic(expected = "world x/y differ")]
fn the_e2e_comparison_rejects_a_shifted_trajectory() {
    let reference = testdata::require_shared!("fixtures/e2e-b/b-e2e-submission.binproto");
    let reference = read_submission(&reference).unwrap().submission;
    let mut shifted = reference.clone();
    if let Some(PredictionSetKind::SinglePredictions(p)) =
        &mut shifted.scenario_predictions[1].prediction_set
    {
        let t = p.predictions[2].trajectories[3]
            .trajectory
            .as_mut()
            .unwrap();
        t.center_x[15] += 5e-3;
    }
    assert_matches_reference(&shifted, &reference);
}

#[test]
fn eval_b_reference_weights_and_av2_is_refused_clearly() {
    let weights = testdata::require_shared!("fixtures/model/model-b.safetensors");
    let av2 = testdata::require_shared!("data/av2");
    let dir = testdata::temp_dir("e2e-b-eval");
    let Some(data) = e2e_scenes(&dir) else {
        return;
    };
    let json = dir.join("eval.json");
    redmotion()
        .arg("eval")
        .arg("--checkpoint")
        .arg(&weights)
        .args(["--model", "tra-dec-b", "--baseline", "--data"])
        .arg(&data)
        .arg("--json")
        .arg(&json)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["scenes"], 3);
    assert_eq!(v["model_fallbacks"], 0);
    let min_ade = v["model"]["mean"]["min_ade"].as_f64().unwrap_or(f64::NAN);
    assert!(min_ade.is_finite() && min_ade > 0.0, "{v}");
    let run = redmotion()
        .arg("eval")
        .arg("--checkpoint")
        .arg(&weights)
        .args(["--model", "tra-dec-b", "--data"])
        .arg(&av2)
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("WOMD data only"), "{err}");
}
