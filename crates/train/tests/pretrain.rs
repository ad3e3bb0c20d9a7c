//! Pre-training and fine-tuning from it (issue 8): every RBT method pre-trains, validates with
//! its own loss and resumes exactly; `init_from` copies everything but the motion head; the
//! training fraction selects a deterministic, nested subset of scenes; the RBT view B moves
//! only real tokens, by at most the augmentation's range.

use std::path::PathBuf;

use model::{ModelAConfig, ModelConfig, Projector};
use train::config::{Objective, PRETRAIN_METHODS, Targets};
use train::data::{DataSource, add_view_b, synthetic_rows};
use train::{LoadedModel, RunOptions, TrainConfig, TrainData, load_model};

fn tiny(steps: u64) -> TrainConfig {
    let mut c = TrainConfig::demo_small();
    let mut m = ModelAConfig::small_a();
    m.projector = Projector::None;
    m.horizon = 20;
    m.subsampling = 5;
    m.mae_tokens = 64;
    c.model = ModelConfig::A(m);
    c.data.batch_size = 4;
    c.data.max_tokens = 64;
    c.data.targets = Targets::AllValidNow;
    c.limits.max_steps = Some(steps);
    c.limits.max_minutes = None;
    c.schedule.t_max = steps;
    c.schedule.warmup_steps = 0;
    c.validation.every_steps = 0;
    c.checkpoint.every_steps = 2;
    c
}

fn data(count: u64) -> TrainData {
    let world = synth::SynthConfig::default();
    TrainData {
        train: DataSource::Synthetic {
            config: world.clone(),
            seed: 9,
            first: 0,
            count,
        },
        val: Some(DataSource::Synthetic {
            config: world,
            seed: 9,
            first: 500,
            count: 1,
        }),
    }
}

fn quiet(resume: bool) -> RunOptions {
    RunOptions {
        resume,
        progress: false,
        verbose: false,
        ..RunOptions::default()
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pretrain-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn every_method_pretrains_validates_and_fine_tunes_from_it() {
    let _rng = model::seeded_rng::exclusive();
    for (name, head) in PRETRAIN_METHODS {
        let cfg = tiny(6).into_pretraining(head).unwrap();
        assert_eq!(cfg.objective, Objective::Pretrain);
        assert!(cfg.data.rbt_view);
        let out = scratch(&format!("pre-{name}"));
        let s = train::run(&cfg, &data(3), &out, &quiet(false)).unwrap();
        assert_eq!(s.steps, 6, "{name}");
        let val = s.final_val.clone().expect("validation");
        assert!(
            val.val_loss.is_finite() && val.val_loss > 0.0,
            "{name}: {val:?}"
        );
        assert!(val.min_ade.is_nan(), "pre-training has no motion metric");
        // the state (with NaN distances) reads back for a resume
        let mut more = cfg.clone();
        more.limits.max_steps = Some(8);
        let s2 = train::run(&more, &data(3), &out, &quiet(true)).unwrap();
        assert_eq!(s2.steps, 8, "{name}");

        // fine-tune: a motion run of the same network initialised from the pre-training run
        let mut ft = cfg.clone();
        ft.objective = Objective::Motion;
        ft.data.rbt_view = false;
        ft.data.train_fraction = 0.5;
        ft.init_from = Some(out.clone());
        ft.seed = 99; // another fresh head than the pre-training run's
        let ft_out = scratch(&format!("ft-{name}"));
        let fs = train::run(&ft, &data(4), &ft_out, &quiet(false)).unwrap();
        assert!(fs.final_val.unwrap().min_ade.is_finite());
        // before any step the fine-tuning network equals the pre-trained one except the head
        let mut zero = ft.clone();
        zero.limits.max_steps = Some(0);
        let z_out = scratch(&format!("zero-{name}"));
        train::run(&zero, &data(4), &z_out, &quiet(false)).unwrap();
        let (LoadedModel::A { model: pre, .. }, LoadedModel::A { model: init, .. }) = (
            load_model(&out, None).unwrap(),
            load_model(&z_out.join("checkpoints/last"), None).unwrap(),
        ) else {
            panic!("variant A expected");
        };
        let (pre, init) = (pre.to_tensors(), init.to_tensors());
        let mut head = 0;
        for (k, t) in &init.tensors {
            if k.starts_with("motion_head") {
                head += 1;
                if k == "motion_head.1.weight" {
                    assert_ne!(
                        t.to_f32(),
                        pre.get(k).unwrap().to_f32(),
                        "{name}: {k} copied"
                    );
                }
            } else {
                assert_eq!(
                    t.to_f32(),
                    pre.get(k).unwrap().to_f32(),
                    "{name}: {k} not copied"
                );
            }
        }
        assert_eq!(head, 4, "LayerNorm + Linear of the motion head");
        for d in [out, ft_out, z_out] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

#[test]
fn init_from_rejects_another_network_and_pretraining_needs_its_head_and_view() {
    let _rng = model::seeded_rng::exclusive();
    let out = scratch("other");
    let cfg = tiny(1);
    train::run(&cfg, &data(2), &out, &quiet(false)).unwrap();
    let mut wide = cfg.clone();
    if let ModelConfig::A(m) = &mut wide.model {
        m.dim = 48;
    }
    wide.init_from = Some(out.clone());
    let err = train::run(&wide, &data(2), &scratch("wide"), &quiet(false))
        .unwrap_err()
        .to_string();
    assert!(err.contains("another shape"), "{err}");

    let mut no_head = tiny(1);
    no_head.objective = Objective::Pretrain;
    no_head.data.rbt_view = true;
    assert!(
        no_head
            .validate()
            .unwrap_err()
            .to_string()
            .contains("projector")
    );
    let mut no_view = tiny(1).into_pretraining(Projector::MeanVar).unwrap();
    no_view.data.rbt_view = false;
    assert!(
        no_view
            .validate()
            .unwrap_err()
            .to_string()
            .contains("rbt_view")
    );
    assert!(
        TrainConfig::tra_dec_b()
            .into_pretraining(Projector::MeanVar)
            .is_err()
    );
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn paper_pretraining_presets_carry_the_paper_heads() {
    let _rng = model::seeded_rng::exclusive();
    for (name, head) in PRETRAIN_METHODS {
        let c = TrainConfig::preset(&format!("pretrain-{name}")).unwrap();
        let ModelConfig::A(m) = &c.model else {
            panic!()
        };
        assert_eq!(m.projector, head);
        assert_eq!(c.objective, Objective::Pretrain);
        let text = c.to_toml().unwrap();
        assert_eq!(TrainConfig::from_toml(&text).unwrap(), c, "{name}");
    }
    assert_eq!(
        TrainConfig::preset("finetune-a")
            .unwrap()
            .data
            .train_fraction,
        0.125
    );
}

#[test]
fn training_fraction_is_a_nested_scene_subset_and_view_b_moves_real_tokens_only() {
    let _rng = model::seeded_rng::exclusive();
    let cfg = tiny(1).data;
    let world = synth::SynthConfig::default();
    let (all, _) = synthetic_rows(&world, 9, 0, 40, &cfg).unwrap();
    let scenes = |rows: &[features::stream::ABatch]| {
        let mut s: Vec<String> = rows.iter().map(|r| r.scenario_id[0].clone()).collect();
        s.dedup();
        s
    };
    let all_scenes = scenes(&all);
    let pick = |f: f64| -> Vec<String> {
        all_scenes
            .iter()
            .filter(|s| features::subset::in_scene_subset(s, f))
            .cloned()
            .collect()
    };
    let (eighth, half) = (pick(0.125), pick(0.5));
    assert!(!eighth.is_empty() && eighth.len() < half.len() && half.len() < all_scenes.len());
    assert!(eighth.iter().all(|s| half.contains(s)));

    // view B: a rotation of at most 10 degrees about the target plus at most 1 m per axis
    let refs: Vec<&features::stream::ABatch> = all.iter().take(8).collect();
    let mut b = features::stream::ABatch::concat(&refs);
    add_view_b(&mut b, 1, 0);
    let vb = b.env_pos_b.clone().unwrap();
    let mut moved = 0;
    for t in 0..b.size * b.max_len {
        let (x, y) = (b.env_pos[2 * t] as f64, b.env_pos[2 * t + 1] as f64);
        let (u, v) = (vb[2 * t] as f64, vb[2 * t + 1] as f64);
        if !b.env_mask[t] {
            assert_eq!((x, y), (u, v), "padding must stay");
            continue;
        }
        let r = (x * x + y * y).sqrt();
        let bound = 2.0 * r * (5f64.to_radians()).sin() + 2f64.sqrt() + 1e-3;
        assert!(((u - x).powi(2) + (v - y).powi(2)).sqrt() <= bound);
        moved += usize::from((u, v) != (x, y));
    }
    assert!(moved > 0);
    let mut again = features::stream::ABatch::concat(&refs);
    add_view_b(&mut again, 1, 0);
    assert_eq!(
        again.env_pos_b, b.env_pos_b,
        "same seed and epoch, same view"
    );
    add_view_b(&mut again, 1, 1);
    assert_ne!(again.env_pos_b, b.env_pos_b, "a new epoch draws new views");
}

#[test]
fn the_baseline_trains_pretrains_with_each_comparison_method_and_fine_tunes() {
    let _rng = model::seeded_rng::exclusive();
    use model::baseline::{BaselineConfig, BaselinePretrain};
    let mut base = tiny(4);
    let mut b = BaselineConfig::small_baseline();
    b.horizon = 20;
    b.subsampling = 5;
    base.model = ModelConfig::Baseline(b);
    let out = scratch("baseline-motion");
    let s = train::run(&base, &data(3), &out, &quiet(false)).unwrap();
    assert!(s.final_val.unwrap().min_ade.is_finite());
    assert!(matches!(
        load_model(&out, None).unwrap(),
        LoadedModel::Baseline { .. }
    ));
    for m in [
        BaselinePretrain::PreTraM,
        BaselinePretrain::TrajMae,
        BaselinePretrain::GraphDino,
    ] {
        let pre = base.clone().into_baseline_pretraining(m).unwrap();
        let pre_out = scratch(&format!("baseline-pre-{}", m.method_name()));
        let s = train::run(&pre, &data(3), &pre_out, &quiet(false)).unwrap();
        assert!(s.final_val.unwrap().val_loss.is_finite(), "{m:?}");
        let mut ft = pre.clone();
        ft.objective = Objective::Motion;
        ft.data.rbt_view = false;
        ft.init_from = Some(pre_out.clone());
        let ft_out = scratch(&format!("baseline-ft-{}", m.method_name()));
        let s = train::run(&ft, &data(3), &ft_out, &quiet(false)).unwrap();
        assert!(s.final_val.unwrap().min_ade.is_finite(), "{m:?}");
        for d in [pre_out, ft_out] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
    assert!(
        TrainConfig::paper_a()
            .into_baseline_pretraining(BaselinePretrain::PreTraM)
            .is_err()
    );
    let _ = std::fs::remove_dir_all(out);
}
