//! Predictors on synthetic scenes: world-frame geometry, coverage of the benchmark targets,
//! metrics and submissions that the validator accepts.

use metrics::MotionMetricsConfig;
use metrics::submission::womd_file::{SubmissionHeader, read_submission};
use metrics::validate::{ScenarioRequirements, validate};
use model::{ModelAConfig, RedMotionA};
use predict::evaluate::{Evaluation, benchmark_targets_of, evaluate};
use predict::submission::write_submission;
use predict::{ConstantVelocity, ModelAPredictor, Predictor};
use scene::Scenario;

fn scenes(n: u64) -> Vec<Scenario> {
    let cfg = synth::SynthConfig::default();
    (0..n)
        .map(|i| synth::generate_scenario(&cfg, 7, i).expect("synthetic scene"))
        .collect()
}

fn small_model(horizon: usize, subsampling: usize) -> RedMotionA {
    let mut c = ModelAConfig::small_a();
    c.horizon = horizon;
    c.subsampling = subsampling;
    c.projector = model::Projector::None;
    // Initialisation draws from the process-wide RNG: not while another test holds a seeded
    // section (`sixteen_proposals_are_reduced_to_six_by_nms` builds two networks from one seed).
    let _rng = model::seeded_rng::exclusive();
    RedMotionA::new(&c, &model::cpu()).expect("model")
}

/// A variant-B network, built outside other tests' seeded sections (see [`small_model`]).
fn model_b(c: &model::ModelBConfig) -> model::RedMotionB {
    let _rng = model::seeded_rng::exclusive();
    model::RedMotionB::new(c, &model::cpu()).expect("model B")
}

/// A header with every field the validator requires; the parameter count is `p`'s.
fn header(p: &dyn Predictor) -> SubmissionHeader {
    SubmissionHeader {
        account_name: "test@example.invalid".into(),
        unique_method_name: "test".into(),
        authors: vec!["redmotion tests".into()],
        affiliation: "redmotion".into(),
        num_model_parameters: metrics::validate::format_parameter_count(
            p.num_parameters().unwrap_or(0),
        ),
        ..Default::default()
    }
}

#[test]
fn constant_velocity_extrapolates_the_current_velocity() {
    let s = &scenes(1)[0];
    let targets = benchmark_targets_of(std::slice::from_ref(s)).unwrap();
    assert!(!targets[0].is_empty(), "synthetic scenes have targets");
    let f = ConstantVelocity::default()
        .predict(std::slice::from_ref(s), &targets)
        .unwrap();
    assert_eq!(f[0].agents.len(), targets[0].len());
    for a in &f[0].agents {
        let st = &s.tracks[a.target.track_index].states[s.current_time_index];
        assert!(st.valid);
        assert_eq!(a.modes.len(), 1);
        let xy = &a.modes[0].xy;
        assert_eq!(xy.len(), 80);
        // 8 s at the current velocity.
        let want = [
            st.center_x + 8.0 * st.velocity_x,
            st.center_y + 8.0 * st.velocity_y,
        ];
        assert!((xy[79][0] - want[0]).abs() < 1e-6 && (xy[79][1] - want[1]).abs() < 1e-6);
    }
}

#[test]
fn constant_velocity_is_exact_on_a_straight_constant_speed_track() {
    let mut s = scenes(1).remove(0);
    // One target moving straight at constant velocity: CV's error is float32 rounding only.
    s.tracks_to_predict.truncate(1);
    let t = s.tracks_to_predict[0].track_index;
    for (i, st) in s.tracks[t].states.iter_mut().enumerate() {
        st.center_x = 100.0 + 0.8 * i as f64;
        st.center_y = -20.0 + 0.3 * i as f64;
        st.velocity_x = 8.0;
        st.velocity_y = 3.0;
        st.valid = true;
    }
    let cfg = MotionMetricsConfig::challenge();
    let (eval, _) = evaluate(
        &ConstantVelocity::default(),
        &[s.clone()],
        &cfg,
        &mut |_| {},
    )
    .unwrap();
    let Evaluation::Womd(r) = eval else {
        panic!("WOMD scene")
    };
    assert_eq!(r.counts.predicted_objects, 1);
    let evaluated: Vec<_> = r.breakdowns.iter().filter_map(|b| b.metrics).collect();
    assert_eq!(
        evaluated.len(),
        3,
        "one object type x 3 horizons:\n{}",
        r.to_table()
    );
    for m in evaluated {
        assert!(
            m.min_ade < 1e-4 && m.min_fde < 1e-4 && m.miss_rate == 0.0,
            "{m:?}"
        );
    }
}

/// A network with 16 proposals (the paper's appendix) gives the 6 the challenge takes: by MTR
/// NMS on the end points (2.5 m), or the top 6 with `nms_dist_m = 0`. With a distance that
/// covers everything, NMS takes the best one and then the others in score order: the top 6.
#[test]
fn sixteen_proposals_are_reduced_to_six_by_nms() {
    let scenes = scenes(1);
    let targets = benchmark_targets_of(&scenes).unwrap();
    let confidences = |nms_dist_m: f64| -> Vec<Vec<f32>> {
        // The same seed, so the same weights for every distance.
        let _rng = model::seeded_rng::exclusive();
        model::cpu().seed(3);
        let mut c = ModelAConfig::small_a();
        c.horizon = 80;
        c.subsampling = 5;
        c.projector = model::Projector::None;
        c.proposals = 16;
        c.nms_dist_m = nms_dist_m;
        let p = ModelAPredictor::new(
            RedMotionA::new(&c, &model::cpu()).unwrap(),
            features::a::tokens::TokenOptions {
                max_len: 256,
                ..Default::default()
            },
            8,
            model::cpu(),
        );
        let f = p.predict(&scenes, &targets).unwrap();
        f[0].agents
            .iter()
            .filter(|a| a.modes.len() > 1)
            .map(|a| {
                assert_eq!(a.modes.len(), 6);
                assert!(
                    a.modes
                        .windows(2)
                        .all(|w| w[0].confidence >= w[1].confidence)
                );
                a.modes.iter().map(|m| m.confidence).collect()
            })
            .collect()
    };
    let top = confidences(0.0);
    let nms = confidences(2.5);
    let everything = confidences(1e9);
    assert!(!top.is_empty());
    assert_eq!(everything, top);
    // An untrained network's end points lie close together, so 2.5 m covers
    // all of them (and NMS = top-k); at a distance between their spacings, NMS keeps other
    // proposals than the top 6.
    let spread: Vec<f64> = [0.3, 0.1, 0.03, 0.01, 0.003].into();
    let differs = spread.iter().find(|&&d| confidences(d) != top);
    assert!(
        differs.is_some(),
        "NMS changed nothing at any of {spread:?} m"
    );
    for (n, t) in nms.iter().zip(&top) {
        assert_eq!(n[0], t[0], "the most confident proposal is always kept");
        let (sn, st): (f32, f32) = (n.iter().sum(), t.iter().sum());
        assert!(sn <= st + 1e-6, "top-k keeps the most confidence");
    }
}

#[test]
fn model_a_forecasts_every_target_in_the_world_frame() {
    let scenes = scenes(2);
    let targets = benchmark_targets_of(&scenes).unwrap();
    let p = ModelAPredictor::new(
        small_model(80, 5),
        features::a::tokens::TokenOptions {
            max_len: 256,
            ..Default::default()
        },
        8,
        model::cpu(),
    );
    let f = p.predict(&scenes, &targets).unwrap();
    assert_eq!(f.len(), 2);
    for (s, (fs, ts)) in scenes.iter().zip(f.iter().zip(&targets)) {
        assert_eq!(fs.scenario_id, s.id);
        assert_eq!(fs.agents.len(), ts.len());
        for a in &fs.agents {
            let track = &s.tracks[a.target.track_index];
            let usable = track.states[s.current_time_index].valid
                && matches!(
                    track.object_type,
                    scene::ObjectType::Vehicle
                        | scene::ObjectType::Pedestrian
                        | scene::ObjectType::Cyclist
                );
            // K = 3 modes from the network; one constant-velocity mode for a fallback.
            assert_eq!(a.modes.len(), if usable { 3 } else { 1 });
            let sum: f32 = a.modes.iter().map(|m| m.confidence).sum();
            assert!(
                (sum - 1.0).abs() < 1e-4 || a.modes.len() == 1,
                "softmax sums to 1"
            );
            assert!(
                a.modes
                    .windows(2)
                    .all(|w| w[0].confidence >= w[1].confidence)
            );
            // An untrained network predicts near the agent: its first step is within a
            // few tens of metres of the current position (world frame, not agent frame).
            let st = &s.tracks[a.target.track_index].states[s.current_time_index];
            let d = (a.modes[0].xy[0][0] - st.center_x).hypot(a.modes[0].xy[0][1] - st.center_y);
            assert!(d < 50.0, "first step {d} m from the agent");
            assert!(a.modes.iter().all(|m| m.xy.len() == 80));
        }
    }
}

#[test]
fn submissions_of_both_predictors_pass_the_validator() {
    let scenes = scenes(3);
    let cfg = MotionMetricsConfig::challenge();
    let dir = testdata::temp_dir("predict-submission");
    let model = ModelAPredictor::new(
        small_model(80, 10),
        features::a::tokens::TokenOptions {
            max_len: 128,
            ..Default::default()
        },
        16,
        model::cpu(),
    );
    let predictors: [&dyn Predictor; 2] = [&ConstantVelocity::default(), &model];
    let requirements: Vec<ScenarioRequirements> = scenes
        .iter()
        .map(ScenarioRequirements::from_scenario)
        .collect();
    for p in predictors {
        let (eval, forecasts) = evaluate(p, &scenes, &cfg, &mut |_| {}).unwrap();
        assert!(
            eval.min_ade().is_finite() && eval.min_ade() > 0.0,
            "{}",
            p.name()
        );
        for name in ["sub.binproto", "sub.tar.gz"] {
            let path = dir.join(format!("{}-{name}", p.name()));
            write_submission(&path, &scenes, &forecasts, &header(p), &cfg).unwrap();
            let loaded = read_submission(&path).unwrap();
            let report = validate(
                &cfg,
                &requirements,
                &loaded.submission,
                &loaded.shards_with_other_header,
            );
            assert_eq!(
                report.errors().count(),
                0,
                "{} {name}: {report:?}",
                p.name()
            );
            // The file evaluates to the same numbers as the in-memory forecasts.
            let from_file = metrics::evaluate::evaluate_predictions(
                &cfg,
                &scenes,
                &metrics::submission::womd_file::predictions_from_submission(&loaded.submission)
                    .unwrap(),
            )
            .unwrap();
            assert!((from_file.mean.min_ade - eval.min_ade()).abs() < 1e-9);
        }
    }
}

#[test]
fn av2_scenes_evaluate_with_the_av2_metrics_and_write_parquet() {
    let cfg = synth::SynthConfig::default();
    let dir = testdata::temp_dir("predict-av2");
    synth::write_dataset(&cfg, &dir, 2, 3, synth::OutputFormat::Av2, 1, |_| {}).unwrap();
    let scenes: Vec<Scenario> = av2_dirs(&dir)
        .iter()
        .map(|d| av2::read_scenario_dir(d).unwrap())
        .collect();
    assert_eq!(scenes.len(), 2);
    check_av2(&scenes, &dir);
}

fn av2_dirs(root: &std::path::Path) -> Vec<std::path::PathBuf> {
    av2::find_scenario_dirs(&[root.to_path_buf()]).unwrap()
}

fn check_av2(scenes: &[Scenario], dir: &std::path::Path) {
    let cfg = MotionMetricsConfig::challenge();
    let (eval, forecasts) =
        evaluate(&ConstantVelocity::default(), scenes, &cfg, &mut |_| {}).unwrap();
    let Evaluation::Av2(r) = &eval else {
        panic!("AV2 scenes give AV2 metrics")
    };
    assert_eq!(r.per_scenario.len(), scenes.len());
    assert!(eval.min_ade().is_finite());
    let path = dir.join("av2.parquet");
    write_submission(
        &path,
        scenes,
        &forecasts,
        &header(&ConstantVelocity::default()),
        &cfg,
    )
    .unwrap();
    let rows = metrics::submission::av2_parquet::read_av2_submission(&path).unwrap();
    assert_eq!(rows.len(), scenes.len());
    assert!(rows.iter().all(|r| r.predicted_trajectory_x.len() == 60));
}

#[test]
fn model_b_forecasts_every_target_and_its_submission_validates() {
    let scenes = scenes(2);
    let cfg = MotionMetricsConfig::challenge();
    let mut c = model::ModelBConfig::small_b();
    c.horizon = 80;
    let net = model_b(&c);
    let p = predict::ModelBPredictor::new(net, 2, true, model::cpu());
    let targets = benchmark_targets_of(&scenes).unwrap();
    let f = p.predict(&scenes, &targets).unwrap();
    for ((s, fs), ts) in scenes.iter().zip(&f).zip(&targets) {
        assert_eq!(fs.agents.len(), ts.len());
        for a in &fs.agents {
            assert!(a.modes.iter().all(|m| m.xy.len() == 80));
            // MPA rescoring keeps a distribution over the modes.
            let sum: f32 = a.modes.iter().map(|m| m.confidence).sum();
            assert!((sum - 1.0).abs() < 1e-3, "{sum}");
            // World frame: the first step lies near the agent's current position.
            let st = &s.tracks[a.target.track_index].states[s.current_time_index];
            let d = (a.modes[0].xy[0][0] - st.center_x).hypot(a.modes[0].xy[0][1] - st.center_y);
            assert!(d < 50.0, "first step {d} m from the agent");
        }
    }
    // WOMD synthetic scenes have at most 8 tracks to predict, all valid now: no fallback.
    assert_eq!(p.fallbacks(), 0);
    let dir = testdata::temp_dir("predict-b");
    let path = dir.join("b.binproto");
    write_submission(&path, &scenes, &f, &header(&p), &cfg).unwrap();
    let loaded = read_submission(&path).unwrap();
    let requirements: Vec<ScenarioRequirements> = scenes
        .iter()
        .map(ScenarioRequirements::from_scenario)
        .collect();
    let report = validate(
        &cfg,
        &requirements,
        &loaded.submission,
        &loaded.shards_with_other_header,
    );
    assert_eq!(report.errors().count(), 0, "{report:?}");
}

/// Variant B with 8 proposals: reduced to 6 by NMS before MPA rescoring, so every forecast
/// has 6 modes whose rescored confidences still sum to 1.
#[test]
fn model_b_with_eight_proposals_forecasts_six_modes() {
    let scenes = scenes(1);
    let mut c = model::ModelBConfig::small_b();
    c.horizon = 80;
    c.proposals = 8;
    let net = model_b(&c);
    let p = predict::ModelBPredictor::new(net, 2, true, model::cpu());
    let targets = benchmark_targets_of(&scenes).unwrap();
    let f = p.predict(&scenes, &targets).unwrap();
    assert!(!f[0].agents.is_empty());
    for a in &f[0].agents {
        assert_eq!(a.modes.len(), 6);
        let sum: f32 = a.modes.iter().map(|m| m.confidence).sum();
        assert!((sum - 1.0).abs() < 1e-3, "{sum}");
    }
}

/// Training-time validation's constant-velocity line (from the variant-A batch: the target's
/// velocity in its frame) is the predictors' constant-velocity forecast seen in that frame.
#[test]
fn validation_and_the_predictor_share_one_constant_velocity_baseline() {
    use features::a::example::ExampleArrays;
    use features::a::sample::{AOptions, a_samples};
    use features::kinematics::CurrentMotion;
    use features::stream::ABatch;

    let mut checked = 0;
    for s in scenes(3) {
        let ex = ExampleArrays::from_scenario(&s).unwrap();
        for sample in a_samples(&ex, &AOptions::default()).unwrap() {
            let b = ABatch::of_sample(&sample, 64);
            let in_frame = CurrentMotion {
                position: [0.0, 0.0],
                velocity: [b.ego_velocity[0] as f64, b.ego_velocity[1] as f64],
                heading: 0.0,
                lead_steps: 0,
            }
            .constant_velocity(80, 0.1);
            let track_index = s
                .tracks
                .iter()
                .position(|t| t.id as f32 == sample.stage1.object_id)
                .unwrap();
            let target = predict::Target {
                track_index,
                object_id: s.tracks[track_index].id,
            };
            let world = ConstantVelocity::default().forecast(&s, target).unwrap();
            let frame = sample.stage1.frame;
            for (p, q) in world.modes[0].xy.iter().zip(&in_frame) {
                let local = frame.to_local_f64([p[0] as f32, p[1] as f32]);
                // float32 speed, direction and frame: well under a millimetre over 8 s
                assert!(
                    (local[0] - q[0]).abs() < 1e-3 && (local[1] - q[1]).abs() < 1e-3,
                    "{local:?} vs {q:?}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 10, "{checked} samples");
}

#[test]
fn the_kinematic_baseline_predicts_six_manoeuvres_scored_by_their_priors() {
    let scenes = scenes(2);
    let targets = benchmark_targets_of(&scenes).unwrap();
    let f = predict::KinematicModes::default()
        .predict(&scenes, &targets)
        .unwrap();
    let cv = ConstantVelocity::default()
        .predict(&scenes, &targets)
        .unwrap();
    for (fs, cs) in f.iter().zip(&cv) {
        for (a, c) in fs.agents.iter().zip(&cs.agents) {
            assert_eq!(a.modes.len(), predict::CHALLENGE_MODES);
            let total: f32 = a.modes.iter().map(|m| m.confidence).sum();
            assert!((total - 1.0).abs() < 1e-6);
            assert!(
                a.modes
                    .windows(2)
                    .all(|w| w[0].confidence >= w[1].confidence)
            );
            // The most likely manoeuvre is to keep going.
            assert_eq!(a.modes[0].xy, c.modes[0].xy);
            assert!(a.modes.iter().all(|m| m.xy.len() == 80));
        }
    }
    // Six modes score better than one at K = 6.
    let config = MotionMetricsConfig::challenge();
    let (six, _) = evaluate(
        &predict::KinematicModes::default(),
        &scenes,
        &config,
        &mut |_| {},
    )
    .unwrap();
    let (one, _) = evaluate(&ConstantVelocity::default(), &scenes, &config, &mut |_| {}).unwrap();
    assert!(
        six.min_ade() < one.min_ade(),
        "{} vs {}",
        six.min_ade(),
        one.min_ade()
    );
}
