//! End-to-end tests of the `redmotion` binary.

use assert_cmd::Command;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

/// Standard output of `redmotion ARGS`, which must succeed.
fn stdout_of(args: &[&str]) -> String {
    let out = redmotion().args(args).assert().success();
    String::from_utf8(out.get_output().stdout.clone()).unwrap()
}

/// Standard error of `redmotion ARGS`, which must fail.
fn stderr_of_failure(args: &[&str]) -> String {
    let out = redmotion().args(args).assert().failure();
    String::from_utf8_lossy(&out.get_output().stderr).into_owned()
}

#[test]
fn version_and_help() {
    let out = redmotion().arg("--version").assert().success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(text.starts_with("redmotion "), "{text}");
    let out = redmotion().args(["inspect", "--help"]).assert().success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(
        text.contains("--skip-corrupt") && text.contains("--json"),
        "{text}"
    );
}

#[test]
fn inspect_real_files_as_json() {
    let womd = testdata::require_shared!("data/womd");
    let av2 = testdata::require_shared!("data/av2");
    let out = redmotion()
        .args(["inspect", "--json"])
        .arg(&womd)
        .arg(&av2)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let files = v["files"].as_array().unwrap();
    assert_eq!(files.len(), 4);
    let by_format = |f: &str| files.iter().filter(|x| x["format"] == f).count();
    assert_eq!(by_format("womd-scenario"), 2);
    assert_eq!(by_format("womd-tf-example"), 1);
    assert_eq!(by_format("av2"), 1);
    assert_eq!(v["total"]["scenarios"], 4);
    // 83 + 257 + 128 + 58 tracks.
    assert_eq!(v["total"]["tracks"], 526);
    let scen = files
        .iter()
        .find(|f| f["scenario_ids"][0] == "637f20cafde22ff8")
        .unwrap();
    assert_eq!(scen["map_features"], 301);
    assert_eq!(scen["tracks_to_predict"], 3);
}

#[test]
fn corrupt_input_fails_with_location_and_skip_corrupt_recovers() {
    let src = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let dir = testdata::temp_dir("cli-corrupt");
    // Two copies of the record, the second with a flipped payload byte: a data CRC error.
    let one = std::fs::read(&src).unwrap();
    let mut bytes = one.clone();
    bytes.extend_from_slice(&one);
    let at = one.len() + 100;
    bytes[at] ^= 0xff;
    let bad = dir.join("bad.tfrecord");
    std::fs::write(&bad, &bytes).unwrap();
    let out = redmotion().arg("inspect").arg(&bad).assert().failure();
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(
        err.contains("bad.tfrecord")
            && err.contains("record 1")
            && err.contains(&format!("byte {}", one.len())),
        "{err}"
    );

    // A well-framed record that is not a Scenario is skipped and counted with --skip-corrupt.
    let mut mixed = one.clone();
    mixed.extend(scene::tfrecord::encode_records([&[0x0fu8, 0xff][..]]));
    let path = dir.join("mixed.tfrecord");
    std::fs::write(&path, &mixed).unwrap();
    redmotion().arg("inspect").arg(&path).assert().failure();
    let out = redmotion()
        .args(["inspect", "--json", "--skip-corrupt"])
        .arg(&path)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert_eq!(v["skipped_corrupt"], 1);
    assert_eq!(v["total"]["scenarios"], 1);
}

/// A record whose frame and CRCs are intact but whose protobuf is damaged: one message that
/// names the file, the record, where the record starts, the proto field path and the byte of
/// the fault; the same from `evaluate`'s ground-truth reader.
#[test]
fn a_damaged_scenario_is_reported_by_field_path_and_fault_byte() {
    let dir = testdata::temp_dir("cli-fault");
    let world = synth::SynthConfig::default();
    let scenes: Vec<_> = (0..2)
        .map(|i| synth::generate_scenario(&world, 3, i).unwrap())
        .collect();
    let mut payloads: Vec<Vec<u8>> = scenes.iter().map(scene::womd::encode_scenario).collect();
    // The first track's first state's `center_x` key (field 2, wire type 1 = 0x11) in record
    // 1: wire type 6 instead.
    let tracks_at = payloads[1].iter().position(|&b| b == 0x12).unwrap();
    let at = tracks_at
        + payloads[1][tracks_at..]
            .iter()
            .position(|&b| b == 0x11)
            .unwrap();
    payloads[1][at] = 0x16;
    let bytes = scene::tfrecord::encode_records(payloads.iter().map(Vec::as_slice));
    let path = dir.join("damaged.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let record_start = 16 + payloads[0].len();
    let fault_byte = record_start + 12 + at;

    let err = stderr_of_failure(&["inspect", path.to_str().unwrap()]);
    assert_eq!(err.lines().count(), 1, "one message: {err}");
    for part in [
        "damaged.tfrecord".to_string(),
        format!("record 1 (starts at byte {record_start})"),
        "field tracks[0].states[0].center_x".to_string(),
        format!("at byte {fault_byte}"),
        "wire type 6".to_string(),
    ] {
        assert!(err.contains(&part), "{part:?} not in: {err}");
    }
    assert!(
        !err.contains("ObjectState.") && !err.contains("Track.states"),
        "{err}"
    );
}

#[test]
fn skip_corrupt_skips_a_record_whose_data_crc_is_wrong() {
    // Two synthetic scenarios, the second with a flipped payload byte: its frame (length and
    // length CRC) is intact, only its data CRC fails, so it is one bad record, not a broken file.
    let dir = testdata::temp_dir("cli-data-crc");
    let world = synth::SynthConfig::default();
    let mut bytes = Vec::new();
    for i in 0..2 {
        let path = dir.join(format!("s{i}.tfrecord"));
        let s = synth::generate_scenario(&world, 5, i).unwrap();
        scene::womd::write_scenarios(&path, &[s]).unwrap();
        bytes.push(std::fs::read(&path).unwrap());
    }
    let first = bytes[0].len();
    let mut both = bytes.concat();
    both[first + 12 + 40] ^= 0xff;
    let path = dir.join("one-bad-crc.tfrecord");
    std::fs::write(&path, &both).unwrap();

    let err = stderr_of_failure(&["inspect", path.to_str().unwrap()]);
    assert!(err.contains("record 1") && err.contains("CRC"), "{err}");
    let out = stdout_of(&[
        "inspect",
        "--json",
        "--skip-corrupt",
        path.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["skipped_corrupt"], 1, "{v}");
    assert_eq!(v["total"]["scenarios"], 1, "{v}");
}

#[test]
fn evaluate_refuses_a_nan_coordinate_unless_allow_invalid() {
    use predict::Predictor;
    let dir = testdata::temp_dir("cli-eval-nan");
    let world = synth::SynthConfig::default();
    let scenes: Vec<_> = (0..2)
        .map(|i| synth::generate_scenario(&world, 11, i).unwrap())
        .collect();
    let gt = dir.join("gt.tfrecord");
    scene::womd::write_scenarios(&gt, &scenes).unwrap();
    // A constant-velocity submission with every required header field, then one NaN.
    let targets: Vec<_> = scenes
        .iter()
        .map(|s| predict::targets::targets_checked(s).unwrap())
        .collect();
    let config = metrics::MotionMetricsConfig::challenge();
    let forecasts = predict::ConstantVelocity::default()
        .predict(&scenes, &targets)
        .unwrap();
    let preds: Vec<_> = forecasts
        .iter()
        .map(|f| f.to_womd(&config).unwrap())
        .collect();
    let header = metrics::submission::womd_file::SubmissionHeader {
        account_name: "me@example.org".into(),
        unique_method_name: "cv".into(),
        authors: vec!["A. Author".into()],
        affiliation: "Nowhere".into(),
        description: "constant velocity".into(),
        method_link: "https://example.invalid".into(),
        num_model_parameters: "0".into(),
        ..Default::default()
    };
    let good = metrics::submission::womd_file::build_submission(&header, &preds);
    let good_path = dir.join("good.binproto");
    metrics::submission::womd_file::write_binproto(&good_path, &good).unwrap();
    let mut bad = good.clone();
    let first = &mut bad.scenario_predictions[0];
    let Some(metrics::submission::proto::PredictionSetKind::SinglePredictions(singles)) =
        first.prediction_set.as_mut()
    else {
        panic!("a motion submission holds single predictions");
    };
    let traj = singles.predictions[0].trajectories[0]
        .trajectory
        .as_mut()
        .unwrap();
    traj.center_x[3] = f32::NAN;
    let bad_path = dir.join("nan.binproto");
    metrics::submission::womd_file::write_binproto(&bad_path, &bad).unwrap();

    let args = |sub: &std::path::Path| {
        vec![
            "evaluate".to_string(),
            "--scenarios".into(),
            gt.display().to_string(),
            "--submission".into(),
            sub.display().to_string(),
        ]
    };
    let ok: Vec<String> = args(&good_path);
    redmotion().args(&ok).assert().success();
    let err = stderr_of_failure(
        &args(&bad_path)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        err.contains("point 3: center_x is not finite") && err.contains("--allow-invalid"),
        "{err}"
    );
    let mut allow = args(&bad_path);
    allow.push("--allow-invalid".into());
    let out = redmotion().args(&allow).assert().success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(stderr.contains("scored anyway"), "{stderr}");
}

#[test]
fn missing_input_is_an_error() {
    let out = redmotion()
        .args(["inspect", "/nonexistent/shards-*"])
        .assert()
        .failure();
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(err.contains("no input files match"), "{err}");
}

#[test]
fn synth_then_inspect() {
    let dir = testdata::temp_dir("cli-synth");
    let out = dir.join("world");
    redmotion()
        .args([
            "synth",
            "--scenarios",
            "3",
            "--seed",
            "7",
            "--shard-size",
            "2",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let shards = scene::inputs::expand(&[&out]).unwrap();
    assert_eq!(shards.len(), 2, "3 scenarios in shards of 2");
    let run = redmotion()
        .args(["inspect", "--json"])
        .arg(&out)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert_eq!(v["total"]["scenarios"], 3);
    assert!(v["total"]["tracks_to_predict"].as_u64().unwrap() >= 3);
}

#[test]
fn evaluate_writes_the_fixture_schema() {
    let gt_a = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let gt_b = testdata::require_shared!("data/womd/womd_scenario_input.tfrecord");
    let sub = testdata::require_shared!("fixtures/womd-metrics/real_cv.binproto");
    let expected = testdata::require_shared!("fixtures/womd-metrics/real_cv.json");
    let dir = testdata::temp_dir("cli-eval");
    let json = dir.join("metrics.json");
    let run = redmotion()
        .args(["evaluate", "--scenarios"])
        .arg(&gt_a)
        .arg(&gt_b)
        .arg("--submission")
        .arg(&sub)
        .arg("--json")
        .arg(&json)
        .assert()
        .success();
    let table = String::from_utf8(run.get_output().stdout.clone()).unwrap();
    assert!(
        table.contains("VEHICLE_5") || table.contains("mean"),
        "{table}"
    );
    let ours: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let official: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&expected).unwrap()).unwrap();
    for key in [
        "min_ade",
        "min_fde",
        "miss_rate",
        "overlap_rate",
        "map",
        "soft_map",
    ] {
        let a = ours["mean"][key].as_f64().unwrap();
        let b = official["mean"][key].as_f64().unwrap();
        assert!((a - b).abs() < 1e-5, "mean.{key}: ours {a}, official {b}");
    }
}

#[test]
fn validate_submission_exit_codes() {
    let gt_a = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let gt_b = testdata::require_shared!("data/womd/womd_scenario_input.tfrecord");
    let sub = testdata::require_shared!("fixtures/womd-metrics/real_cv.binproto");
    // Valid (warnings at most) against both scenarios.
    redmotion()
        .args(["validate-submission", "--scenarios"])
        .arg(&gt_a)
        .arg(&gt_b)
        .arg("--")
        .arg(&sub)
        .assert()
        .success();
    // Against one scenario only, the other scenario's entry is unknown: an error, exit 1.
    let run = redmotion()
        .args(["validate-submission", "--scenarios"])
        .arg(&gt_a)
        .arg("--")
        .arg(&sub)
        .assert()
        .failure();
    let out = String::from_utf8(run.get_output().stdout.clone()).unwrap();
    assert!(out.contains("ee519cf571686d19"), "{out}");
}

#[test]
fn infer_b_from_the_lightning_checkpoint_matches_the_reference() {
    let weights = testdata::require_shared!("fixtures/model/model-b.ckpt");
    let inputs = testdata::require_shared!("fixtures/model/b-inputs.safetensors");
    let reference = testdata::require_shared!("fixtures/model/b-outputs.safetensors");
    let dir = testdata::temp_dir("cli-infer");
    let out = dir.join("b.safetensors");
    redmotion()
        .args(["infer", "--variant", "b", "--weights"])
        .arg(&weights)
        .arg("--inputs")
        .arg(&inputs)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let ours = model::store::TensorMap::read_safetensors(&out).unwrap();
    let theirs = model::store::TensorMap::read_safetensors(&reference).unwrap();
    let a = ours.get("pred").expect("pred written").to_f32();
    let b = theirs.get("pred").expect("reference pred").to_f32();
    assert_eq!(a.len(), b.len());
    // The model crate's parity tolerance (fixture README): 1e-4 + 1e-4 |x|.
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs() - 1e-4 * y.abs())
        .fold(0f32, f32::max);
    assert!(worst <= 1e-4, "pred differs by {worst}");
    assert_eq!(
        ours.get("valid").unwrap().to_bool(),
        theirs.get("valid").unwrap().to_bool()
    );
}

#[test]
fn features_b_on_the_synthetic_world_then_infer_b() {
    let dir = testdata::temp_dir("cli-features-b");
    let world = dir.join("world");
    redmotion()
        .args(["synth", "--scenarios", "2", "--seed", "3", "--out"])
        .arg(&world)
        .assert()
        .success();
    let out = dir.join("feat");
    redmotion()
        .args(["features", "--variant", "b"])
        .arg(&world)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let mut inputs: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".inputs.safetensors"))
        .collect();
    inputs.sort();
    assert_eq!(inputs.len(), 2, "one inputs file per scene");
    for p in &inputs {
        let packed = p.to_string_lossy().replace(".inputs.", ".packed.");
        assert!(std::path::Path::new(&packed).exists(), "{packed}");
    }
    let f = features::tensor::TensorFile::read(&inputs[0]).unwrap();
    assert_eq!(f.tensors["input/map_attr"].shape, vec![1, 8, 128, 20, 38]);
    assert_eq!(f.tensors["map_attr"].shape, vec![1, 8, 128, 20, 38]);
    let weights = testdata::require_shared!("fixtures/model/model-b.ckpt");
    let pred = dir.join("pred.safetensors");
    redmotion()
        .args(["infer", "--variant", "b", "--weights"])
        .arg(&weights)
        .arg("--inputs")
        .arg(&inputs[0])
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    let ours = model::store::TensorMap::read_safetensors(&pred).unwrap();
    let p = ours.get("pred").expect("pred written").to_f32();
    assert!(!p.is_empty() && p.iter().all(|x| x.is_finite()));
}

#[test]
fn features_b_rejects_the_augment_seed() {
    let dir = testdata::temp_dir("cli-features-b-aug");
    redmotion()
        .args(["synth", "--scenarios", "1", "--seed", "1", "--out"])
        .arg(dir.join("w"))
        .assert()
        .success();
    redmotion()
        .args(["features", "--variant", "b", "--augment-seed", "1"])
        .arg(dir.join("w"))
        .arg("--out")
        .arg(dir.join("f"))
        .assert()
        .failure();
}

#[test]
fn render_a_synthetic_scene_with_predictions() {
    let dir = testdata::temp_dir("cli-render");
    let world = dir.join("world");
    let summary = synth::write_dataset(
        &synth::SynthConfig::default(),
        &world,
        2,
        11,
        synth::OutputFormat::Womd,
        2,
        |_| {},
    )
    .unwrap();
    let shard = summary.files[0].clone();
    let scenes: Vec<scene::Scenario> = scene::womd::ScenarioReader::open(&shard)
        .unwrap()
        .map(|s| s.unwrap())
        .collect();
    let s = &scenes[1];
    // FAKE predictions: every target's ground truth at 2 Hz, shifted 1 m north.
    let now = s.current_time_index;
    let groups = s
        .tracks_to_predict
        .iter()
        .map(|r| {
            let t = &s.tracks[r.track_index];
            let at: Vec<_> = (1..=16)
                .map(|k| t.states[(now + 5 * k).min(s.num_steps() - 1)])
                .collect();
            metrics::PredictionGroup::single(
                t.id,
                [(
                    0.9,
                    at.iter().map(|st| st.center_x as f32).collect(),
                    at.iter().map(|st| st.center_y as f32 + 1.0).collect(),
                )],
            )
        })
        .collect();
    let preds = metrics::ScenarioPrediction {
        scenario_id: s.id.clone(),
        groups,
    };
    let sub = dir.join("fake.binproto");
    metrics::submission::womd_file::write_binproto(
        &sub,
        &metrics::submission::womd_file::build_submission(&Default::default(), &[preds]),
    )
    .unwrap();

    let png = dir.join("scene.png");
    let out = redmotion()
        .args(["render", "--size", "400", "--data"])
        .arg(&shard)
        .args(["--scenario", &s.id, "--predictions"])
        .arg(&sub)
        .arg("--out")
        .arg(&png)
        .assert()
        .success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(text.contains("520x424"), "{text}");
    let img = render::raster::DecodedPng::decode(&std::fs::read(&png).unwrap()).unwrap();
    assert_eq!((img.width, img.height), (520, 424));
    assert!(img.distinct_colours() > 50);

    let svg = dir.join("scene.svg");
    let target = s.tracks[s.tracks_to_predict[0].track_index].id;
    redmotion()
        .args(["render", "--data"])
        .arg(&shard)
        .args([
            "--scenario",
            &s.id,
            "--target",
            &target.to_string(),
            "--out",
        ])
        .arg(&svg)
        .assert()
        .success();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("data-target=\"true\"").count(), 1);

    // An unknown id is an error that lists the ids the file holds.
    let run = redmotion()
        .args(["render", "--data"])
        .arg(&shard)
        .args(["--scenario", "nope", "--out"])
        .arg(dir.join("x.png"))
        .assert()
        .failure();
    let err = String::from_utf8(run.get_output().stderr.clone()).unwrap();
    assert!(
        err.contains("scenario nope is not in")
            && err.contains(&scenes[0].id)
            && err.contains(&s.id),
        "{err}"
    );
}

#[test]
fn bench_times_runs_of_loops_beside_the_paper_table() {
    let text = stdout_of(&[
        "bench",
        "--agents",
        "1",
        "--variants",
        "a",
        "--runs",
        "2",
        "--loops",
        "3",
        "--device",
        "cpu",
    ]);
    let row = text
        .lines()
        .find(|l| l.starts_with("A "))
        .unwrap_or_else(|| panic!("no row for A:\n{text}"));
    assert!(row.contains(" 2x3 "), "{row}");
    assert!(
        row.contains("23.2 ± 0.339"),
        "the paper's A100 mean ± std: {row}"
    );
    assert!(text.contains("device: cpu"), "{text}");
    let err = stderr_of_failure(&["bench", "--loops", "0"]);
    assert!(err.contains("at least 1"), "{err}");
}

#[test]
fn bench_train_reports_samples_per_second() {
    let text = stdout_of(&[
        "bench",
        "--train",
        "--variants",
        "a",
        "--train-batch",
        "2",
        "--train-steps",
        "1",
        "--devices",
        "cpu,cpu",
    ]);
    assert!(
        text.contains("train paper-a") && text.contains("batch 2 on cpu,cpu"),
        "{text}"
    );
    assert!(text.contains("samples/s"), "{text}");
    let err = stderr_of_failure(&["bench", "--train-steps", "2"]);
    assert!(err.contains("--train"), "{err}");
}

#[test]
fn infer_in_reduced_precision_stays_near_the_reference() {
    let cases = [
        (
            "a",
            "fixtures/model/model-a.safetensors",
            "fixtures/model/a-inputs.safetensors",
            "fixtures/model/a-outputs-fixed.safetensors",
            "traj",
        ),
        (
            "b",
            "fixtures/model/model-b.ckpt",
            "fixtures/model/b-inputs.safetensors",
            "fixtures/model/b-outputs.safetensors",
            "pred",
        ),
    ];
    let dir = testdata::temp_dir("cli-infer-precision");
    for (variant, weights, inputs, reference, key) in cases {
        let weights = testdata::require_shared!(weights);
        let inputs = testdata::require_shared!(inputs);
        let reference = testdata::require_shared!(reference);
        let want = model::store::TensorMap::read_safetensors(&reference)
            .unwrap()
            .get(key)
            .expect("reference output")
            .to_f32();
        // Measured (2026-12-14): max |d| / (1 + |x|) = 0.023 (A) / 0.020 (B) in bf16 and
        // 0.0035 / 0.0024 in f16; the bounds leave 4x room.
        for (precision, bound) in [("bf16", 0.1f32), ("f16", 0.015)] {
            let out = dir.join(format!("{variant}-{precision}.safetensors"));
            redmotion()
                .args(["infer", "--variant", variant, "--device", "cpu"])
                .args(["--precision", precision, "--weights"])
                .arg(&weights)
                .arg("--inputs")
                .arg(&inputs)
                .arg("--out")
                .arg(&out)
                .assert()
                .success();
            let got = model::store::TensorMap::read_safetensors(&out)
                .unwrap()
                .get(key)
                .expect("output written")
                .to_f32();
            assert_eq!(got.len(), want.len());
            let worst = got
                .iter()
                .zip(&want)
                .map(|(g, w)| (g - w).abs() / (1.0 + w.abs()))
                .fold(0f32, f32::max);
            assert!(
                worst <= bound,
                "{variant} {precision}: {key} off by {worst}"
            );
            assert!(
                worst > 1e-5,
                "{variant} {precision}: f32 results, not in effect"
            );
        }
    }
}
