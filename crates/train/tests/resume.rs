//! End to end on a tiny config: training lowers the loss, writes the run layout, a run killed
//! with SIGKILL part-way and resumed ends bit-identical to an uninterrupted one, a NaN loss
//! stops with its step, and the run loads back for evaluation.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use model::{ModelAConfig, ModelConfig};
use train::checkpoint::{LAST, MODEL_FILE, OPTIMIZER_FILE, checkpoint_dir, read_state};
use train::config::Targets;
use train::data::{DataSource, synthetic_rows};
use train::{LoadedModel, RunOptions, TrainConfig, TrainData, TrainError};

const STEPS: u64 = 120;

fn tiny_config() -> TrainConfig {
    let mut c = TrainConfig::demo_small();
    let mut m = ModelAConfig::small_a();
    m.projector = model::Projector::None;
    m.horizon = 20;
    m.subsampling = 5;
    c.model = ModelConfig::A(m);
    // The reference's loss: at the demo's σ = 3 m the NLL's constant part (the confidences'
    // log-softmax) is a larger share, and the learning check below is calibrated at σ = 1.
    c.loss = train::config::LossConfig::default();
    c.data.batch_size = 4;
    c.data.max_tokens = 64;
    c.data.targets = Targets::AllValidNow;
    c.limits.max_steps = Some(STEPS);
    c.limits.max_minutes = None;
    c.limits.epochs = None;
    c.schedule.t_max = STEPS;
    c.schedule.warmup_steps = 5;
    c.validation.every_steps = 40;
    c.checkpoint.every_steps = 3;
    c.checkpoint.log_every_steps = 1;
    c
}

fn tiny_data() -> TrainData {
    let world = synth::SynthConfig::default();
    TrainData {
        train: DataSource::Synthetic {
            config: world.clone(),
            seed: 5,
            first: 0,
            count: 3,
        },
        val: Some(DataSource::Synthetic {
            config: world,
            seed: 5,
            first: 100,
            count: 1,
        }),
    }
}

fn quiet() -> RunOptions {
    RunOptions {
        resume: false,
        progress: false,
        verbose: false,
        ..RunOptions::default()
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("train-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn read_bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Helper process of `killed_and_resumed_run_is_bit_identical`: trains into
/// `$TRAIN_CHILD_OUT` until it is killed.
#[test]
#[ignore = "helper process, run by killed_and_resumed_run_is_bit_identical"]
fn child_run() {
    let _rng = model::seeded_rng::exclusive();
    let out = std::env::var_os("TRAIN_CHILD_OUT").expect("TRAIN_CHILD_OUT names the run folder");
    train::run(&tiny_config(), &tiny_data(), Path::new(&out), &quiet()).expect("child run");
}

#[test]
fn killed_and_resumed_run_is_bit_identical() {
    let _rng = model::seeded_rng::exclusive();
    let cfg = tiny_config();
    let data = tiny_data();
    let reference = scratch("reference");
    let s = train::run(&cfg, &data, &reference, &quiet()).unwrap();
    assert_eq!(s.steps, STEPS);
    assert_eq!(s.stop, train::StopReason::MaxSteps);
    let png = s.curve_png.as_ref().expect("training curve written");
    assert!(read_bytes(png).starts_with(b"\x89PNG"), "{}", png.display());

    let killed = scratch("killed");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "child_run",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("TRAIN_CHILD_OUT", &killed)
        .spawn()
        .unwrap();
    let last = checkpoint_dir(&killed, LAST);
    let t0 = Instant::now();
    let killed_at = loop {
        if let Ok(st) = read_state(&last)
            && st.step >= 9
        {
            child.kill().unwrap(); // SIGKILL on Unix
            break st.step;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "child never checkpointed"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "child ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    let status = child.wait().unwrap();
    assert!(!status.success(), "the child was killed, not finished");
    let st = read_state(&last).unwrap();
    assert!(
        st.step < STEPS,
        "killed part-way (checkpoint at {} / {STEPS})",
        st.step
    );
    assert!(st.step >= killed_at);

    let resumed = train::run(
        &cfg,
        &data,
        &killed,
        &RunOptions {
            resume: true,
            ..quiet()
        },
    )
    .unwrap();
    assert_eq!(resumed.steps, STEPS);
    assert_eq!(resumed.steps_this_run, STEPS - st.step);
    assert!(
        read_bytes(&checkpoint_dir(&reference, LAST).join(MODEL_FILE))
            == read_bytes(&last.join(MODEL_FILE)),
        "the weights differ between the uninterrupted and the resumed run"
    );
    // The optimizer file's tensor order follows a HashMap inside burn, so its bytes may
    // differ; its content is exercised by the identical weights (AdamW moments and step
    // counts feed every update after the resume).
    assert!(last.join(OPTIMIZER_FILE).is_file());
    let a = read_state(&checkpoint_dir(&reference, LAST)).unwrap();
    let b = read_state(&last).unwrap();
    assert_eq!(
        (a.step, a.epoch, a.stream, a.samples),
        (b.step, b.epoch, b.stream, b.samples)
    );
    assert_eq!(a.best, b.best);
    assert_eq!(a.last_val, b.last_val);
    let lines = |d: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(d.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let strip = |v: Vec<serde_json::Value>| -> Vec<(String, u64, String)> {
        v.into_iter()
            .map(|l| {
                (
                    l["kind"].as_str().unwrap().to_string(),
                    l["step"].as_u64().unwrap(),
                    format!("{}", l.get("loss").or(l.get("val_loss")).unwrap()),
                )
            })
            .collect()
    };
    assert_eq!(
        strip(lines(&reference)),
        strip(lines(&killed)),
        "metrics logs agree"
    );

    // learning: the loss of the last steps is below that of the first ones
    let train_losses: Vec<f64> = lines(&reference)
        .iter()
        .filter(|l| l["kind"] == "train")
        .map(|l| l["loss"].as_f64().unwrap())
        .collect();
    let head: f64 = train_losses[..10].iter().sum::<f64>() / 10.0;
    let tail: f64 = train_losses[train_losses.len() - 10..].iter().sum::<f64>() / 10.0;
    assert!(tail < head * 0.8, "loss {head} -> {tail}");

    // the run loads back: run folder, checkpoint folder, bare weights with a config
    for p in [reference.clone(), checkpoint_dir(&reference, LAST)] {
        match train::load_run_model(&p).unwrap() {
            LoadedModel::A { config, .. } => assert_eq!(ModelConfig::A(config), cfg.model),
            other => panic!("variant changed: {:?}", other.model_config()),
        }
    }
    let weights = checkpoint_dir(&reference, LAST).join(MODEL_FILE);
    assert!(
        train::load_run_model(&weights).is_err(),
        "a bare file needs a config"
    );
    assert!(train::load_model(&weights, Some(&cfg.model)).is_ok());
    // a second fresh run into the same folder is refused
    assert!(train::run(&cfg, &data, &reference, &quiet()).is_err());
    for d in [reference, killed] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn non_finite_loss_stops_with_step_and_batch() {
    let _rng = model::seeded_rng::exclusive();
    let mut cfg = tiny_config();
    let (mut rows, _) = synthetic_rows(&synth::SynthConfig::default(), 5, 0, 4, &cfg.data).unwrap();
    assert!(rows.len() >= 8, "two batches of 4");
    for r in rows.iter_mut().skip(4).take(4) {
        r.gt_future.iter_mut().for_each(|x| *x = 1e30);
    }
    cfg.data.shuffle_buffer = 0; // input order: the bad rows come in the second batch
    let data = TrainData {
        train: DataSource::Rows(std::sync::Arc::new(rows)),
        val: None,
    };
    let out = scratch("nan");
    let err = train::run(&cfg, &data, &out, &quiet()).unwrap_err();
    match &err {
        TrainError::NonFinite { step, batch, .. } => {
            assert_eq!((*step, *batch), (2, 1), "{err}");
        }
        other => panic!("expected NonFinite, got {other}"),
    }
    assert!(err.to_string().contains("step 2"), "{err}");
    let _ = std::fs::remove_dir_all(out);
}
