//! Variant A on hand-built degenerate scenes: no lanes, > 1200 tokens, a target invalid now,
//! unset/other agent types, NaN input; and the Scenario path.

use features::a::example::ExampleArrays;
use features::a::sample::{AOptions, a_samples};
use features::a::tokens::TokenOptions;
use features::a::vectorize::TargetSelection;
use features::error::FeatureError;

/// A scene with `n` agents standing on a line (x = 2 j), all valid, agent 0 to predict, and
/// `lanes` lane-centre polylines of 100 samples each.
fn scene(n: usize, lanes: usize) -> ExampleArrays {
    let mut e = ExampleArrays {
        scenario_id: "synthetic".into(),
        num_agents: n,
        ..Default::default()
    };
    for j in 0..n {
        for t in 0..11 {
            e.x.push(2.0 * j as f32 + 0.1 * t as f32);
            e.y.push(0.0);
            e.speed.push(1.0);
            e.vel_yaw.push(0.0);
            e.bbox_yaw.push(0.0);
            e.valid.push(true);
        }
        e.length.push(4.0);
        e.width.push(2.0);
        e.id.push(j as f32);
        e.object_type.push(1.0);
        e.tracks_to_predict.push(j == 0);
        for t in 0..80 {
            e.future_x.push(1.0 + 0.1 * t as f32);
            e.future_y.push(0.0);
            e.future_valid.push(true);
        }
    }
    for l in 0..lanes {
        for q in 0..100 {
            e.road_x.push(q as f32 * 0.45 - 5.0);
            e.road_y.push(l as f32 * 0.05);
            e.road_id.push(l as i64);
            e.road_type.push(2);
            e.road_valid.push(true);
        }
    }
    e
}

#[test]
fn no_lanes_gives_agent_tokens_only() {
    let s = a_samples(&scene(5, 0), &AOptions::default()).unwrap();
    assert_eq!(s.len(), 1);
    assert_eq!(s[0].env.n_lane, 0);
    assert_eq!(s[0].env.idx, vec![5; 5]);
    assert_eq!(s[0].ego.pos[10], [0.0, 0.0]);
}

#[test]
fn more_than_1200_tokens_is_kept_whole_or_truncated_on_request() {
    // 150 lanes x 12 kept points = 1800 lane tokens.
    let e = scene(3, 150);
    let s = a_samples(&e, &AOptions::default()).unwrap();
    let n = s[0].env.idx.len();
    assert!(n > 1200);
    let padded = s[0].env.padded(1200);
    assert_eq!(padded.idx.len(), n);
    assert!(padded.mask.iter().all(|&m| m));
    let opts = AOptions {
        tokens: TokenOptions {
            truncate_nearest: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let s = a_samples(&e, &opts).unwrap();
    assert_eq!(s[0].env.idx.len(), 1200);
    // The target token (distance 0) survives the truncation.
    assert!(s[0].env.pos.contains(&[0.0, 0.0]));
}

#[test]
fn target_invalid_now_is_no_sample_or_an_error_when_requested() {
    let mut e = scene(3, 1);
    e.valid[10] = false; // agent 0, current step
    // WOMD fills the current box of an invalid state with -1.
    e.length[0] = -1.0;
    e.width[0] = -1.0;
    assert!(a_samples(&e, &AOptions::default()).unwrap().is_empty());
    let opts = AOptions {
        targets: TargetSelection::Slots(vec![0]),
        ..Default::default()
    };
    assert!(matches!(
        a_samples(&e, &opts),
        Err(FeatureError::NoSample { .. })
    ));
    // All-valid selection takes the other two agents.
    let opts = AOptions {
        targets: TargetSelection::AllValidNow,
        ..Default::default()
    };
    let s = a_samples(&e, &opts).unwrap();
    assert_eq!(
        s.iter().map(|s| s.stage1.slot).collect::<Vec<_>>(),
        vec![1, 2]
    );
    // Agent 0 is invalid now: length/width -1 in its rows, so no agent token for it.
    assert_eq!(s[0].env.n_agent, 2);
}

#[test]
fn unset_and_other_types_collide_with_lane_types() {
    let mut e = scene(3, 0);
    e.object_type[1] = 0.0;
    e.object_type[2] = 4.0;
    let s = a_samples(&e, &AOptions::default()).unwrap();
    assert_eq!(s[0].env.idx, vec![5, 1, 1]);
    e.object_type[0] = 0.0;
    let s = a_samples(&e, &AOptions::default()).unwrap();
    assert_eq!(s[0].ego.idx, [-3; 11]);
    e.object_type[0] = 7.0;
    assert!(matches!(
        a_samples(&e, &AOptions::default()),
        Err(FeatureError::BadValue { .. })
    ));
}

#[test]
fn nan_input_is_an_error_not_a_panic() {
    let mut e = scene(2, 1);
    e.x[13] = f32::NAN;
    assert!(matches!(
        a_samples(&e, &AOptions::default()),
        Err(FeatureError::BadValue { .. })
    ));
    let mut e = scene(2, 1);
    e.road_y[3] = f32::INFINITY;
    assert!(matches!(
        a_samples(&e, &AOptions::default()),
        Err(FeatureError::BadValue { .. })
    ));
    let mut e = scene(2, 1);
    e.road_id.pop();
    assert!(matches!(
        a_samples(&e, &AOptions::default()),
        Err(FeatureError::BadInput { .. })
    ));
}

#[test]
fn scenario_path_gives_the_same_tokens_as_the_example_path() {
    let input = testdata::require_shared!("data/womd/motion_data_one_example.tfrecord");
    let ex = &scene::womd::tf_example::read_examples(&input).unwrap()[0];
    let direct = a_samples(
        &ExampleArrays::from_example(ex).unwrap(),
        &AOptions::default(),
    )
    .unwrap();
    let via = a_samples(
        &ExampleArrays::from_scenario(&ex.to_scenario().unwrap()).unwrap(),
        &AOptions::default(),
    )
    .unwrap();
    assert_eq!(direct.len(), via.len());
    for (a, b) in direct.iter().zip(&via) {
        assert_eq!(a.stage1.object_id, b.stage1.object_id);
        assert_eq!(a.stage1.frame.shift, b.stage1.frame.shift);
        // Agent tokens: same set (speed is recomputed from velocity, so static/dynamic may
        // differ only where WOMD's stored speed disagrees with |v|).
        assert_eq!(a.env.n_agent, b.env.n_agent);
        assert_eq!(&a.env.pos[a.env.n_lane..], &b.env.pos[b.env.n_lane..]);
    }
}
