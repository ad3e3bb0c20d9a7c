//! The real AV2 scenario in `shared/data/av2` (skipped outside CI when absent) and the synthetic
//! AV2 fixture scenarios in `shared/fixtures/av2-metrics/scenarios`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use scene::{
    Av2ObjectType, Av2TrackCategory, MapFeatureKind, MapFeatureType, Scenario, SourceFormat,
};

const REAL_DIR: &str = "data/av2/0a1e6f0a-1817-4a98-b02e-db8c9327d151";

fn feature_counts(s: &Scenario) -> BTreeMap<MapFeatureType, usize> {
    let mut m = BTreeMap::new();
    for f in &s.map_features {
        *m.entry(f.kind.feature_type()).or_insert(0) += 1;
    }
    m
}

#[test]
fn real_scenario_decodes_with_the_documented_facts() {
    let dir = testdata::require_shared!(REAL_DIR);
    let s = av2::read_scenario_dir(&dir).unwrap();

    assert_eq!(s.id, "0a1e6f0a-1817-4a98-b02e-db8c9327d151");
    assert_eq!(s.source, SourceFormat::Av2);
    assert_eq!(s.tracks.len(), 58);
    assert_eq!(s.num_steps(), 110);
    assert_eq!(s.current_time_index, 49);
    let rows: usize = s.tracks.iter().map(|t| t.valid_count()).sum();
    assert_eq!(rows, 2434);
    let observed_rows: usize = s
        .tracks
        .iter()
        .map(|t| t.states[..50].iter().filter(|x| x.valid).count())
        .sum();
    assert_eq!(observed_rows, 1130);
    let per_track: Vec<usize> = s.tracks.iter().map(|t| t.valid_count()).collect();
    assert_eq!(per_track.iter().min(), Some(&10));
    assert_eq!(per_track.iter().max(), Some(&110));

    // Types and categories.
    let mut types: BTreeMap<&str, usize> = BTreeMap::new();
    let mut cats: BTreeMap<i64, usize> = BTreeMap::new();
    for t in &s.tracks {
        let a = t.av2.as_ref().unwrap();
        *types.entry(a.object_type.as_str()).or_insert(0) += 1;
        *cats.entry(a.category as i64).or_insert(0) += 1;
        assert_eq!(t.object_type, a.object_type.to_womd());
    }
    let expected_types: BTreeMap<&str, usize> = [
        ("vehicle", 32),
        ("pedestrian", 12),
        ("static", 8),
        ("riderless_bicycle", 4),
        ("background", 2),
    ]
    .into_iter()
    .collect();
    assert_eq!(types, expected_types);
    assert_eq!(
        cats,
        [(0, 51), (1, 5), (2, 1), (3, 1)].into_iter().collect()
    );

    // Focal track first among the tracks to predict, then the scored one.
    let focal = &s.tracks[s.tracks_to_predict[0].track_index];
    assert_eq!(focal.av2.as_ref().unwrap().track_id, "138951");
    assert_eq!(focal.id, 138951);
    assert_eq!(
        focal.av2.as_ref().unwrap().category,
        Av2TrackCategory::FocalTrack
    );
    assert_eq!(s.tracks_to_predict.len(), 2);
    let scored = &s.tracks[s.tracks_to_predict[1].track_index];
    assert_eq!(
        scored.av2.as_ref().unwrap().category,
        Av2TrackCategory::ScoredTrack
    );
    assert!(
        s.tracks_to_predict
            .iter()
            .all(|r| r.difficulty == scene::Difficulty::None)
    );
    assert!(s.objects_of_interest.is_empty());

    // The ego: track "AV", a vehicle, given the id above every numeric one.
    let sdc = &s.tracks[s.sdc_track_index.unwrap()];
    assert_eq!(sdc.av2.as_ref().unwrap().track_id, "AV");
    assert_eq!(
        sdc.av2.as_ref().unwrap().object_type,
        Av2ObjectType::Vehicle
    );
    let max_numeric = s
        .tracks
        .iter()
        .filter_map(|t| av2::ids::numeric_track_id(&t.av2.as_ref().unwrap().track_id))
        .max()
        .unwrap();
    assert_eq!(sdc.id, max_numeric + 1);
    let mut ids: Vec<i32> = s.tracks.iter().map(|t| t.id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 58, "WOMD ids must be unique");

    // Scenario attributes and the time grid.
    let info = s.av2.as_ref().unwrap();
    assert_eq!(info.city, "austin");
    assert_eq!(info.map_id, 74806);
    assert_eq!(info.focal_track_id, "138951");
    assert_eq!(
        info.slice_id.len(),
        36,
        "slice id is a uuid: {}",
        info.slice_id
    );
    assert_eq!(s.timestamps_seconds[0], 0.0);
    let span = (info.end_timestamp - info.start_timestamp) / 1e9;
    assert_eq!(s.timestamps_seconds[109], span);
    assert!((span - 10.9).abs() < 1e-3, "{span}");
    for w in s.timestamps_seconds.windows(2) {
        assert!((w[1] - w[0] - span / 109.0).abs() < 1e-9);
    }

    // Map: 71 lanes, 6 crossings, 2 drivable areas.
    let counts = feature_counts(&s);
    assert_eq!(counts[&MapFeatureType::Lane], 71);
    assert_eq!(counts[&MapFeatureType::Crosswalk], 6);
    assert_eq!(counts[&MapFeatureType::DrivableArea], 2);
    assert_eq!(counts.len(), 3);
    let mut lanes_without_left = 0;
    let mut lanes_without_right = 0;
    for f in &s.map_features {
        match &f.kind {
            MapFeatureKind::Lane(l) => {
                let info = l.av2.as_ref().unwrap();
                assert_eq!(l.polyline.len(), 10, "lane {}", f.id);
                // Resampling keeps the start points and (up to rounding) the end points, so the
                // centreline starts and ends midway between the boundaries' ends.
                let (lb, rb) = (&info.left_lane_boundary, &info.right_lane_boundary);
                let first = l.polyline[0];
                assert_eq!(first.x, (lb[0].x + rb[0].x) / 2.0);
                assert_eq!(first.y, (lb[0].y + rb[0].y) / 2.0);
                let last = l.polyline[9];
                let end_y = (lb[lb.len() - 1].y + rb[rb.len() - 1].y) / 2.0;
                assert!((last.y - end_y).abs() < 1e-9, "lane {}", f.id);
                assert!(info.stored_centerline.iter().all(|p| p.z == 0.0));
                lanes_without_left += usize::from(l.left_neighbors.is_empty());
                lanes_without_right += usize::from(l.right_neighbors.is_empty());
            }
            MapFeatureKind::Crosswalk(p) => assert_eq!(p.len(), 4, "crossing {}", f.id),
            MapFeatureKind::DrivableArea(p) => assert!([153, 105].contains(&p.len())),
            other => panic!("unexpected feature {other:?}"),
        }
    }
    assert_eq!(lanes_without_left, 36);
    assert_eq!(lanes_without_right, 64);
}

#[test]
fn real_scenario_survives_write_and_read_unchanged() {
    let dir = testdata::require_shared!(REAL_DIR);
    let first = av2::read_scenario_dir(&dir).unwrap();
    let out = testdata::temp_dir("av2-real-roundtrip");
    let summary = av2::write_scenario_dir_summary(&out, &first).unwrap();
    assert_eq!(summary.rows, 2434);
    assert_eq!(summary.dropped_tracks, 0);
    assert_eq!(summary.dropped_map_features, 0);
    let second = av2::read_scenario_dir(&summary.dir).unwrap();
    // Every field, bit for bit: the writer reproduces the stored facts, the reader derives the
    // same centrelines, ids and time grid from them.
    assert_eq!(second, first);
}

#[test]
fn find_scenario_dirs_accepts_a_folder_a_split_and_a_file() {
    let dir = testdata::require_shared!(REAL_DIR);
    let split = dir.parent().unwrap().to_path_buf();
    assert_eq!(
        av2::find_scenario_dirs(std::slice::from_ref(&dir)).unwrap(),
        vec![dir.clone()]
    );
    assert_eq!(
        av2::find_scenario_dirs(&[split]).unwrap(),
        vec![dir.clone()]
    );
    let (parquet, map) = av2::scenario_files(&dir).unwrap();
    assert!(map.ends_with("log_map_archive_0a1e6f0a-1817-4a98-b02e-db8c9327d151.json"));
    assert_eq!(
        av2::find_scenario_dirs(std::slice::from_ref(&parquet)).unwrap(),
        vec![dir.clone()]
    );
    // The same folder named twice is listed once.
    assert_eq!(
        av2::find_scenario_dirs(&[dir.clone(), parquet]).unwrap(),
        vec![dir]
    );
}

#[test]
fn synthetic_fixture_scenarios_match_their_index() {
    let root = testdata::require_shared!("fixtures/av2-metrics/scenarios");
    let index_path = testdata::require_shared!("fixtures/av2-metrics/synthetic_scenarios.json");
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(index_path).unwrap()).unwrap();
    let dirs: Vec<PathBuf> = av2::find_scenario_dirs(&[root]).unwrap();
    assert_eq!(dirs.len(), index.as_object().unwrap().len());
    for dir in dirs {
        let s = av2::read_scenario_dir(&dir).unwrap();
        let want = &index[&s.id];
        assert!(want.is_object(), "{} not in the index", s.id);
        assert_eq!(
            s.tracks.len() as u64,
            want["num_tracks"].as_u64().unwrap(),
            "{}",
            s.id
        );
        assert_eq!(s.av2.as_ref().unwrap().city, want["city"].as_str().unwrap());
        let focal = &s.tracks[s.tracks_to_predict[0].track_index];
        let fa = focal.av2.as_ref().unwrap();
        assert_eq!(fa.track_id, want["focal_track_id"].as_str().unwrap());
        assert_eq!(
            fa.object_type.as_str(),
            want["focal_type"].as_str().unwrap()
        );
        for (cat, n) in want["categories"].as_object().unwrap() {
            let c: i64 = cat.parse().unwrap();
            let have = s
                .tracks
                .iter()
                .filter(|t| t.av2.as_ref().unwrap().category as i64 == c)
                .count();
            assert_eq!(have as u64, n.as_u64().unwrap(), "{} category {c}", s.id);
        }
        assert_eq!(s.num_steps(), 110);
        assert_eq!(s.current_time_index, 49);
    }
}

/// (name, physical type, converted type) of every parquet column.
fn parquet_columns(path: &std::path::Path) -> Vec<(String, String, String)> {
    use parquet::file::reader::FileReader;
    let file = std::fs::File::open(path).unwrap();
    let reader = parquet::file::serialized_reader::SerializedFileReader::try_from(file).unwrap();
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    schema
        .columns()
        .iter()
        .map(|c| {
            (
                c.name().to_string(),
                c.physical_type().to_string(),
                c.converted_type().to_string(),
            )
        })
        .collect()
}

#[test]
fn writer_produces_the_real_schema() {
    let dir = testdata::require_shared!(REAL_DIR);
    let (real_parquet, _) = av2::scenario_files(&dir).unwrap();
    let s = av2::read_scenario_dir(&dir).unwrap();
    let out = testdata::temp_dir("av2-schema");
    let summary = av2::write_scenario_dir_summary(&out, &s).unwrap();
    let real = parquet_columns(&real_parquet);
    let ours = parquet_columns(&summary.parquet);
    // Same columns in the same order with the same physical and converted types
    // (BYTE_ARRAY/UTF8 strings, INT64, DOUBLE, BOOLEAN, map_id INT64/UINT_64).
    assert_eq!(ours, real);
    let map_id = ours.iter().find(|c| c.0 == "map_id").unwrap();
    assert_eq!((map_id.1.as_str(), map_id.2.as_str()), ("INT64", "UINT_64"));
}
