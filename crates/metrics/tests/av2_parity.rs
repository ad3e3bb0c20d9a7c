//! Parity with the official AV2 per-mode functions and the fixture aggregation: every case of
//! `shared/fixtures/av2-metrics`, tolerance 1e-9 (all float64).

use std::path::PathBuf;

use metrics::evaluate_av2;
use serde_json::Value;

const TOL: f64 = 1e-9;

fn run_case(case: &str) {
    let Some(json) = testdata::shared_file(&format!("fixtures/av2-metrics/{case}.json")) else {
        return;
    };
    let dir = json.parent().unwrap().to_path_buf();
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let dirs: Vec<PathBuf> = v["scenario_dirs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| dir.join(p.as_str().unwrap()))
        .collect();
    for d in &dirs {
        if !d.exists() {
            assert!(!testdata::in_ci(), "CI=true but {} is missing", d.display());
            eprintln!("notice: skipping {case}: {} missing", d.display());
            return;
        }
    }
    let submission = dir.join(v["submission_file"].as_str().unwrap());
    let report = evaluate_av2(&dirs, &submission).unwrap();
    assert_eq!(
        report.per_scenario.len() as u64,
        v["num_scenarios"].as_u64().unwrap()
    );
    let mut max_err: f64 = 0.0;
    for (key, expected) in v["mean"].as_object().unwrap() {
        let expected = expected.as_f64().unwrap();
        let ours = report.mean[key];
        max_err = max_err.max((ours - expected).abs());
        assert!(
            (ours - expected).abs() < TOL,
            "{case} mean {key}: ours {ours}, av2 {expected}"
        );
    }
    for e in v["per_scenario"].as_array().unwrap() {
        let sid = e["scenario_id"].as_str().unwrap();
        let s = report
            .per_scenario
            .iter()
            .find(|s| s.scenario_id == sid)
            .unwrap_or_else(|| panic!("{case}: scenario {sid} not evaluated"));
        assert_eq!(s.focal_track_id, e["focal_track_id"].as_str().unwrap());
        for (ours, key) in [
            (&s.ade_per_mode, "ade_per_row"),
            (&s.fde_per_mode, "fde_per_row"),
        ] {
            let exp: Vec<f64> = e[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(ours.len(), exp.len(), "{case} {sid} {key} length");
            for (a, b) in ours.iter().zip(&exp) {
                assert!((a - b).abs() < TOL, "{case} {sid} {key}: {a} vs {b}");
            }
        }
        for t in &s.per_k {
            assert_eq!(
                t.best_row as u64,
                e[format!("best_mode_{}", t.k)].as_u64().unwrap()
            );
            let rows: Vec<usize> = e[format!("topk_rows_{}", t.k)]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as usize)
                .collect();
            assert_eq!(t.top_rows, rows, "{case} {sid} top-{} rows", t.k);
        }
        for (key, ours) in s.named_values() {
            let expected = e[&key].as_f64().unwrap();
            assert!(
                (ours - expected).abs() < TOL,
                "{case} {sid} {key}: ours {ours}, av2 {expected}"
            );
        }
    }
    println!("{case}: max |ours - av2| = {max_err:.3e}");
}

macro_rules! parity {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                run_case(stringify!($name));
            }
        )*
        /// The cases that have a test above.
        const COVERED: &[&str] = &[$(stringify!($name)),*];
    };
}

parity!(
    av2_all_noise_small,
    av2_real_cv,
    av2_real_duplicates,
    av2_real_equal_prob,
    av2_real_noise_large,
    av2_real_noise_small,
    av2_real_onehot_prob,
    av2_synth_all_cv,
    av2_synth_all_lateral,
    av2_synth_all_mixture,
);

/// Every case of the fixture folder (a `<case>.json` with its `<case>.parquet`) has a test
/// above, and every test has its case files: a case added to the fixtures cannot go untested.
#[test]
fn every_fixture_case_is_covered() {
    let Some(readme) = testdata::shared_file("fixtures/av2-metrics/README.md") else {
        return;
    };
    let dir = readme.parent().unwrap();
    let cases = testdata::fixture_cases(dir, &["synthetic_scenarios"]);
    for c in &cases {
        assert!(
            COVERED.contains(&c.as_str()),
            "fixture case {c} has no parity test"
        );
        assert!(dir.join(format!("{c}.parquet")).exists(), "{c}: no parquet");
    }
    let mut covered = COVERED.to_vec();
    covered.sort();
    assert_eq!(cases, covered, "tests without a fixture case");
}
