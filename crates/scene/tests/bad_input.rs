//! Bad input never panics and is never silently skipped: each defect gives a typed error that
//! names the file, the record and its byte offset.

use scene::tfrecord::{RecordWriter, encode_records};
use scene::womd::{self, ScenarioReader};
use scene::*;

/// A small but complete scenario built here (no shared data needed).
fn tiny_scenario(id: &str) -> Scenario {
    let steps = 91;
    let state = |k: usize| ObjectState {
        center_x: 100.0 + k as f64,
        center_y: -50.0,
        center_z: 1.0,
        length: 4.5,
        width: 2.0,
        height: 1.6,
        heading: 0.25,
        velocity_x: 10.0,
        velocity_y: 0.0,
        valid: k % 7 != 3,
    };
    Scenario {
        id: id.to_string(),
        source: SourceFormat::WomdScenario,
        timestamps_seconds: (0..steps).map(|i| i as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks: vec![
            Track {
                id: 7,
                object_type: ObjectType::Vehicle,
                states: (0..steps).map(state).collect(),
                av2: None,
            },
            Track {
                id: 9,
                object_type: ObjectType::Pedestrian,
                states: (0..steps).map(state).collect(),
                av2: None,
            },
        ],
        map_features: vec![
            MapFeature {
                id: 1,
                kind: MapFeatureKind::Lane(LaneCenter {
                    speed_limit_mph: 25.0,
                    lane_type: LaneType::SurfaceStreet,
                    polyline: vec![MapPoint::new(0.0, 0.0, 0.0), MapPoint::new(10.0, 0.0, 0.0)],
                    exit_lanes: vec![2],
                    ..LaneCenter::default()
                }),
            },
            MapFeature {
                id: 2,
                kind: MapFeatureKind::Crosswalk(vec![
                    MapPoint::new(0.0, 0.0, 0.0),
                    MapPoint::new(1.0, 0.0, 0.0),
                    MapPoint::new(1.0, 1.0, 0.0),
                ]),
            },
            MapFeature {
                id: 3,
                kind: MapFeatureKind::StopSign(StopSign {
                    lanes: vec![1],
                    position: MapPoint::new(10.0, 2.0, 0.0),
                }),
            },
        ],
        dynamic_map_states: (0..steps)
            .map(|_| DynamicMapState {
                lane_states: vec![TrafficSignalLaneState {
                    lane: 1,
                    state: SignalState::Go,
                    stop_point: MapPoint::new(10.0, 0.0, 0.0),
                }],
            })
            .collect(),
        sdc_track_index: Some(0),
        objects_of_interest: vec![9],
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 1,
            difficulty: Difficulty::Level2,
        }],
        av2: None,
    }
}

fn write_file(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let dir = testdata::temp_dir("bad-input");
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn shard_bytes(scenarios: &[Scenario]) -> Vec<u8> {
    let payloads: Vec<Vec<u8>> = scenarios.iter().map(womd::encode_scenario).collect();
    encode_records(payloads.iter().map(|p| p.as_slice()))
}

fn first_error(path: &std::path::Path) -> SceneError {
    match womd::read_scenarios(path) {
        Err(e) => e,
        Ok(v) => panic!("expected an error, read {} scenarios", v.len()),
    }
}

#[test]
fn generated_scenario_round_trips() {
    let scenarios = vec![tiny_scenario("a"), tiny_scenario("b")];
    let path = write_file("ok.tfrecord", &shard_bytes(&scenarios));
    assert_eq!(womd::read_scenarios(&path).unwrap(), scenarios);
}

#[test]
fn empty_file() {
    let path = write_file("empty.tfrecord", b"");
    let e = first_error(&path);
    assert!(matches!(e, SceneError::EmptyFile { .. }), "{e}");
    assert!(e.to_string().contains("empty.tfrecord"));
}

#[test]
fn truncated_record_names_record_and_offset() {
    let bytes = shard_bytes(&[tiny_scenario("a"), tiny_scenario("b")]);
    let path = write_file("trunc.tfrecord", &bytes[..bytes.len() - 100]);
    let mut reader = ScenarioReader::open(&path).unwrap();
    assert!(reader.next().unwrap().is_ok());
    let e = reader.next().unwrap().unwrap_err();
    let second_offset = (bytes.len() / 2) as u64;
    match &e {
        SceneError::Truncated { record, offset, .. } => {
            assert_eq!(*record, 1);
            assert_eq!(*offset, second_offset);
        }
        other => panic!("expected Truncated, got {other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("trunc.tfrecord") && msg.contains("record 1"),
        "{msg}"
    );
    assert!(reader.next().is_none());
}

#[test]
fn bad_length_crc() {
    let mut bytes = shard_bytes(&[tiny_scenario("a")]);
    bytes[9] ^= 0x40;
    let e = first_error(&write_file("lencrc.tfrecord", &bytes));
    assert!(
        matches!(
            e,
            SceneError::LengthCrc {
                record: 0,
                offset: 0,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn bad_data_crc() {
    let mut bytes = shard_bytes(&[tiny_scenario("a")]);
    let n = bytes.len();
    bytes[n - 1] ^= 0x01;
    let e = first_error(&write_file("datacrc.tfrecord", &bytes));
    assert!(matches!(e, SceneError::DataCrc { record: 0, .. }), "{e}");
}

#[test]
fn garbage_bytes() {
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
        .collect();
    let e = first_error(&write_file("garbage.tfrecord", &garbage));
    assert!(matches!(e, SceneError::LengthCrc { .. }), "{e}");
}

#[test]
fn well_framed_record_that_is_not_a_scenario() {
    // Invalid protobuf (a field with wire type 7).
    let bytes = encode_records([&[0x0fu8, 0xff, 0xff][..]]);
    let e = first_error(&write_file("notproto.tfrecord", &bytes));
    assert!(matches!(e, SceneError::Decode { record: 0, .. }), "{e}");
    // Valid protobuf, but not a Scenario (no id, no timestamps).
    let bytes = encode_records([&[0x08u8, 0x01][..]]);
    let e = first_error(&write_file("notscenario.tfrecord", &bytes));
    assert!(matches!(e, SceneError::Decode { .. }), "{e}");
}

#[test]
fn scenario_with_out_of_range_index_or_enum() {
    let mut p = womd::scenario_to_proto(&tiny_scenario("x"));
    p.tracks_to_predict[0].track_index = Some(99);
    let bytes = encode_records([prost::Message::encode_to_vec(&p).as_slice()]);
    let e = first_error(&write_file("badindex.tfrecord", &bytes));
    let msg = e.to_string();
    assert!(matches!(e, SceneError::BadRecord { .. }), "{msg}");
    assert!(msg.contains("tracks_to_predict[0].track_index 99"), "{msg}");

    let mut p = womd::scenario_to_proto(&tiny_scenario("x"));
    p.tracks[1].object_type = Some(17);
    let bytes = encode_records([prost::Message::encode_to_vec(&p).as_slice()]);
    let msg = first_error(&write_file("badenum.tfrecord", &bytes)).to_string();
    assert!(msg.contains("tracks[1] (id 9).object_type"), "{msg}");
}

#[test]
fn nan_and_inf_coordinates_are_rejected() {
    for (what, value) in [("NaN", f64::NAN), ("Inf", f64::INFINITY)] {
        let mut p = womd::scenario_to_proto(&tiny_scenario("x"));
        p.tracks[0].states[5].center_x = Some(value);
        let bytes = encode_records([prost::Message::encode_to_vec(&p).as_slice()]);
        let msg = first_error(&write_file("nan.tfrecord", &bytes)).to_string();
        assert!(msg.contains("step 5: center_x"), "{what}: {msg}");

        let mut p = womd::scenario_to_proto(&tiny_scenario("x"));
        if let Some(womd::proto::FeatureData::Lane(l)) = &mut p.map_features[0].feature_data {
            l.polyline[1].y = Some(value);
        }
        let bytes = encode_records([prost::Message::encode_to_vec(&p).as_slice()]);
        let msg = first_error(&write_file("nanmap.tfrecord", &bytes)).to_string();
        assert!(
            msg.contains("map feature 0 (id 1, lane) point 1"),
            "{what}: {msg}"
        );
    }
    // The writer refuses to write such a scene too.
    let mut s = tiny_scenario("x");
    s.tracks[1].states[0].heading = f64::NAN;
    let dir = testdata::temp_dir("nan-write");
    assert!(womd::write_scenarios(dir.join("x.tfrecord"), &[s]).is_err());
}

#[test]
fn skip_corrupt_skips_and_counts_undecodable_records() {
    let good = womd::encode_scenario(&tiny_scenario("good"));
    let bytes = encode_records([good.as_slice(), &[0x0f, 0xff][..], good.as_slice()]);
    let path = write_file("mixed.tfrecord", &bytes);
    assert!(womd::read_scenarios(&path).is_err());
    let mut reader = ScenarioReader::open(&path).unwrap().skip_corrupt(true);
    let ok: Vec<_> = reader.by_ref().collect::<Result<_>>().unwrap();
    assert_eq!(ok.len(), 2);
    assert_eq!(reader.skipped(), 1);
}

#[test]
fn tf_example_file_read_as_scenarios_is_a_clear_error() {
    let path = testdata::require_shared!("data/womd/motion_data_one_example.tfrecord");
    let msg = first_error(&path).to_string();
    assert!(msg.contains("tf.Example"), "{msg}");
}

#[test]
fn shard_stream_reads_many_files_in_order() {
    let dir = testdata::temp_dir("shards");
    let mut all = Vec::new();
    for k in 0..3 {
        let scenarios = vec![
            tiny_scenario(&format!("s{k}a")),
            tiny_scenario(&format!("s{k}b")),
        ];
        let mut w = RecordWriter::create(dir.join(format!("train.tfrecord-0000{k}"))).unwrap();
        for s in &scenarios {
            w.write(&womd::encode_scenario(s)).unwrap();
        }
        w.finish().unwrap();
        all.extend(scenarios);
    }
    let shards = scene::inputs::expand(&[dir.join("train.tfrecord-*")]).unwrap();
    let read: Vec<_> = womd::ShardStream::new(shards)
        .collect::<Result<_>>()
        .unwrap();
    assert_eq!(read, all);
}
