//! The label-efficiency protocol end to end at a tiny size: every replica pre-trains (when the
//! method does), fine-tunes from it on the scene fraction and is evaluated on the held-out
//! split; the table, JSON and plot are written; a second invocation reuses finished replicas.

use experiment::label_efficiency::{Method, Settings, run};
use model::Projector;
use model::baseline::BaselinePretrain;

#[test]
fn tiny_experiment_writes_table_plot_and_resumes() {
    let _rng = model::seeded_rng::exclusive();
    let out = std::env::temp_dir().join(format!("label-eff-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut s = Settings::tiny();
    s.methods = vec![
        Method::None,
        Method::RedMotion(Projector::MeanVar),
        Method::RedMotion(Projector::RedMae),
        Method::BaselineNone,
        Method::Baseline(BaselinePretrain::GraphDino),
    ];
    let mut lines = Vec::new();
    let report = run(&s, &out, &mut |l| lines.push(l.to_string())).unwrap();
    assert_eq!(report.replicas.len(), 10);
    for r in &report.replicas {
        assert!(r.min_ade.is_finite() && r.min_ade > 0.0, "{r:?}");
        assert!(r.min_fde >= r.at_3s_5s[2].min(r.at_3s_5s[3]) - 1e-9);
        // Table 1's protocol: each of the four values is the mean of the per-class ones.
        assert!(r.per_class.contains_key("vehicle"), "{r:?}");
        for (i, v) in r.at_3s_5s.iter().enumerate() {
            let classes: Vec<f64> = r.per_class.values().filter_map(|c| c[i]).collect();
            let mean = classes.iter().sum::<f64>() / classes.len() as f64;
            assert!((v - mean).abs() < 1e-9, "{i}: {v} vs {mean} {r:?}");
        }
        let pretrained = !matches!(r.method.as_str(), "none" | "baseline");
        assert_eq!(r.pretrain_val_loss.is_some(), pretrained, "{r:?}");
        let run = out
            .join("runs")
            .join(&r.method)
            .join(format!("r{}", r.replica));
        assert!(
            run.join("finetune/checkpoints/last/model.safetensors")
                .is_file()
        );
    }
    // the pre-trained replicas fine-tuned from their own pre-training run
    let cfg = std::fs::read_to_string(out.join("runs/mean-ag/r1/finetune/config.toml")).unwrap();
    assert!(
        cfg.contains("init_from") && cfg.contains("mean-ag/r1/pretrain"),
        "{cfg}"
    );
    assert!(cfg.contains("train_fraction = 0.5"), "{cfg}");
    let md = std::fs::read_to_string(&report.table_md).unwrap();
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| RedMotion")).count(),
        3,
        "{md}"
    );
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| baseline")).count(),
        2,
        "{md}"
    );
    assert!(md.contains("| baseline | GraphDINO |"), "{md}");
    assert!(
        md.contains("| RedMotion | none |") && md.contains(" – |"),
        "{md}"
    );
    assert!(report.summary[1].min_ade_change_pct.is_some());
    assert!(
        report.summary[3].min_ade_change_pct.is_none(),
        "the baseline's own reference row"
    );
    assert!(report.summary[4].min_ade_change_pct.is_some());
    let cfg = std::fs::read_to_string(out.join("runs/graph-dino/r0/finetune/config.toml")).unwrap();
    assert!(
        cfg.contains("variant = \"baseline\"") && cfg.contains("graph-dino/r0/pretrain"),
        "{cfg}"
    );
    assert!(report.plot_png.is_file() && out.join("label-efficiency.json").is_file());

    // again: every replica is reused, the numbers are the same
    let mut again_lines = Vec::new();
    let again = run(&s, &out, &mut |l| again_lines.push(l.to_string())).unwrap();
    assert_eq!(again.summary, report.summary);
    assert_eq!(
        again_lines.iter().filter(|l| l.contains("reusing")).count(),
        10
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn settings_are_checked() {
    let _rng = model::seeded_rng::exclusive();
    let mut s = Settings::tiny();
    s.replicas = 0;
    let out = std::env::temp_dir().join("label-eff-never");
    assert!(
        run(&s, &out, &mut |_| {})
            .unwrap_err()
            .to_string()
            .contains("replicas")
    );
    assert!(Method::parse("mean-ag").is_ok());
    assert!(Method::parse("simclr").is_err());
}
