//! Writes sample pictures into a folder (default `/tmp/render-samples`): synthetic scenes and,
//! when `../shared` is present, the real WOMD and AV2 scenes, with FAKE predictions (the ground
//! truth bent sideways, see `tests/common`) or the constant-velocity fixture submission; and a
//! training-curve plot of made-up curves.
//!
//! `cargo run --release -p render --example samples -- [OUT_DIR]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};

use render::{PlotOptions, SceneRender, Series};

fn write(
    out: &Path,
    name: &str,
    s: &scene::Scenario,
    p: Option<&metrics::ScenarioPrediction>,
    opts: &SceneRender,
) {
    for ext in ["png", "svg"] {
        let path = out.join(format!("{name}.{ext}"));
        match render::write_scene(&path, s, p, opts) {
            Ok(()) => println!("wrote {}", path.display()),
            Err(e) => eprintln!("{name}: {e}"),
        }
    }
}

fn main() {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/render-samples".into()),
    );
    std::fs::create_dir_all(&out).expect("create output folder");
    let opts = SceneRender::default();

    let tiny = common::tiny_scene();
    write(
        &out,
        "tiny-fake-pred",
        &tiny,
        Some(&common::fake_predictions(&tiny, 6, 5)),
        &opts,
    );

    let cfg = synth::SynthConfig::default();
    for i in 0..2 {
        let s = synth::generate_scenario(&cfg, 7, i).expect("synthetic scene");
        let p = common::fake_predictions(&s, 6, 5);
        write(&out, &format!("synth-{i}-fake-pred"), &s, Some(&p), &opts);
    }

    let shared = testdata::shared_root();
    for file in [
        "motion_data_one_scenario.tfrecord",
        "womd_scenario_input.tfrecord",
    ] {
        let path = shared.join("data/womd").join(file);
        let Ok(reader) = scene::womd::ScenarioReader::open(&path) else {
            continue;
        };
        for s in reader {
            let s = s.expect("womd scenario");
            write(
                &out,
                &format!("womd-{}-fake-pred", s.id),
                &s,
                Some(&common::fake_predictions(&s, 6, 5)),
                &opts,
            );
            write(
                &out,
                &format!("womd-{}-nopred", s.id),
                &s,
                None,
                &SceneRender {
                    centre: render::Centre::Scene,
                    ..opts.clone()
                },
            );
        }
    }
    // The constant-velocity fixture submission: real predictions of a trivial model.
    let sub = shared.join("fixtures/womd-metrics/real_cv.binproto");
    let womd = shared.join("data/womd/motion_data_one_scenario.tfrecord");
    if let (Ok(loaded), Ok(mut reader)) = (
        metrics::submission::womd_file::read_submission(&sub),
        scene::womd::ScenarioReader::open(&womd),
    ) && let Some(Ok(s)) = reader.next()
    {
        let preds = metrics::submission::womd_file::predictions_from_submission(&loaded.submission)
            .expect("predictions");
        if let Some(p) = preds.iter().find(|p| p.scenario_id == s.id) {
            write(&out, &format!("womd-{}-cv-pred", s.id), &s, Some(p), &opts);
        }
    }
    let ex = shared.join("data/womd/motion_data_one_example.tfrecord");
    if let Ok(reader) = scene::womd::tf_example::ExampleReader::open(&ex) {
        for e in reader {
            let s = e.and_then(|e| e.to_scenario()).expect("tf.Example scene");
            write(
                &out,
                &format!("womd-example-{}", s.id),
                &s,
                Some(&common::fake_predictions(&s, 6, 5)),
                &opts,
            );
        }
    }
    if let Ok(dirs) = av2::find_scenario_dirs(&[shared.join("data/av2")]) {
        for d in dirs {
            let s = av2::read_scenario_dir(&d).expect("av2 scene");
            write(
                &out,
                &format!("av2-{}-fake-pred", s.id),
                &s,
                Some(&common::fake_predictions(&s, 6, 1)),
                &opts,
            );
        }
    }

    // Made-up training curves (not from a run).
    let steps: Vec<f64> = (0..=400).map(|i| i as f64 * 25.0).collect();
    let loss: Vec<(f64, f64)> = steps
        .iter()
        .map(|&x| (x, 4.0 * (-x / 2500.0).exp() + 0.6 + 0.08 * (x / 37.0).sin()))
        .collect();
    let val: Vec<(f64, f64)> = steps
        .iter()
        .step_by(40)
        .map(|&x| (x, 3.0 * (-x / 3000.0).exp() + 1.1))
        .collect();
    let lr: Vec<(f64, f64)> = steps
        .iter()
        .map(|&x| {
            (
                x,
                1e-4 * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * x / 10000.0).cos())),
            )
        })
        .collect();
    let series = vec![
        Series::new("train loss", loss),
        Series::new("val minADE (m)", val),
        Series::new("learning rate", lr).on_right_axis(),
    ];
    let popts = PlotOptions {
        title: Some("Training curves (made-up data)".into()),
        y_label: "loss / minADE".into(),
        y_right_label: "learning rate".into(),
        log_y_right: true,
        ..PlotOptions::default()
    };
    for ext in ["png", "svg"] {
        let path = out.join(format!("curves.{ext}"));
        render::write_plot(&path, &series, &popts).expect("plot");
        println!("wrote {}", path.display());
    }
}
