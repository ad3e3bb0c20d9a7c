//! Variant B trains from WOMD Scenario shards of the synthetic world, validates, and resumes
//! exactly (in-process stop at a step limit, then continue).

use std::path::PathBuf;

use model::{ModelBConfig, ModelConfig};
use train::checkpoint::{LAST, MODEL_FILE, checkpoint_dir};
use train::{DataSource, LoadedModel, RunOptions, TrainConfig, TrainData};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("train-b-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn variant_b_trains_validates_and_resumes_exactly() {
    let world = scratch("world");
    let summary = synth::write_dataset(
        &synth::SynthConfig::default(),
        &world,
        3,
        9,
        synth::OutputFormat::Womd,
        3,
        |_| {},
    )
    .unwrap();
    let mut cfg = TrainConfig::tra_dec_b();
    cfg.model = ModelConfig::B(ModelBConfig::small_b());
    cfg.data.batch_size = 1;
    cfg.data.shuffle_buffer = 2;
    cfg.limits.epochs = None;
    cfg.limits.max_steps = Some(4);
    cfg.validation.every_steps = 0;
    cfg.checkpoint.every_steps = 1;
    cfg.checkpoint.log_every_steps = 1;
    let data = TrainData {
        train: DataSource::Shards(summary.files.clone()),
        val: Some(DataSource::Shards(summary.files)),
    };
    let quiet = RunOptions {
        resume: false,
        progress: false,
        verbose: false,
        ..RunOptions::default()
    };
    let straight = scratch("straight");
    let s = train::run(&cfg, &data, &straight, &quiet).unwrap();
    assert_eq!(s.steps, 4);
    let v = s.final_val.expect("validation on the shard");
    assert!(
        v.val_loss.is_finite() && v.min_ade.is_finite() && v.samples > 0,
        "{v:?}"
    );
    assert!(v.cv_min_ade.is_none());

    let split = scratch("split");
    let mut first = cfg.clone();
    first.limits.max_steps = Some(2);
    assert_eq!(train::run(&first, &data, &split, &quiet).unwrap().steps, 2);
    let resumed = train::run(
        &cfg,
        &data,
        &split,
        &RunOptions {
            resume: true,
            ..quiet
        },
    )
    .unwrap();
    assert_eq!((resumed.steps, resumed.steps_this_run), (4, 2));
    let w = |d: &PathBuf| std::fs::read(checkpoint_dir(d, LAST).join(MODEL_FILE)).unwrap();
    assert!(w(&straight) == w(&split), "resumed B weights differ");
    match train::load_run_model(&straight).unwrap() {
        LoadedModel::B { config, .. } => assert_eq!(ModelConfig::B(config), cfg.model),
        other => panic!("variant changed: {:?}", other.model_config()),
    }
    for d in [world, straight, split] {
        let _ = std::fs::remove_dir_all(d);
    }
}
