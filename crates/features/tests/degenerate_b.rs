//! Variant B where the reference crashes or the scene is degenerate: every case has defined
//! behaviour (a typed error, or a packed scene with a note) and never panics.

use features::b::pack::{PackOptions, pack_scenario};
use features::b::pack_map::pl_type;
use features::b::packed::{N_PL, PackedScene, STEP_CURRENT};
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::error::FeatureError;
use scene::{
    MapFeature, MapFeatureKind, MapPoint, ObjectType, RoadEdge, RoadEdgeType, RoadLine,
    RoadLineType, Scenario, StopSign,
};

fn base() -> Scenario {
    synth::generate_scenario(&synth::SynthConfig::default(), 21, 0).unwrap()
}

fn pack(s: &Scenario) -> PackedScene {
    pack_scenario(s, &PackOptions::default()).unwrap()
}

/// Runs stage 2 and checks that every feature of a valid entry is finite.
fn finite_inputs(p: &PackedScene) {
    let x = preprocess(p, &PreprocessOptions::default());
    assert!(x.inputs.target_attr.iter().all(|v| v.is_finite()));
    for (i, &v) in x.inputs.map_valid.iter().enumerate() {
        if v {
            assert!(
                x.inputs.map_attr[i * 38..(i + 1) * 38]
                    .iter()
                    .all(|a| a.is_finite())
            );
        }
    }
}

fn first_lane(s: &Scenario) -> i64 {
    s.map_features
        .iter()
        .find(|f| matches!(&f.kind, MapFeatureKind::Lane(l) if l.lane_type != scene::LaneType::BikeLane && l.polyline.len() > 10))
        .expect("a lane")
        .id
}

fn slot_types(p: &PackedScene, id: i64) -> Vec<usize> {
    (0..N_PL)
        .filter(|&r| p.map.id[r] == id)
        .map(|r| p.map.pl_type[r].iter().position(|&b| b).unwrap())
        .collect()
}

#[test]
fn stop_sign_before_its_lane_retypes_it_like_a_later_sign() {
    let mut s = base();
    let lane = first_lane(&s);
    let sign = |id| MapFeature {
        id,
        kind: MapFeatureKind::StopSign(StopSign {
            lanes: vec![lane, 999_999],
            position: MapPoint::new(0.0, 0.0, 0.0),
        }),
    };
    let mut before = s.clone();
    before.map_features.insert(0, sign(777_001));
    s.map_features.push(sign(777_001));
    let (pb, pa) = (pack(&before), pack(&s));
    assert_eq!(pb.map, pa.map);
    let types = slot_types(&pb, lane);
    assert!(!types.is_empty());
    assert!(types.iter().all(|&t| t == pl_type::STOP_SIGN as usize));
    // The unknown lane 999999 is ignored and said so.
    assert!(
        pb.notes.iter().any(|n| n.contains("999999")),
        "{:?}",
        pb.notes
    );
}

#[test]
fn type_zero_road_lines_and_edges_get_a_type_and_a_note() {
    let mut s = base();
    let pts: Vec<MapPoint> = s.tracks[s.sdc_track_index.unwrap()]
        .states
        .iter()
        .filter(|st| st.valid)
        .take(12)
        .map(|st| MapPoint::new(st.center_x + 2.0, st.center_y, st.center_z))
        .collect();
    s.map_features.push(MapFeature {
        id: 888_001,
        kind: MapFeatureKind::RoadLine(RoadLine {
            line_type: RoadLineType::Unknown,
            polyline: pts.clone(),
        }),
    });
    s.map_features.push(MapFeature {
        id: 888_002,
        kind: MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: RoadEdgeType::Unknown,
            polyline: pts,
        }),
    });
    let p = pack(&s);
    assert_eq!(slot_types(&p, 888_001), vec![pl_type::DOUBLE as usize]);
    assert_eq!(
        slot_types(&p, 888_002),
        vec![pl_type::ROAD_EDGE_BOUNDARY as usize]
    );
    assert_eq!(p.notes.len(), 2, "{:?}", p.notes);
    finite_inputs(&p);
}

#[test]
fn type_other_and_unset_tracks() {
    let mut s = base();
    s.tracks[1].object_type = ObjectType::Other;
    s.tracks[2].object_type = ObjectType::Unset;
    let p = pack(&s);
    assert!(p.notes.iter().any(|n| n.contains("TYPE_OTHER")));
    let slot = |id: i32| {
        p.history_agent
            .object_id
            .iter()
            .position(|&o| o == id as i64)
    };
    if let Some(j) = slot(s.tracks[1].id) {
        assert_eq!(p.history_agent.agent_type[j], [false; 3]);
    }
    if let Some(j) = slot(s.tracks[2].id) {
        assert_eq!(p.history_agent.agent_type[j], [false, false, true]);
    }
    finite_inputs(&p);
}

#[test]
fn reference_typeother_fixture_packs() {
    let path = testdata::require_shared!(
        "fixtures/features/b/synthetic/synthetic_scenarios_typeother.tfrecord"
    );
    let s = scene::womd::read_scenarios(&path).unwrap().remove(0);
    let p = pack(&s);
    assert!(
        p.notes.iter().any(|n| n.contains("TYPE_OTHER")),
        "{:?}",
        p.notes
    );
    finite_inputs(&p);
}

#[test]
fn pedestrians_without_road_edges() {
    let mut s = base();
    s.map_features.retain(|f| {
        !matches!(
            f.kind,
            MapFeatureKind::RoadEdge(_) | MapFeatureKind::DrivableArea(_)
        )
    });
    s.tracks[1].object_type = ObjectType::Pedestrian;
    let p = pack(&s);
    assert!(
        p.notes.iter().any(|n| n.contains("road edge")),
        "{:?}",
        p.notes
    );
    finite_inputs(&p);
}

#[test]
fn no_map_at_all() {
    let mut s = base();
    s.map_features.clear();
    s.dynamic_map_states
        .iter_mut()
        .for_each(|d| d.lane_states.clear());
    let p = pack(&s);
    assert!(!p.with_map);
    assert!(p.map.valid.iter().all(|&v| !v));
    let x = preprocess(&p, &PreprocessOptions::default());
    assert!(x.inputs.map_valid.iter().all(|&v| !v));
    assert!(x.inputs.tl_valid.iter().all(|&v| !v));
    assert!(x.inputs.target_valid.iter().any(|&v| v));
}

#[test]
fn target_invalid_now_has_everything_invalid() {
    let mut s = base();
    let t = s.tracks_to_predict[0].track_index;
    s.tracks[t].states[s.current_time_index].valid = false;
    let p = pack(&s);
    let x = preprocess(&p, &PreprocessOptions::default());
    let row = x
        .target_object_id
        .iter()
        .position(|&id| id == s.tracks[t].id as i64);
    if let Some(r) = row {
        // Interpolation may fill the current step when the track is seen before and after;
        // otherwise the target is invalid now and every context entry is masked.
        if !x.inputs.target_valid[r * 11 + STEP_CURRENT] {
            assert!(
                x.inputs.other_valid[r * 48 * 11..(r + 1) * 48 * 11]
                    .iter()
                    .all(|&v| !v)
            );
            assert!(
                x.inputs.map_valid[r * 128 * 20..(r + 1) * 128 * 20]
                    .iter()
                    .all(|&v| !v)
            );
        }
    }
    finite_inputs(&p);
}

#[test]
fn nan_input_and_empty_scenes_are_typed_errors() {
    let mut s = base();
    let k = s.current_time_index;
    s.tracks[0].states[k].valid = true;
    s.tracks[0].states[k].center_x = f64::NAN;
    assert!(matches!(
        pack_scenario(&s, &PackOptions::default()),
        Err(FeatureError::BadValue { .. })
    ));
    let mut s = base();
    s.tracks.clear();
    s.sdc_track_index = None;
    s.tracks_to_predict.clear();
    assert!(matches!(
        pack_scenario(&s, &PackOptions::default()),
        Err(FeatureError::NoSample { .. })
    ));
    let mut s = base();
    s.current_time_index = 5;
    assert!(matches!(
        pack_scenario(&s, &PackOptions::default()),
        Err(FeatureError::BadInput { .. })
    ));
}

#[test]
fn no_sdc_uses_slot_zero() {
    let mut s = base();
    s.sdc_track_index = None;
    let p = pack(&s);
    assert!(p.notes.iter().any(|n| n.contains("no SDC")));
    finite_inputs(&p);
}
