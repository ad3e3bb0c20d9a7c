//! A scene made in the test → AV2 writer → AV2 reader.
//!
//! "Equal" for a scene that did not come from AV2 means: everything AV2 can hold comes back
//! exactly (track order, WOMD types, valid flags, x/y/heading/velocity of valid states, current
//! step, SDC and tracks-to-predict indices, crosswalk and drivable-area geometry, lane types and
//! connectivity); the rest comes back as the documented conventions make it: the SDC's WOMD id
//! is `max(other ids) + 1` (it is written as `AV`), z and box sizes are 0, invalid states are
//! all zero, difficulty is `None`, objects of interest are empty, a track with no valid state
//! and the road line are left out, lane polylines are the AV2 centreline of the synthesized
//! boundaries (for straight lanes: the original polyline resampled to 10 points), and the time
//! grid agrees to 1e-9 s. A second write/read of the result is then exactly the identity.

mod common;

use scene::{
    Av2ObjectType, Av2TrackCategory, Difficulty, LaneType, MapFeatureKind, ObjectState,
    SourceFormat,
};

#[test]
fn synthetic_scene_round_trips_under_the_documented_conventions() {
    let original = common::synthetic_scene();
    original.validate().unwrap();
    let out = testdata::temp_dir("av2-synth-roundtrip");
    let summary = av2::write_scenario_dir_summary(&out, &original).unwrap();
    assert_eq!(summary.dir, out.join("synthetic-0001"));
    assert_eq!(summary.dropped_tracks, 1);
    assert_eq!(summary.dropped_map_features, 1);
    let expected_rows: usize = original.tracks.iter().map(|t| t.valid_count()).sum();
    assert_eq!(summary.rows, expected_rows);

    let back = av2::read_scenario_dir(&summary.dir).unwrap();
    assert_eq!(back.id, original.id);
    assert_eq!(back.source, SourceFormat::Av2);
    assert_eq!(back.current_time_index, original.current_time_index);
    assert_eq!(back.num_steps(), original.num_steps());
    for (a, b) in back
        .timestamps_seconds
        .iter()
        .zip(&original.timestamps_seconds)
    {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    // Tracks: the one without valid states (index 4) is gone, the others keep their order.
    let kept: Vec<&scene::Track> = original
        .tracks
        .iter()
        .filter(|t| t.valid_count() > 0)
        .collect();
    assert_eq!(back.tracks.len(), kept.len());
    let max_other = kept.iter().skip(1).map(|t| t.id).max().unwrap();
    for (i, (b, o)) in back.tracks.iter().zip(&kept).enumerate() {
        let expected_id = if i == 0 { max_other + 1 } else { o.id };
        assert_eq!(b.id, expected_id, "track {i}");
        assert_eq!(b.object_type, o.object_type, "track {i}");
        for (step, (bs, os)) in b.states.iter().zip(&o.states).enumerate() {
            let expected = if os.valid {
                ObjectState {
                    center_z: 0.0,
                    length: 0.0,
                    width: 0.0,
                    height: 0.0,
                    ..*os
                }
            } else {
                ObjectState::default()
            };
            assert_eq!(*bs, expected, "track {i} step {step}");
        }
    }
    let a = |i: usize| back.tracks[i].av2.clone().unwrap();
    assert_eq!(a(0).track_id, "AV");
    assert_eq!(a(0).category, Av2TrackCategory::UnscoredTrack);
    assert_eq!(a(1).track_id, "17");
    assert_eq!(a(1).category, Av2TrackCategory::FocalTrack);
    assert_eq!(a(2).category, Av2TrackCategory::ScoredTrack);
    assert_eq!(a(2).object_type, Av2ObjectType::Pedestrian);
    assert_eq!(a(3).category, Av2TrackCategory::TrackFragment);
    assert_eq!(a(3).object_type, Av2ObjectType::Cyclist);
    assert_eq!(a(4).object_type, Av2ObjectType::Static);
    assert_eq!(back.sdc_track_index, Some(0));
    let ttp: Vec<(usize, Difficulty)> = back
        .tracks_to_predict
        .iter()
        .map(|r| (r.track_index, r.difficulty))
        .collect();
    assert_eq!(ttp, vec![(1, Difficulty::None), (2, Difficulty::None)]);
    assert!(back.objects_of_interest.is_empty());
    assert_eq!(back.av2.as_ref().unwrap().focal_track_id, "17");

    // Map: lanes, crossing and drivable area in order; the road line is dropped.
    let kinds: Vec<(i64, scene::MapFeatureType)> = back
        .map_features
        .iter()
        .map(|f| (f.id, f.kind.feature_type()))
        .collect();
    use scene::MapFeatureType as T;
    assert_eq!(
        kinds,
        vec![
            (100, T::Lane),
            (101, T::Lane),
            (200, T::Crosswalk),
            (300, T::DrivableArea)
        ]
    );
    for (b, o) in back.map_features.iter().zip(&original.map_features) {
        match (&b.kind, &o.kind) {
            (MapFeatureKind::Lane(bl), MapFeatureKind::Lane(ol)) => {
                assert_eq!(bl.lane_type, ol.lane_type);
                assert_eq!(bl.entry_lanes, ol.entry_lanes);
                assert_eq!(bl.exit_lanes, ol.exit_lanes);
                let info = bl.av2.as_ref().unwrap();
                assert_eq!(info.stored_centerline, ol.polyline);
                assert_eq!(
                    info.lane_type,
                    if ol.lane_type == LaneType::BikeLane {
                        "BIKE"
                    } else {
                        "VEHICLE"
                    }
                );
                let resampled = av2::centerline::interp_arc(10, &ol.polyline);
                assert_eq!(bl.polyline.len(), 10);
                for (p, q) in bl.polyline.iter().zip(&resampled) {
                    assert!(
                        (p.x - q.x).abs() < 1e-9 && (p.y - q.y).abs() < 1e-9,
                        "{p:?} vs {q:?}"
                    );
                }
                for (l, r) in info
                    .left_lane_boundary
                    .iter()
                    .zip(&info.right_lane_boundary)
                {
                    let w = ((l.x - r.x).powi(2) + (l.y - r.y).powi(2)).sqrt();
                    assert!((w - 3.5).abs() < 1e-9, "lane width {w}");
                }
                let left: Vec<i64> = bl.left_neighbors.iter().map(|n| n.feature_id).collect();
                let orig: Vec<i64> = ol.left_neighbors.iter().map(|n| n.feature_id).collect();
                assert_eq!(left, orig);
            }
            (bk, ok) => assert_eq!(bk, ok),
        }
    }

    // Once in AV2 form, a scene survives write and read exactly.
    let out2 = testdata::temp_dir("av2-synth-roundtrip-2");
    let dir2 = av2::write_scenario_dir(&out2, &back).unwrap();
    let again = av2::read_scenario_dir(&dir2).unwrap();
    assert_eq!(again, back);
}

#[test]
fn writer_refuses_scenes_av2_cannot_hold() {
    let out = testdata::temp_dir("av2-unwritable");
    let mut s = common::synthetic_scene();
    s.tracks_to_predict.clear();
    let err = av2::write_scenario_dir(&out, &s).unwrap_err();
    assert!(matches!(err, av2::Av2Error::Unwritable { .. }), "{err}");
    assert!(err.to_string().contains("focal"), "{err}");

    let mut s = common::synthetic_scene();
    // Two non-SDC tracks with one WOMD id would share the AV2 id "3".
    s.tracks[1].id = 3;
    s.tracks[2].id = 3;
    let err = av2::write_scenario_dir(&out, &s).unwrap_err();
    assert!(err.to_string().contains("\"3\""), "{err}");

    let mut s = common::synthetic_scene();
    s.id = "../escape".into();
    assert!(av2::write_scenario_dir(&out, &s).is_err());

    let mut s = common::synthetic_scene();
    s.tracks[1].states[5].center_x = f64::NAN;
    let err = av2::write_scenario_dir(&out, &s).unwrap_err();
    assert!(err.to_string().contains("center_x"), "{err}");

    let mut s = common::synthetic_scene();
    s.tracks_to_predict[0].track_index = 4; // the track with no valid state
    let err = av2::write_scenario_dir(&out, &s).unwrap_err();
    assert!(err.to_string().contains("no valid state"), "{err}");
}

#[test]
fn many_folders_read_in_parallel_keep_order_and_report_each_failure() {
    let out = testdata::temp_dir("av2-many");
    let mut dirs = Vec::new();
    for k in 0..4 {
        let mut s = common::synthetic_scene();
        s.id = format!("scene-{k}");
        dirs.push(av2::write_scenario_dir(&out, &s).unwrap());
    }
    let (bad_parquet, _) = av2::scenario_files(&dirs[2]).unwrap();
    std::fs::write(&bad_parquet, b"not parquet").unwrap();
    assert_eq!(
        av2::find_scenario_dirs(std::slice::from_ref(&out)).unwrap(),
        dirs
    );
    let results = av2::read_scenario_dirs(&dirs);
    assert_eq!(results.len(), 4);
    for (k, r) in results.iter().enumerate() {
        match r {
            Ok(s) => assert_eq!(s.id, format!("scene-{k}")),
            Err(e) => {
                assert_eq!(k, 2);
                assert!(e.to_string().contains("scene-2"), "{e}");
            }
        }
    }
    assert!(results[2].is_err());
}
