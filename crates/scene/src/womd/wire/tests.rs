//! The decoder against prost + `scenario_from_proto`: encoded scenes, hand-made wire layouts,
//! the oneof and group rules, rejections, mutated records.

use prost::Message;

use super::cursor::{END_GROUP, FIXED32, FIXED64, LEN, START_GROUP, VARINT};
use super::*;
use crate::womd::locate::RECURSION_LIMIT;
use crate::womd::{proto, scenario_from_proto, scenario_to_proto};

/// The prost path: decode + convert (the reference this decoder must equal).
fn prost_path(bytes: &[u8]) -> Option<Scenario> {
    let msg = proto::Scenario::decode(bytes).ok()?;
    if msg.scenario_id.as_deref().is_none_or(str::is_empty) || msg.timestamps_seconds.is_empty() {
        return None;
    }
    scenario_from_proto(&msg).ok()
}

/// Both paths accept `bytes` and agree.
fn agree(bytes: &[u8]) -> Scenario {
    let fast = decode(bytes).expect("the decoder accepts the record");
    let slow = prost_path(bytes).expect("prost accepts the record");
    assert_eq!(fast, slow);
    fast
}

// Hand encoding of single fields.
fn key(tag: u32, wt: u8, out: &mut Vec<u8>) {
    varint(u64::from(tag << 3 | u32::from(wt)), out);
}
fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}
fn f64_field(tag: u32, v: f64, out: &mut Vec<u8>) {
    key(tag, FIXED64, out);
    out.extend_from_slice(&v.to_le_bytes());
}
fn f32_field(tag: u32, v: f32, out: &mut Vec<u8>) {
    key(tag, FIXED32, out);
    out.extend_from_slice(&v.to_le_bytes());
}
fn int_field(tag: u32, v: i64, out: &mut Vec<u8>) {
    key(tag, VARINT, out);
    varint(v as u64, out);
}
fn len_field(tag: u32, body: &[u8], out: &mut Vec<u8>) {
    key(tag, LEN, out);
    varint(body.len() as u64, out);
    out.extend_from_slice(body);
}

/// A scene with every map feature kind, neighbours, boundaries and signals.
fn rich_scenario() -> Scenario {
    let steps = 91;
    let state = |k: usize, t: usize| ObjectState {
        center_x: 100.0 + k as f64 * 0.7 + t as f64,
        center_y: -50.0 - t as f64,
        center_z: 1.0,
        length: 4.5,
        width: 2.0,
        height: 1.6,
        heading: (0.25f32 * k as f32) as f64,
        velocity_x: 10.0,
        velocity_y: -0.5,
        valid: (k + t) % 7 != 3,
    };
    let pts = |n: usize, y: f64| -> Vec<MapPoint> {
        (0..n)
            .map(|i| MapPoint::new(i as f64, y, 0.1 * i as f64))
            .collect()
    };
    let boundary = BoundarySegment {
        lane_start_index: 1,
        lane_end_index: 5,
        boundary_feature_id: 4,
        boundary_type: RoadLineType::SolidDoubleYellow,
    };
    Scenario {
        id: "rich".into(),
        source: SourceFormat::WomdScenario,
        timestamps_seconds: (0..steps).map(|i| i as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks: (0..3)
            .map(|t| Track {
                id: 7 + t as i32,
                object_type: ObjectType::ALL[t + 1],
                states: (0..steps).map(|k| state(k, t)).collect(),
                av2: None,
            })
            .collect(),
        map_features: vec![
            MapFeature {
                id: 1,
                kind: MapFeatureKind::Lane(LaneCenter {
                    speed_limit_mph: 25.0,
                    lane_type: LaneType::SurfaceStreet,
                    interpolating: true,
                    polyline: pts(30, 0.0),
                    entry_lanes: vec![3, -2],
                    exit_lanes: vec![2],
                    left_boundaries: vec![boundary],
                    right_boundaries: vec![boundary, boundary],
                    left_neighbors: vec![LaneNeighbor {
                        feature_id: 2,
                        self_start_index: 0,
                        self_end_index: 9,
                        neighbor_start_index: 1,
                        neighbor_end_index: 8,
                        boundaries: vec![boundary],
                    }],
                    right_neighbors: vec![LaneNeighbor::default()],
                    av2: None,
                }),
            },
            MapFeature {
                id: 4,
                kind: MapFeatureKind::RoadLine(RoadLine {
                    line_type: RoadLineType::BrokenSingleWhite,
                    polyline: pts(5, 3.0),
                }),
            },
            MapFeature {
                id: 5,
                kind: MapFeatureKind::RoadEdge(RoadEdge {
                    edge_type: RoadEdgeType::Median,
                    polyline: pts(7, -3.0),
                }),
            },
            MapFeature {
                id: 6,
                kind: MapFeatureKind::StopSign(StopSign {
                    lanes: vec![1],
                    position: MapPoint::new(5.0, 1.0, 0.0),
                }),
            },
            MapFeature {
                id: 8,
                kind: MapFeatureKind::Crosswalk(pts(4, 9.0)),
            },
            MapFeature {
                id: 9,
                kind: MapFeatureKind::SpeedBump(pts(4, 12.0)),
            },
            MapFeature {
                id: 10,
                kind: MapFeatureKind::Driveway(pts(4, 15.0)),
            },
        ],
        dynamic_map_states: (0..steps)
            .map(|k| DynamicMapState {
                lane_states: vec![TrafficSignalLaneState {
                    lane: 1,
                    state: SignalState::ALL_FOR_TEST[k % 9],
                    stop_point: MapPoint::new(9.0, 0.0, 0.0),
                }],
            })
            .collect(),
        sdc_track_index: Some(1),
        objects_of_interest: vec![7, 9],
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 2,
            difficulty: Difficulty::Level2,
        }],
        av2: None,
    }
}

impl SignalState {
    const ALL_FOR_TEST: [SignalState; 9] = [
        SignalState::Unknown,
        SignalState::ArrowStop,
        SignalState::ArrowCaution,
        SignalState::ArrowGo,
        SignalState::Stop,
        SignalState::Caution,
        SignalState::Go,
        SignalState::FlashingStop,
        SignalState::FlashingCaution,
    ];
}

#[test]
fn prost_encoding_decodes_to_the_same_scene() {
    let s = rich_scenario();
    let bytes = scenario_to_proto(&s).encode_to_vec();
    assert_eq!(agree(&bytes), s);
}

#[test]
fn real_records_decode_to_the_same_scene() {
    for f in [
        "data/womd/motion_data_one_scenario.tfrecord",
        "data/womd/womd_scenario_input.tfrecord",
    ] {
        let Some(path) = testdata::shared_file(f) else {
            eprintln!("skipping {f}: shared data not present");
            continue;
        };
        for rec in crate::tfrecord::RecordReader::open(&path).expect("open") {
            agree(&rec.expect("record").data);
        }
    }
}

#[test]
fn other_wire_layouts_decode_as_prost_does() {
    let mut b = Vec::new();
    // Timestamps once packed, then unpacked, and an unknown varint + length field.
    let mut packed = Vec::new();
    for i in 0..12 {
        packed.extend_from_slice(&(i as f64 * 0.1).to_le_bytes());
    }
    len_field(1, &packed, &mut b);
    f64_field(1, 1.2, &mut b);
    int_field(99, 5, &mut b);
    len_field(98, b"ignored", &mut b);
    // One track; states with fields in reverse order, repeated keys (last wins), an
    // unknown field, and a two-byte `valid`.
    let mut track = Vec::new();
    int_field(1, 3, &mut track);
    int_field(2, 2, &mut track);
    for k in 0..13 {
        let mut st = Vec::new();
        match k % 3 {
            0 => {
                int_field(11, 1, &mut st);
                for t in (5..=10).rev() {
                    f32_field(t, t as f32 + 0.5, &mut st);
                }
                for t in (2..=4).rev() {
                    f64_field(t, k as f64 * 1.5 + t as f64, &mut st);
                }
            }
            1 => {
                f64_field(2, 1.0, &mut st);
                f64_field(2, 2.0 + k as f64, &mut st);
                f32_field(8, 0.5, &mut st);
                int_field(77, 1, &mut st);
                int_field(11, 1, &mut st);
            }
            _ => {
                key(11, VARINT, &mut st);
                st.extend_from_slice(&[0x81, 0x00]);
            }
        }
        len_field(3, &st, &mut track);
    }
    len_field(2, &track, &mut b);
    // A lane with points in y, z, x order and a duplicated x; a stop sign whose position
    // comes in two parts (optional messages merge).
    let mut lane = Vec::new();
    int_field(2, 1, &mut lane);
    for i in 0..4 {
        let mut p = Vec::new();
        f64_field(2, 1.0, &mut p);
        f64_field(3, 0.5, &mut p);
        f64_field(1, i as f64, &mut p);
        if i == 2 {
            f64_field(1, 7.0, &mut p);
        }
        len_field(8, &p, &mut lane);
    }
    let mut lanes = Vec::new();
    varint(11, &mut lanes);
    varint(300, &mut lanes);
    len_field(9, &lanes, &mut lane);
    int_field(9, 12, &mut lane);
    let mut feature = Vec::new();
    int_field(1, 11, &mut feature);
    len_field(3, &lane, &mut feature);
    len_field(8, &feature, &mut b);
    let mut sign = Vec::new();
    let (mut px, mut py) = (Vec::new(), Vec::new());
    f64_field(1, 4.0, &mut px);
    f64_field(2, 5.0, &mut py);
    len_field(2, &px, &mut sign);
    len_field(2, &py, &mut sign);
    int_field(1, 11, &mut sign);
    let mut feature = Vec::new();
    len_field(7, &sign, &mut feature);
    int_field(1, 12, &mut feature);
    len_field(8, &feature, &mut b);
    // Scalars given twice: the last wins.
    len_field(5, b"first", &mut b);
    len_field(5, b"layouts", &mut b);
    int_field(10, 3, &mut b);
    int_field(10, 10, &mut b);
    int_field(6, 0, &mut b);
    let s = agree(&b);
    assert_eq!(s.id, "layouts");
    assert_eq!(s.current_time_index, 10);
    assert_eq!(s.timestamps_seconds.len(), 13);
    assert_eq!(s.tracks[0].states[1].center_x, 3.0);
    assert!(s.tracks[0].states[2].valid);
    let MapFeatureKind::Lane(l) = &s.map_features[0].kind else {
        panic!("lane expected");
    };
    assert_eq!(l.polyline[2], MapPoint::new(7.0, 1.0, 0.5));
    assert_eq!(l.entry_lanes, vec![11, 300, 12]);
    let MapFeatureKind::StopSign(st) = &s.map_features[1].kind else {
        panic!("stop sign expected");
    };
    assert_eq!(st.position, MapPoint::new(4.0, 5.0, 0.0));
}

/// How the prost path judges `bytes`, in the categories of [`WireFault`].
fn prost_verdict(bytes: &[u8]) -> Result<Scenario, &'static str> {
    let msg = proto::Scenario::decode(bytes).map_err(|_| "malformed")?;
    if msg.scenario_id.as_deref().is_none_or(str::is_empty) || msg.timestamps_seconds.is_empty() {
        return Err("not a scenario");
    }
    scenario_from_proto(&msg).map_err(|_| "invalid")
}

fn verdict(bytes: &[u8]) -> Result<Scenario, &'static str> {
    decode(bytes).map_err(|f| match f {
        WireFault::Malformed(_) => "malformed",
        WireFault::NotAScenario => "not a scenario",
        WireFault::Invalid { .. } => "invalid",
    })
}

#[test]
fn rejections_are_those_of_the_prost_path() {
    let s = rich_scenario();
    let good = scenario_to_proto(&s).encode_to_vec();
    let mut wrong_type = good.clone();
    int_field(5, 1, &mut wrong_type);
    let mut bad_utf8 = good.clone();
    len_field(5, &[0xff, 0xfe], &mut bad_utf8);
    let mut bad_enum = good.clone();
    let mut track = Vec::new();
    int_field(2, 9, &mut track);
    len_field(2, &track, &mut bad_enum);
    let mut no_id = Vec::new();
    f64_field(1, 0.0, &mut no_id);
    // Packed doubles in 12 bytes; a packed varint list ending inside a varint.
    let mut packed_doubles = good.clone();
    len_field(1, &[0; 12], &mut packed_doubles);
    let mut packed_varints = good.clone();
    len_field(4, &[0x05, 0x80], &mut packed_varints);
    let cases: [(&[u8], &str); 7] = [
        (&good[..good.len() - 3], "malformed"),
        (&packed_doubles, "malformed"),
        (&packed_varints, "malformed"),
        (&wrong_type, "malformed"),
        (&bad_utf8, "malformed"),
        (&bad_enum, "invalid"),
        (&no_id, "not a scenario"),
    ];
    for (bytes, want) in cases {
        assert_eq!(verdict(bytes).err(), Some(want));
        assert_eq!(prost_verdict(bytes).err(), Some(want));
    }
    // The message names the element and field, as `scenario_from_proto` does.
    let Err(WireFault::Invalid { id, what }) = decode(&bad_enum) else {
        panic!("an invalid record")
    };
    let n = s.tracks.len();
    assert_eq!(id, s.id);
    assert_eq!(
        what,
        format!("tracks[{n}] (id 0).object_type: enum value 9 is not defined")
    );
    let msg = proto::Scenario::decode(bad_enum.as_slice()).unwrap();
    assert_eq!(scenario_from_proto(&msg).unwrap_err(), what);
}

/// A second member of the `MapFeature` oneof replaces the first, the same member again
/// merges into it (a lane's scalars: last wins; its lists: appended), as prost decodes.
#[test]
fn oneof_members_replace_and_merge_as_prost_does() {
    let mut b = Vec::new();
    len_field(5, b"oneof", &mut b);
    f64_field(1, 0.0, &mut b);
    let point = |x: f64| {
        let mut p = Vec::new();
        f64_field(1, x, &mut p);
        p
    };
    // Speed bump, then driveway: the driveway alone.
    let mut feature = Vec::new();
    let mut poly = Vec::new();
    len_field(1, &point(1.0), &mut poly);
    len_field(9, &poly, &mut feature);
    len_field(10, &[], &mut feature);
    len_field(8, &feature, &mut b);
    // Lane (type 99 and one point), road line, lane again (type 2, one point): the
    // second lane alone, so the undefined type of the first does not count.
    let mut feature = Vec::new();
    let mut lane = Vec::new();
    int_field(2, 99, &mut lane);
    len_field(8, &point(2.0), &mut lane);
    len_field(3, &lane, &mut feature);
    len_field(4, &[], &mut feature);
    let mut lane = Vec::new();
    int_field(2, 2, &mut lane);
    len_field(8, &point(3.0), &mut lane);
    len_field(3, &lane, &mut feature);
    len_field(8, &feature, &mut b);
    // Lane twice: merged (type from the second, points of both, speed from the first).
    let mut feature = Vec::new();
    let mut lane = Vec::new();
    f64_field(1, 25.0, &mut lane);
    int_field(2, 1, &mut lane);
    len_field(8, &point(4.0), &mut lane);
    len_field(3, &lane, &mut feature);
    let mut lane = Vec::new();
    int_field(2, 3, &mut lane);
    len_field(8, &point(5.0), &mut lane);
    len_field(3, &lane, &mut feature);
    len_field(8, &feature, &mut b);
    let s = agree(&b);
    assert_eq!(s.map_features[0].kind, MapFeatureKind::Driveway(Vec::new()));
    let MapFeatureKind::Lane(l) = &s.map_features[1].kind else {
        panic!("lane expected")
    };
    assert_eq!(
        (l.lane_type, l.polyline.len()),
        (LaneType::SurfaceStreet, 1)
    );
    let MapFeatureKind::Lane(l) = &s.map_features[2].kind else {
        panic!("lane expected")
    };
    assert_eq!(l.lane_type, LaneType::BikeLane);
    assert_eq!(l.speed_limit_mph, 25.0);
    assert_eq!(
        l.polyline,
        [MapPoint::new(4.0, 0.0, 0.0), MapPoint::new(5.0, 0.0, 0.0)]
    );
}

/// Unknown fields of group wire type are skipped to their end tag, nested groups too; a
/// group of a known field number, a stray end tag and a mismatched end tag are faults.
#[test]
fn unknown_groups_are_skipped_as_prost_skips_them() {
    let mut b = Vec::new();
    len_field(5, b"groups", &mut b);
    f64_field(1, 0.0, &mut b);
    // <field 20> { <field 21> { varint } } at the top and inside a track.
    let group = |out: &mut Vec<u8>| {
        key(20, START_GROUP, out);
        key(21, START_GROUP, out);
        int_field(1, 5, out);
        key(21, END_GROUP, out);
        f64_field(2, 1.0, out);
        key(20, END_GROUP, out);
    };
    group(&mut b);
    let mut track = Vec::new();
    group(&mut track);
    int_field(2, 1, &mut track);
    len_field(3, &[], &mut track);
    len_field(2, &track, &mut b);
    let s = agree(&b);
    assert_eq!(s.tracks[0].object_type, ObjectType::Vehicle);
    let mut known = b.clone();
    key(10, START_GROUP, &mut known);
    key(10, END_GROUP, &mut known);
    let mut stray = b.clone();
    key(20, END_GROUP, &mut stray);
    let mut mismatched = b.clone();
    key(20, START_GROUP, &mut mismatched);
    key(22, END_GROUP, &mut mismatched);
    // Groups nested past the recursion limit.
    let mut deep = b.clone();
    for _ in 0..=RECURSION_LIMIT {
        key(20, START_GROUP, &mut deep);
    }
    for _ in 0..=RECURSION_LIMIT {
        key(20, END_GROUP, &mut deep);
    }
    for bytes in [&known, &stray, &mismatched, &deep] {
        assert_eq!(verdict(bytes).err(), Some("malformed"));
        assert_eq!(prost_verdict(bytes).err(), Some("malformed"));
    }
}

/// Mutated records (bytes replaced, inserted, removed, cut, spans repeated) are judged as
/// the prost path judges them: the same scene, or a rejection of the same kind.
#[test]
fn mutated_records_are_judged_as_prost_judges_them() {
    let good = scenario_to_proto(&rich_scenario()).encode_to_vec();
    let mut mutator = testdata::mutate::Mutator::new(1);
    let mut kinds = std::collections::BTreeMap::<&str, usize>::new();
    for round in 0..6000 {
        let b = mutator.mutate(&good, 40);
        let (ours, theirs) = (verdict(&b), prost_verdict(&b));
        // (Through Debug when they differ: a mutated double may be a NaN on both sides.)
        if ours != theirs {
            assert_eq!(format!("{ours:?}"), format!("{theirs:?}"), "round {round}");
        }
        *kinds.entry(ours.err().unwrap_or("accepted")).or_default() += 1;
    }
    // The mutations reach every verdict.
    assert_eq!(kinds.len(), 4, "{kinds:?}");
}
