//! Sharded batch commands (`--shard I/N`, SLURM and Kubernetes indices) against one process:
//! the merged metrics, submissions, synthetic data and features must be exactly those of an
//! unsharded run, with shards running as parallel processes.

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};

use assert_cmd::Command;
use metrics::submission::womd_file::read_submission;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

fn bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("redmotion")
}

/// Runs the binary and returns (stdout, stderr); panics with both on failure.
fn run(args: &[&str], env: &[(&str, &str)]) -> (String, String) {
    let mut cmd = redmotion();
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("runs");
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert!(out.status.success(), "{args:?} failed:\n{o}\n{e}");
    (o, e)
}

/// Runs one command per shard as parallel processes; every one must succeed.
fn in_parallel(n: usize, args: impl Fn(usize) -> Vec<String>) {
    let children: Vec<_> = (0..n)
        .map(|i| {
            Process::new(bin())
                .args(args(i))
                .env("RAYON_NUM_THREADS", "1")
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawns")
        })
        .collect();
    for (i, c) in children.into_iter().enumerate() {
        let out = c.wait_with_output().expect("waits");
        assert!(
            out.status.success(),
            "shard {i} failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// 30 synthetic scenes in 3 files and a network trained for one step.
fn world(dir: &Path) -> (PathBuf, PathBuf) {
    let data = dir.join("data");
    let run_dir = dir.join("run");
    run(
        &[
            "synth",
            "--out",
            &s(&data),
            "--scenarios",
            "30",
            "--shard-size",
            "10",
        ],
        &[],
    );
    run(
        &[
            "train",
            "--config",
            "demo-small",
            "--data",
            &s(&data),
            "--out",
            &s(&run_dir),
            "--set",
            "limits.max_steps=1",
            "--no-progress",
        ],
        &[],
    );
    (data, run_dir)
}

const HEADER: [&str; 4] = ["--account", "a@example.org", "--affiliation", "Lab"];

#[test]
fn sharded_predict_eval_and_evaluate_equal_one_process_exactly() {
    let dir = testdata::temp_dir("shards");
    let (data, run_dir) = world(&dir);
    let (data_s, run_s) = (s(&data), s(&run_dir));

    // One process.
    let single = dir.join("single.binproto");
    let mut args = vec!["predict", "--checkpoint", &run_s, "--data", &data_s];
    let single_s = s(&single);
    args.extend(["--out", &single_s]);
    args.extend(HEADER);
    run(&args, &[]);
    let single_json = dir.join("single.json");
    let (single_table, _) = run(
        &[
            "evaluate",
            "--scenarios",
            &data_s,
            "--submission",
            &single_s,
            "--json",
            &s(&single_json),
        ],
        &[],
    );

    // Three shards as parallel processes, through the local runner script.
    let local = dir.join("local");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/shards-local");
    let out = Process::new("bash")
        .arg(&script)
        .args(["3", &run_s, &data_s, &s(&local)])
        .env("REDMOTION", bin())
        .env("ACCOUNT", HEADER[1])
        .env("AFFILIATION", HEADER[3])
        .output()
        .expect("runs the script");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // Bit-identical metrics: the same JSON bytes and the same table.
    assert_eq!(
        std::fs::read(local.join("metrics.json")).unwrap(),
        std::fs::read(&single_json).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(local.join("metrics.txt")).unwrap(),
        single_table
    );
    // The merged upload: one regular-file member per shard, one header, the same predictions.
    let merged = read_submission(&local.join("submission.tar.gz")).unwrap();
    assert_eq!(
        merged.shard_names,
        (0..3)
            .map(|i| format!("motion_submission.binproto-{i:05}-of-00003"))
            .collect::<Vec<_>>()
    );
    assert!(merged.shards_with_other_header.is_empty());
    let whole = read_submission(&single).unwrap();
    let sorted = |mut v: Vec<metrics::submission::proto::ChallengeScenarioPredictions>| {
        v.sort_by(|a, b| a.scenario_id.cmp(&b.scenario_id));
        v
    };
    assert_eq!(
        sorted(merged.submission.scenario_predictions.clone()),
        sorted(whole.submission.scenario_predictions.clone())
    );
    assert_eq!(
        metrics::submission::womd_file::SubmissionHeader::from_submission(&merged.submission),
        metrics::submission::womd_file::SubmissionHeader::from_submission(&whole.submission)
    );
    let archive = std::fs::read(local.join("submission.tar.gz")).unwrap();
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(archive.as_slice()));
    for entry in tar.entries().unwrap() {
        assert_eq!(
            entry.unwrap().header().entry_type(),
            tar::EntryType::Regular
        );
    }

    // A rerun of a finished shard does nothing.
    let state1 = local.join("metrics-00001-of-00003.state");
    let before = std::fs::metadata(&state1).unwrap().modified().unwrap();
    let (_, err) = run(
        &[
            "evaluate",
            "--scenarios",
            &data_s,
            "--submission",
            &s(&local.join("preds-00001-of-00003.binproto")),
            "--shard",
            "1/3",
            "--state",
            &s(&local.join("metrics.state")),
        ],
        &[],
    );
    assert!(err.contains("already done"), "{err}");
    assert_eq!(
        std::fs::metadata(&state1).unwrap().modified().unwrap(),
        before
    );

    // A missing or doubled shard is refused, naming it.
    let states: Vec<String> = (0..3)
        .map(|i| s(&local.join(format!("metrics-{i:05}-of-00003.state"))))
        .collect();
    let fail = redmotion()
        .arg("merge-metrics")
        .args(&states[..2])
        .assert()
        .failure();
    let e = String::from_utf8_lossy(&fail.get_output().stderr).into_owned();
    assert!(e.contains("missing shard state(s) 2/3"), "{e}");
    let fail = redmotion()
        .arg("merge-metrics")
        .args([&states[0], &states[0], &states[1], &states[2]])
        .assert()
        .failure();
    let e = String::from_utf8_lossy(&fail.get_output().stderr).into_owned();
    assert!(e.contains("shard 0/3 given twice"), "{e}");

    // More shards than files: every shard keeps every 5th record of every file; the full
    // submission is scored by each shard in its part. Shards picked by SLURM array variables.
    let five = dir.join("five");
    std::fs::create_dir_all(&five).unwrap();
    for i in 0..5 {
        let id = (i + 1).to_string();
        let (_, err) = run(
            &[
                "evaluate",
                "--scenarios",
                &data_s,
                "--submission",
                &single_s,
                "--state",
                &s(&five.join("m.state")),
            ],
            &[
                ("SLURM_ARRAY_TASK_ID", &id),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_COUNT", "5"),
            ],
        );
        assert!(
            err.contains(&format!("shard {i}/5 (from SLURM_ARRAY_TASK_ID")),
            "{err}"
        );
        assert!(err.contains("every 5th record"), "{err}");
    }
    let merged_json = dir.join("five.json");
    let states: Vec<String> = (0..5)
        .map(|i| s(&five.join(format!("m-{i:05}-of-00005.state"))))
        .collect();
    let mut args = vec!["merge-metrics".to_string()];
    args.extend(states);
    args.extend(["--json".into(), s(&merged_json)]);
    let (table, _) = run(&args.iter().map(String::as_str).collect::<Vec<_>>(), &[]);
    assert_eq!(table, single_table);
    assert_eq!(
        std::fs::read(&merged_json).unwrap(),
        std::fs::read(&single_json).unwrap()
    );

    // `eval` with the baseline: 2 shards picked by Kubernetes' index, in parallel processes.
    let eval_json = dir.join("eval.json");
    let (eval_table, _) = run(
        &[
            "eval",
            "--checkpoint",
            &run_s,
            "--data",
            &data_s,
            "--baseline",
            "--json",
            &s(&eval_json),
        ],
        &[],
    );
    let children: Vec<_> = (0..2)
        .map(|i| {
            Process::new(bin())
                .args([
                    "eval",
                    "--checkpoint",
                    &run_s,
                    "--data",
                    &data_s,
                    "--baseline",
                ])
                .args(["--state", &s(&dir.join("eval.state"))])
                .env("JOB_COMPLETION_INDEX", i.to_string())
                .env("REDMOTION_SHARD_COUNT", "2")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let out = c.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(err.contains("from JOB_COMPLETION_INDEX"), "{err}");
    }
    let merged_eval = dir.join("eval-merged.json");
    let (table, _) = run(
        &[
            "merge-metrics",
            &s(&dir.join("eval-00001-of-00002.state")),
            &s(&dir.join("eval-00000-of-00002.state")),
            "--json",
            &s(&merged_eval),
        ],
        &[],
    );
    assert_eq!(table, eval_table);
    assert_eq!(
        std::fs::read(&merged_eval).unwrap(),
        std::fs::read(&eval_json).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `evaluate` gives the same digits whatever the thread count (the mean metrics are summed in
/// an order that does not depend on scheduling).
#[test]
fn evaluate_is_deterministic_across_thread_counts() {
    let dir = testdata::temp_dir("shards-threads");
    let data = dir.join("data");
    run(
        &[
            "synth",
            "--out",
            &s(&data),
            "--scenarios",
            "40",
            "--shard-size",
            "7",
        ],
        &[],
    );
    // The constant-velocity forecasts of the scenes, through the Python-free library.
    let scenes: Vec<scene::Scenario> = scene::inputs::expand(&[&data])
        .unwrap()
        .iter()
        .flat_map(|p| scene::womd::read_scenarios(p).unwrap())
        .collect();
    let cv = predict::ConstantVelocity::default();
    let targets = predict::evaluate::benchmark_targets_of(&scenes).unwrap();
    let forecasts = predict::Predictor::predict(&cv, &scenes, &targets).unwrap();
    let sub = dir.join("cv.binproto");
    predict::submission::write_submission(
        &sub,
        &[],
        &forecasts,
        &Default::default(),
        &metrics::MotionMetricsConfig::challenge(),
    )
    .unwrap();
    let outputs: Vec<Vec<u8>> = ["1", "2", "3", "8", "2"]
        .iter()
        .enumerate()
        .map(|(k, threads)| {
            let json = dir.join(format!("m{k}.json"));
            run(
                &[
                    "evaluate",
                    "--scenarios",
                    &s(&data),
                    "--submission",
                    &s(&sub),
                    "--json",
                    &s(&json),
                ],
                &[("RAYON_NUM_THREADS", threads)],
            );
            std::fs::read(json).unwrap()
        })
        .collect();
    assert!(outputs.windows(2).all(|w| w[0] == w[1]));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shards of `synth` and `features` write exactly the files of one unsharded run.
#[test]
fn sharded_synth_and_features_write_the_unsharded_files() {
    let dir = testdata::temp_dir("shards-files");
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    run(
        &[
            "synth",
            "--out",
            &s(&whole),
            "--scenarios",
            "25",
            "--shard-size",
            "10",
        ],
        &[],
    );
    in_parallel(2, |i| {
        [
            "synth",
            "--out",
            &s(&parts),
            "--scenarios",
            "25",
            "--shard-size",
            "10",
            "--shard",
            &format!("{i}/2"),
        ]
        .map(String::from)
        .to_vec()
    });
    // (name, length, a checksum of the bytes): equal lists mean equal files, and a failure
    // prints names, not megabytes.
    let files = |d: &Path| -> Vec<(String, usize, u32)> {
        let mut v: Vec<(String, usize, u32)> = walk(d)
            .into_iter()
            .filter(|p| {
                !p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(".done-")
            })
            .map(|p| {
                let bytes = std::fs::read(&p).unwrap();
                (
                    s(p.strip_prefix(d).unwrap()),
                    bytes.len(),
                    scene::tfrecord::masked_crc32c(&bytes),
                )
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(files(&whole).len(), 4, "3 shards and the manifest");
    assert_eq!(files(&parts), files(&whole));
    assert!(parts.join(".done-00000-of-00002").is_file());
    assert!(parts.join(".done-00001-of-00002").is_file());

    let (fa, fb) = (dir.join("fa"), dir.join("fb"));
    run(
        &["features", "--variant", "a", &s(&whole), "--out", &s(&fa)],
        &[],
    );
    // 4 shards of 3 files: record-level split.
    in_parallel(4, |i| {
        [
            "features",
            "--variant",
            "a",
            &s(&whole),
            "--out",
            &s(&fb),
            "--shard",
            &format!("{i}/4"),
        ]
        .map(String::from)
        .to_vec()
    });
    assert!(!files(&fa).is_empty());
    assert_eq!(files(&fb), files(&fa));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// AV2: sharded predictions concatenate into the single-process parquet's rows, and sharded
/// evaluation merges into the single-process report.
#[test]
fn sharded_av2_predict_and_evaluate_equal_one_process() {
    let dir = testdata::temp_dir("shards-av2");
    let (womd, run_dir) = world(&dir);
    let _ = womd;
    let av2 = dir.join("av2");
    run(
        &[
            "synth",
            "--out",
            &s(&av2),
            "--scenarios",
            "7",
            "--format",
            "av2",
        ],
        &[],
    );
    let single = dir.join("single.parquet");
    run(
        &[
            "predict",
            "--checkpoint",
            &s(&run_dir),
            "--data",
            &s(&av2),
            "--out",
            &s(&single),
        ],
        &[],
    );
    in_parallel(3, |i| {
        [
            "predict",
            "--checkpoint",
            &s(&run_dir),
            "--data",
            &s(&av2),
            "--out",
            &s(&dir.join("p.parquet")),
            "--shard",
            &format!("{i}/3"),
        ]
        .map(String::from)
        .to_vec()
    });
    let merged = dir.join("merged.parquet");
    let shards: Vec<String> = (0..3)
        .map(|i| s(&dir.join(format!("p-{i:05}-of-00003.parquet"))))
        .collect();
    let mut args = vec!["merge-submission".to_string()];
    args.extend(shards);
    args.extend(["--out".into(), s(&merged)]);
    run(&args.iter().map(String::as_str).collect::<Vec<_>>(), &[]);
    use metrics::submission::av2_parquet::read_av2_submission;
    let key = |mut rows: Vec<metrics::submission::av2_parquet::Av2SubmissionRow>| {
        rows.sort_by(|a, b| a.scenario_id.cmp(&b.scenario_id));
        format!("{rows:?}")
    };
    assert_eq!(
        key(read_av2_submission(&merged).unwrap()),
        key(read_av2_submission(&single).unwrap())
    );

    let single_json = dir.join("single.json");
    run(
        &[
            "evaluate",
            "--format",
            "av2",
            "--scenarios",
            &s(&av2),
            "--submission",
            &s(&single),
            "--json",
            &s(&single_json),
        ],
        &[],
    );
    in_parallel(2, |i| {
        [
            "evaluate",
            "--format",
            "av2",
            "--scenarios",
            &s(&av2),
            "--submission",
            &s(&merged),
            "--shard",
            &format!("{i}/2"),
            "--state",
            &s(&dir.join("av2.state")),
        ]
        .map(String::from)
        .to_vec()
    });
    let merged_json = dir.join("merged.json");
    run(
        &[
            "merge-metrics",
            &s(&dir.join("av2-00000-of-00002.state")),
            &s(&dir.join("av2-00001-of-00002.state")),
            "--json",
            &s(&merged_json),
        ],
        &[],
    );
    assert_eq!(
        std::fs::read(&merged_json).unwrap(),
        std::fs::read(&single_json).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
