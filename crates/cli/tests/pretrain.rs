//! `redmotion pretrain` then `redmotion train --init-from --train-fraction` on synthetic
//! shards, resume of a pre-training run, and the errors of wrong combinations.

use assert_cmd::Command;

fn redmotion() -> Command {
    Command::cargo_bin("redmotion").expect("binary built")
}

/// The standard error of a finished command.
fn stderr(a: &assert_cmd::assert::Assert) -> String {
    String::from_utf8(a.get_output().stderr.clone()).unwrap()
}

const SMALL: [&str; 12] = [
    "--set",
    "model.dim=32",
    "--set",
    "data.max_tokens=64",
    "--set",
    "data.batch_size=4",
    "--set",
    "validation.every_steps=0",
    "--set",
    "limits.max_minutes=5",
    "--no-progress",
    "--json",
];

#[test]
fn pretrain_resume_then_fine_tune_from_it() {
    let dir = testdata::temp_dir("cli-pretrain");
    let world = dir.join("world");
    redmotion()
        .args(["synth", "--scenarios", "4", "--seed", "3", "--out"])
        .arg(&world)
        .assert()
        .success();
    let pre = dir.join("pre");
    let run = redmotion()
        .args([
            "pretrain",
            "--config",
            "demo-small",
            "--method",
            "env-traj",
            "--data",
        ])
        .arg(&world)
        .arg("--val")
        .arg(&world)
        .arg("--out")
        .arg(&pre)
        .args(["--set", "limits.max_steps=2"])
        .args(SMALL)
        .assert()
        .success();
    let s: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert_eq!(s["steps"], 2);
    assert!(s["final_val"]["val_loss"].as_f64().unwrap().is_finite());
    assert!(
        s["final_val"]["min_ade"].is_null(),
        "pre-training has no motion metric"
    );
    let cfg = std::fs::read_to_string(pre.join("config.toml")).unwrap();
    assert!(
        cfg.contains("objective = \"pretrain\"") && cfg.contains("projector = \"traj-env\""),
        "{cfg}"
    );

    // resume to 3 steps with the run's own configuration
    let run = redmotion()
        .args(["pretrain", "--resume"])
        .arg(&pre)
        .args(["--set", "limits.max_steps=3", "--json", "--no-progress"])
        .assert()
        .success();
    let s: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert_eq!(s["steps"], 3);

    let ft = dir.join("ft");
    let run = redmotion()
        .args(["train", "--config", "demo-small", "--init-from"])
        .arg(&pre)
        .args(["--train-fraction", "0.5", "--data"])
        .arg(&world)
        .arg("--val")
        .arg(&world)
        .arg("--out")
        .arg(&ft)
        .args(["--set", "limits.max_steps=2"])
        .args(SMALL)
        .assert()
        .success();
    let err = stderr(&run);
    assert!(
        err.contains("initialised from") && err.contains("tensors copied"),
        "{err}"
    );
    let s: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert!(s["final_val"]["min_ade"].as_f64().unwrap().is_finite());
    let cfg = std::fs::read_to_string(ft.join("config.toml")).unwrap();
    assert!(
        cfg.contains("train_fraction = 0.5") && cfg.contains("init_from"),
        "{cfg}"
    );

    // a motion configuration needs a method; the method must exist
    let err = redmotion()
        .args(["pretrain", "--config", "demo-small", "--data"])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("x"))
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(text.contains("--method"), "{text}");
    let err = redmotion()
        .args([
            "pretrain",
            "--config",
            "demo-small",
            "--method",
            "simclr",
            "--data",
        ])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("y"))
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(
        text.contains("mean-ag, learned-ag, env-traj, red-mae"),
        "{text}"
    );
    let err = redmotion()
        .args([
            "train",
            "--config",
            "demo-small",
            "--train-fraction",
            "1.5",
            "--data",
        ])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("z"))
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(text.contains("train_fraction"), "{text}");

    // a GPU this build does not include fails before any data is read; the CPU is explicit
    let err = redmotion()
        .args([
            "train",
            "--config",
            "demo-small",
            "--device",
            "cuda:0",
            "--data",
        ])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("gpu"))
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(
        text.contains("cuda") && text.contains("cargo feature"),
        "{text}"
    );
    assert!(!dir.join("gpu").exists());
    let run = redmotion()
        .args([
            "pretrain",
            "--config",
            "demo-small",
            "--method",
            "red-mae",
            "--device",
            "cpu",
        ])
        .arg("--data")
        .arg(&world)
        .arg("--out")
        .arg(dir.join("cpu"))
        .args([
            "--set",
            "limits.max_steps=1",
            "--set",
            "model.mae_tokens=64",
        ])
        .args(SMALL)
        .assert()
        .success();
    let s: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert_eq!(s["steps"], 1);

    // data parallel: the CPU named twice splits each batch; pre-training cannot be split
    let run = redmotion()
        .args(["train", "--config", "demo-small", "--devices", "cpu,cpu"])
        .arg("--data")
        .arg(&world)
        .arg("--out")
        .arg(dir.join("dp"))
        .args(["--set", "limits.max_steps=1"])
        .args(SMALL)
        .assert()
        .success();
    let s: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert_eq!(s["steps"], 1);
    let err = redmotion()
        .args(["pretrain", "--config", "demo-small", "--method", "mean-ag"])
        .args(["--devices", "cpu,cpu", "--data"])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("dp-pre"))
        .args(SMALL)
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(text.contains("pre-training on several devices"), "{text}");
    let err = redmotion()
        .args(["train", "--config", "demo-small", "--device", "cpu"])
        .args(["--devices", "cpu,cpu", "--data"])
        .arg(&world)
        .arg("--out")
        .arg(dir.join("dp-both"))
        .assert()
        .failure();
    let text = stderr(&err);
    assert!(text.contains("cannot be used with"), "{text}");
}
