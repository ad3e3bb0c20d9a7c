//! The main job end to end at a tiny size: `redmotion demo`, then `eval` and `predict` on the
//! run it leaves behind.

use assert_cmd::Command;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

/// The same metrics up to float summation order: every mean metric within 1e-9 and the same
/// counts.
fn close(a: &serde_json::Value, b: &serde_json::Value) {
    for key in [
        "min_ade",
        "min_fde",
        "miss_rate",
        "overlap_rate",
        "map",
        "soft_map",
    ] {
        let (x, y) = (
            a["mean"][key].as_f64().unwrap(),
            b["mean"][key].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-9, "{key}: {x} vs {y}");
    }
    assert_eq!(a["counts"], b["counts"]);
}

/// A tiny demo into `out`; returns its stdout.
fn tiny_demo(out: &std::path::Path) -> String {
    let run = redmotion()
        .args(["demo", "--out"])
        .arg(out)
        .args([
            "--steps",
            "4",
            "--train-scenes",
            "6",
            "--val-scenes",
            "2",
            "--heldout-scenes",
            "3",
            "--render",
            "1",
            "--set",
            "validation.every_steps=2",
            "--set",
            "checkpoint.every_steps=2",
        ])
        .assert()
        .success();
    String::from_utf8(run.get_output().stdout.clone()).unwrap()
}

/// A report without what may differ between two runs of the same arguments: its timing and
/// the output folder's name.
fn reproducible_part(out: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("report.json")).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&text.replace(out.to_str().unwrap(), "OUT")).unwrap();
    v.as_object_mut().unwrap().remove("timing");
    v
}

#[test]
fn demo_then_eval_then_predict() {
    let out = testdata::temp_dir("cli-demo");
    let text = tiny_demo(&out);
    assert!(
        text.contains("K = 6 minADE ratio model / kinematic baseline"),
        "{text}"
    );
    assert!(text.contains("kinematic, 6 modes"), "{text}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let value = |who: &str, key: &str| report[who][key].as_f64().unwrap();
    for who in ["model", "constant_velocity", "multimodal_baseline"] {
        for key in [
            "min_ade",
            "min_fde",
            "miss_rate",
            "map",
            "soft_map",
            "top1_min_ade",
            "top1_min_fde",
        ] {
            assert!(value(who, key).is_finite(), "{who}.{key}: {report}");
        }
    }
    let (model, kinematic) = (
        value("model", "min_ade"),
        value("multimodal_baseline", "min_ade"),
    );
    let ratio = report["min_ade_ratio_to_multimodal"].as_f64().unwrap();
    assert!(model > 0.0 && kinematic > 0.0, "{report}");
    assert!((ratio - model / kinematic).abs() < 1e-12);
    let top1_below = value("model", "top1_min_ade") < value("constant_velocity", "min_ade");
    assert_eq!(
        report["top1_min_ade_below_constant_velocity"].as_bool(),
        Some(top1_below)
    );
    assert_eq!(
        report["learned"].as_bool().unwrap(),
        ratio <= 0.7 && top1_below
    );
    // One mode: K = 1 is K = 6. The kinematic baseline's most confident mode is constant
    // velocity, and its six modes can only do better than that one.
    let cv = value("constant_velocity", "min_ade");
    assert_eq!(value("constant_velocity", "top1_min_ade"), cv);
    assert!((value("multimodal_baseline", "top1_min_ade") - cv).abs() < 1e-9);
    assert!(kinematic < cv, "{report}");
    assert_eq!(
        report["multimodal_baseline"]["metrics"]["counts"]["max_trajectories_per_object"],
        6
    );
    assert_eq!(report["synthetic_world"]["heldout_scenes"], 3);
    assert_eq!(report["training"]["steps"], 4);
    assert_eq!(report["training"]["reproducible"], true);

    // The same arguments give the same report (a step budget, seeded everything).
    let again = testdata::temp_dir("cli-demo-again");
    tiny_demo(&again);
    assert_eq!(reproducible_part(&out), reproducible_part(&again));
    let pictures = report["renders"].as_array().unwrap();
    assert_eq!(pictures.len(), 1);
    let png = std::fs::read(pictures[0].as_str().unwrap()).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    for split in ["train", "val", "heldout"] {
        assert!(out.join(format!("data/{split}/{split}.tfrecord")).is_file());
    }

    // `eval` on the held-out split reproduces the demo's numbers.
    let eval = redmotion()
        .args(["eval", "--baseline", "--checkpoint"])
        .arg(out.join("run"))
        .arg("--data")
        .arg(out.join("data/heldout"))
        .arg("--json")
        .arg(out.join("eval.json"))
        .assert()
        .success();
    let table = String::from_utf8(eval.get_output().stdout.clone()).unwrap();
    assert!(table.contains("constant-velocity baseline"), "{table}");
    let ej: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    assert_eq!(ej["scenes"], 3);
    close(&ej["model"], &report["model"]["metrics"]);
    close(
        &ej["constant_velocity"],
        &report["constant_velocity"]["metrics"],
    );

    // `eval --precision bf16|f16`: the same network in reduced precision gives nearly the same
    // metrics. Measured (2026-12-14, this test): minADE relative difference 1.1e-4 (bf16) and
    // 3.2e-5 (f16); the bounds leave ~60-90x room for other CPUs' kernels.
    for (precision, tol) in [("bf16", 1e-2), ("f16", 2e-3)] {
        let json = out.join(format!("eval-{precision}.json"));
        redmotion()
            .args(["eval", "--precision", precision, "--checkpoint"])
            .arg(out.join("run"))
            .arg("--data")
            .arg(out.join("data/heldout"))
            .arg("--json")
            .arg(&json)
            .assert()
            .success();
        let low: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(low["model"]["counts"], ej["model"]["counts"]);
        let (x, y) = (
            low["model"]["mean"]["min_ade"].as_f64().unwrap(),
            ej["model"]["mean"]["min_ade"].as_f64().unwrap(),
        );
        assert!(
            (x - y).abs() <= tol * y,
            "{precision} minADE {x} vs f32 {y}"
        );
        assert_ne!(x, y, "{precision} gave the exact f32 minADE: not in effect");
    }

    // `predict` writes a submission that the validator and `evaluate` accept.
    let sub = out.join("sub.binproto");
    let pred = redmotion()
        .args(["predict", "--checkpoint"])
        .arg(out.join("run"))
        .arg("--data")
        .arg(out.join("data/heldout"))
        .arg("--out")
        .arg(&sub)
        .args([
            "--account",
            "demo@example.invalid",
            "--affiliation",
            "redmotion tests",
        ])
        .assert()
        .success();
    let text = String::from_utf8(pred.get_output().stdout.clone()).unwrap();
    assert!(text.contains("validator: no errors"), "{text}");
    redmotion()
        .args(["validate-submission", "--scenarios"])
        .arg(out.join("data/heldout"))
        .arg("--")
        .arg(&sub)
        .assert()
        .success();
    let ev = redmotion()
        .args(["evaluate", "--json"])
        .arg(out.join("sub.json"))
        .arg("--scenarios")
        .arg(out.join("data/heldout"))
        .arg("--submission")
        .arg(&sub)
        .assert()
        .success();
    assert!(ev.get_output().status.success());
    let sj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sub.json")).unwrap()).unwrap();
    // The file round trip keeps the metrics (up to summation order).
    close(&sj, &report["model"]["metrics"]);

    // Missing header fields are refused before any work.
    redmotion()
        .args(["predict", "--checkpoint"])
        .arg(out.join("run"))
        .arg("--data")
        .arg(out.join("data/heldout"))
        .arg("--out")
        .arg(out.join("x.binproto"))
        .assert()
        .failure();

    // AV2: `synth --format av2` (20 scenes) + `predict` + `evaluate --format av2` on our own
    // data. Every focal track is observed at all 110 steps, as AV2 guarantees (the metrics
    // need its whole future), and the scenes carry a city, a map id and UUID-form ids.
    let av2 = out.join("av2");
    redmotion()
        .args([
            "synth",
            "--format",
            "av2",
            "--scenarios",
            "20",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&av2)
        .assert()
        .success();
    let mut n = 0;
    for dir in std::fs::read_dir(&av2).unwrap() {
        let dir = dir.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let s = av2::read_scenario_dir(&dir).unwrap();
        let info = s.av2.as_ref().expect("AV2 facts");
        assert!(
            synth::av2_facts::AV2_CITIES.contains(&info.city.as_str()),
            "{}",
            info.city
        );
        assert!(info.map_id > 0);
        let parts: Vec<usize> = s.id.split('-').map(str::len).collect();
        assert_eq!(parts, [8, 4, 4, 4, 12], "UUID form: {}", s.id);
        let focal = s
            .tracks
            .iter()
            .find(|t| {
                t.av2
                    .as_ref()
                    .is_some_and(|a| a.track_id == info.focal_track_id)
            })
            .expect("the focal track");
        assert_eq!(focal.states.len(), 110);
        assert!(
            focal.states.iter().all(|st| st.valid),
            "{}: focal gaps",
            s.id
        );
        n += 1;
    }
    assert_eq!(n, 20);
    let parquet = out.join("av2-sub.parquet");
    redmotion()
        .args(["predict", "--checkpoint"])
        .arg(out.join("run"))
        .arg("--data")
        .arg(&av2)
        .arg("--out")
        .arg(&parquet)
        .assert()
        .success();
    let ev = redmotion()
        .args(["evaluate", "--format", "av2", "--scenarios"])
        .arg(&av2)
        .arg("--submission")
        .arg(&parquet)
        .assert()
        .success();
    let table = String::from_utf8(ev.get_output().stdout.clone()).unwrap();
    assert!(table.contains("20 scenarios"), "{table}");
}
