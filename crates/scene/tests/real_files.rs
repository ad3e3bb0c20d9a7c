//! Decoding the real WOMD files in `../shared/data/womd` (facts from docs/womd-format.md).

use prost::Message;
use scene::tfrecord::RecordReader;
use scene::womd::{self, proto, tf_example};
use scene::{Difficulty, MapFeatureType, ObjectType, summary::SceneSummary};

#[test]
fn motion_data_one_scenario_facts() {
    let path = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let scenarios = womd::read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    let s = &scenarios[0];
    assert_eq!(s.id, "637f20cafde22ff8");
    assert_eq!(s.num_steps(), 91);
    assert_eq!(s.timestamps_seconds[0], 0.0);
    assert!((s.timestamps_seconds[90] - 9.00004).abs() < 1e-4);
    assert_eq!(s.current_time_index, 10);
    assert_eq!(s.sdc_track_index, Some(82));
    assert_eq!(s.tracks.len(), 83);
    let count = |t| s.tracks.iter().filter(|x| x.object_type == t).count();
    assert_eq!(count(ObjectType::Vehicle), 70);
    assert_eq!(count(ObjectType::Pedestrian), 10);
    assert_eq!(count(ObjectType::Cyclist), 3);
    let mut sum = SceneSummary::default();
    sum.add(s);
    assert!(
        (sum.valid_share() - 0.608).abs() < 0.0005,
        "{}",
        sum.valid_share()
    );
    let ttp: Vec<_> = s
        .tracks_to_predict
        .iter()
        .map(|r| (r.track_index, r.difficulty))
        .collect();
    assert_eq!(
        ttp,
        vec![
            (72, Difficulty::Level1),
            (43, Difficulty::Level1),
            (42, Difficulty::Level2)
        ]
    );
    assert_eq!(s.map_features.len(), 301);
    let by = |t: MapFeatureType| {
        s.map_features
            .iter()
            .filter(|f| f.kind.feature_type() == t)
            .count()
    };
    assert_eq!(by(MapFeatureType::Lane), 199);
    assert_eq!(by(MapFeatureType::RoadLine), 59);
    assert_eq!(by(MapFeatureType::RoadEdge), 28);
    assert_eq!(by(MapFeatureType::StopSign), 8);
    assert_eq!(by(MapFeatureType::Crosswalk), 4);
    assert_eq!(by(MapFeatureType::SpeedBump), 3);
    // Polyline points of lanes, road lines and road edges (polygons and stop signs excluded).
    let polyline_points: usize = s
        .map_features
        .iter()
        .filter(|f| {
            matches!(
                f.kind.feature_type(),
                MapFeatureType::Lane | MapFeatureType::RoadLine | MapFeatureType::RoadEdge
            )
        })
        .map(|f| f.kind.points().len())
        .sum();
    assert_eq!(polyline_points, 19_596);
    assert_eq!(s.dynamic_map_states.len(), 91);
    assert!(
        s.dynamic_map_states
            .iter()
            .all(|d| d.lane_states.len() == 12)
    );
}

#[test]
fn re_encoding_reproduces_the_record_bytes() {
    let path = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let record = RecordReader::open(&path).unwrap().next().unwrap().unwrap();
    let msg = proto::Scenario::decode(record.data.as_slice()).unwrap();
    let encoded = msg.encode_to_vec();
    let first_diff = encoded.iter().zip(&record.data).position(|(a, b)| a != b);
    assert!(
        first_diff.is_none() && encoded.len() == record.data.len(),
        "re-encoded {} bytes vs {} original, first difference at byte {:?}",
        encoded.len(),
        record.data.len(),
        first_diff
    );
    // Through the scene model, proto -> scene -> proto -> scene is lossless. (The bytes of
    // scene -> proto differ from the original: the scene does not record which proto2 fields
    // were absent, and the writer sets them all.)
    let scene = womd::scenario_from_proto(&msg).unwrap();
    let again = womd::scenario_from_proto(&womd::scenario_to_proto(&scene)).unwrap();
    assert_eq!(again, scene);
}

#[test]
fn womd_scenario_input_facts_and_unknown_field() {
    let path = testdata::require_shared!("data/womd/womd_scenario_input.tfrecord");
    let s = &womd::read_scenarios(&path).unwrap()[0];
    assert_eq!(s.id, "ee519cf571686d19");
    assert_eq!(s.num_steps(), 91);
    assert_eq!(s.tracks.len(), 257);
    let count = |t| s.tracks.iter().filter(|x| x.object_type == t).count();
    assert_eq!(count(ObjectType::Vehicle), 189);
    assert_eq!(count(ObjectType::Pedestrian), 68);
    assert_eq!(s.tracks_to_predict.len(), 4);
    assert!(
        s.tracks_to_predict
            .iter()
            .all(|r| r.difficulty == Difficulty::None)
    );
    assert_eq!(s.objects_of_interest, vec![625, 2694]);
    assert_eq!(s.map_features.len(), 215);
    assert!(
        s.dynamic_map_states
            .iter()
            .all(|d| d.lane_states.is_empty())
    );
}

#[test]
fn tf_example_decodes() {
    let path = testdata::require_shared!("data/womd/motion_data_one_example.tfrecord");
    let examples = tf_example::read_examples(&path).unwrap();
    assert_eq!(examples.len(), 1);
    let ex = &examples[0];
    assert_eq!(ex.scenario_id, "a3bb37c25ce56418");
    assert_eq!(ex.floats("state/id").unwrap().len(), 128);
    assert_eq!(ex.floats("state/past/x").unwrap().len(), 128 * 10);
    assert_eq!(ex.floats("state/future/x").unwrap().len(), 128 * 80);
    assert_eq!(
        ex.floats("roadgraph_samples/xyz").unwrap().len(),
        20_000 * 3
    );
    assert_eq!(ex.ints("roadgraph_samples/id").unwrap().len(), 20_000);
    let s = ex.to_scenario().unwrap();
    assert_eq!(s.tracks.len(), 128);
    assert_eq!(s.num_steps(), 91);
    assert_eq!(s.current_time_index, 10);
    assert_eq!(s.tracks_to_predict.len(), 8);
    assert!(s.sdc_track_index.is_some());
    // 254 polyline ids, all samples valid (fixture README 2.2); runs of equal id and type
    // give at least one feature per id.
    let mut ids: Vec<i64> = s.map_features.iter().map(|f| f.id).collect();
    ids.dedup();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 254);
    // All 20000 samples are valid and this scene has no stop signs (types 2, 3, 6, 7, 11, 12,
    // 15, 16 only), so every sample becomes exactly one polyline point.
    assert!(
        s.map_features
            .iter()
            .all(|f| f.kind.feature_type() != MapFeatureType::StopSign)
    );
    let points: usize = s.map_features.iter().map(|f| f.kind.points().len()).sum();
    assert_eq!(points, 20_000);
}

#[test]
fn round_trip_through_the_writer() {
    let path = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let original = womd::read_scenarios(&path).unwrap();
    let dir = testdata::temp_dir("womd-rt");
    let out = dir.join("rt.tfrecord");
    womd::write_scenarios(&out, &original).unwrap();
    let back = womd::read_scenarios(&out).unwrap();
    assert_eq!(back, original);
}
