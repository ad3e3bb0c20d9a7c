//! Parity with the official WOMD op: every case of `shared/fixtures/womd-metrics` (expected
//! values computed by `py_metrics_ops.motion_metrics`, soft mAP by the fixture's re-statement).
//! Positions are cast to float32 as the op does, so the tolerance is 1e-5 on every metric.
//! Per-object debug values (trajectory type, matches per mode, miss, overlap, minADE) are
//! compared too, so a failure names the object.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use metrics::ground_truth::GtScenario;
use metrics::submission::womd_file::{predictions_from_submission, read_submission};
use metrics::womd::measure_group;
use metrics::{MotionMetricsConfig, evaluate_womd};
use serde_json::Value;

const TOL: f64 = 1e-5;

fn load_case(case: &str) -> Option<(PathBuf, Value)> {
    let json = testdata::shared_file(&format!("fixtures/womd-metrics/{case}.json"))?;
    let dir = json.parent().unwrap().to_path_buf();
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    Some((dir, v))
}

fn scenario_files(dir: &Path, v: &Value) -> Vec<PathBuf> {
    v["scenario_files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| dir.join(p.as_str().unwrap()))
        .collect()
}

fn check_per_object(config: &MotionMetricsConfig, files: &[PathBuf], submission: &Path, v: &Value) {
    let mut gts: HashMap<String, GtScenario> = HashMap::new();
    for f in files {
        for s in scene::womd::read_scenarios(f).unwrap() {
            gts.insert(s.id.clone(), GtScenario::from_scene(&s));
        }
    }
    let loaded = read_submission(submission).unwrap();
    let mut measured = HashMap::new();
    for p in predictions_from_submission(&loaded.submission).unwrap() {
        for g in &p.groups {
            let m = measure_group(config, &gts[&p.scenario_id], g).unwrap();
            measured.insert((p.scenario_id.clone(), m.object_ids[0]), m);
        }
    }
    let debug = v["per_object_debug"].as_array().unwrap();
    assert_eq!(debug.len(), measured.len(), "number of predicted objects");
    for d in debug {
        let sid = d["scenario_id"].as_str().unwrap().to_string();
        let oid = d["object_id"].as_i64().unwrap() as i32;
        let m = &measured[&(sid.clone(), oid)];
        let what = format!("scenario {sid} object {oid}");
        // The debug records carry the mAP bucket (right U-turns already merged into right
        // turns) in both `trajectory_type` and `map_bucket`.
        let expected_bucket = d["map_bucket"].as_str();
        assert_eq!(
            m.trajectory_type.map(|t| t.map_bucket().name()),
            expected_bucket,
            "{what}: mAP bucket"
        );
        for sm in &m.steps {
            let e = &d["steps"][sm.measurement_step.to_string()];
            let matches: Vec<Option<bool>> = e["match_per_mode"]
                .as_array()
                .unwrap()
                .iter()
                .map(Value::as_bool)
                .collect();
            let at = format!("{what} step {}", sm.measurement_step);
            assert_eq!(sm.matches, matches, "{at}: matches per mode");
            assert_eq!(sm.miss, e["miss"].as_f64(), "{at}: miss");
            assert_eq!(
                sm.overlap,
                e["overlap"].as_f64() == Some(1.0),
                "{at}: overlap"
            );
            for (ours, key) in [(sm.min_ade, "min_ade"), (sm.min_fde, "min_fde")] {
                match (ours, e[key].as_f64()) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < TOL, "{at}: {key} {a} vs {b}"),
                    (a, b) => assert_eq!(a, b, "{at}: {key} presence"),
                }
            }
        }
    }
}

fn run_case(case: &str) {
    let Some((dir, v)) = load_case(case) else {
        return;
    };
    let files = scenario_files(&dir, &v);
    for f in &files {
        if !f.exists() {
            assert!(!testdata::in_ci(), "CI=true but {} is missing", f.display());
            eprintln!("notice: skipping {case}: {} missing", f.display());
            return;
        }
    }
    let submission = dir.join(v["submission_file"].as_str().unwrap());
    let config = MotionMetricsConfig::challenge();
    check_per_object(&config, &files, &submission, &v);

    let report = evaluate_womd(&files, &submission, &config).unwrap();
    let json = report.to_json();
    let mut max_err: f64 = 0.0;
    for name in v["breakdown_names"].as_array().unwrap() {
        let name = name.as_str().unwrap();
        for key in [
            "min_ade",
            "min_fde",
            "miss_rate",
            "overlap_rate",
            "map",
            "soft_map",
        ] {
            let expected = v["breakdowns"][name][key].as_f64().unwrap();
            let ours = json["breakdowns"][name][key].as_f64().unwrap();
            max_err = max_err.max((expected - ours).abs());
            assert!(
                (expected - ours).abs() < TOL,
                "{case} {name} {key}: ours {ours}, official {expected}"
            );
        }
    }
    for key in [
        "min_ade",
        "min_fde",
        "miss_rate",
        "overlap_rate",
        "map",
        "soft_map",
    ] {
        let expected = v["mean"][key].as_f64().unwrap();
        let ours = json["mean"][key].as_f64().unwrap();
        assert!(
            (expected - ours).abs() < TOL,
            "{case} mean {key}: ours {ours}, official {expected}"
        );
    }
    assert_eq!(
        json["mean"]["n_breakdowns_averaged"].as_u64(),
        v["mean"]["n_breakdowns_averaged"].as_u64()
    );
    assert_eq!(
        report.counts.predicted_objects as u64,
        v["counts"]["predicted_objects"].as_u64().unwrap()
    );
    assert_eq!(
        report.counts.scenarios as u64,
        v["counts"]["scenarios"].as_u64().unwrap()
    );
    println!("{case}: max |ours - official| = {max_err:.3e}");
}

macro_rules! parity {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                run_case(stringify!($name));
            }
        )*
    };
}

parity!(
    real_cv,
    real_cv_637f_only,
    real_duplicated_modes,
    real_fewer_modes_k3,
    real_gt_noise_large,
    real_gt_noise_small,
    real_more_modes_k8,
    real_scores_equal,
    real_scores_zero,
    synth_all_cv,
    synth_all_lateral_thresholds,
    synth_all_longitudinal_thresholds,
    synth_all_mixture,
    synth_b_noise_large,
    synth_single_overlap_cv,
    synth_single_parking_cv,
);

/// Every case file in the fixture folder has a test above.
#[test]
fn every_fixture_case_is_covered() {
    let Some(readme) = testdata::shared_file("fixtures/womd-metrics/README.md") else {
        return;
    };
    let covered = [
        "real_cv",
        "real_cv_637f_only",
        "real_duplicated_modes",
        "real_fewer_modes_k3",
        "real_gt_noise_large",
        "real_gt_noise_small",
        "real_more_modes_k8",
        "real_scores_equal",
        "real_scores_zero",
        "synth_all_cv",
        "synth_all_lateral_thresholds",
        "synth_all_longitudinal_thresholds",
        "synth_all_mixture",
        "synth_b_noise_large",
        "synth_single_overlap_cv",
        "synth_single_parking_cv",
    ];
    let cases = testdata::fixture_cases(readme.parent().unwrap(), &["synthetic_scenarios"]);
    for c in &cases {
        assert!(
            covered.contains(&c.as_str()),
            "fixture case {c} has no parity test"
        );
    }
    assert_eq!(cases.len(), covered.len());
}

/// The fixture's `config_challenge.textproto` parses to the built-in challenge config.
#[test]
fn challenge_textproto_matches_builtin_config() {
    let p = testdata::require_shared!("fixtures/womd-metrics/config_challenge.textproto");
    let text = std::fs::read_to_string(p).unwrap();
    assert_eq!(
        MotionMetricsConfig::from_textproto(&text).unwrap(),
        MotionMetricsConfig::challenge()
    );
}
