//! Shared test helpers: a synthetic WOMD-like scene and parquet rewriting.
#![allow(dead_code)]

use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use scene::{
    LaneCenter, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, MapPoint, ObjectState,
    ObjectType, RequiredPrediction, RoadLine, RoadLineType, Scenario, SourceFormat, Track,
};

/// A scene made here, not read from AV2: 91 steps at 10 Hz, current step 10, five tracks
/// (SDC, two to predict, one fragment, one never valid), straight lanes, a crosswalk, a
/// drivable area and a road line (which AV2 cannot hold).
pub fn synthetic_scene() -> Scenario {
    let n = 91;
    let track = |id: i32, ty: ObjectType, x0: f64, vx: f64, valid: &dyn Fn(usize) -> bool| Track {
        id,
        object_type: ty,
        states: (0..n)
            .map(|i| {
                if !valid(i) {
                    return ObjectState::default();
                }
                let t = i as f64 * 0.1;
                ObjectState {
                    center_x: x0 + vx * t,
                    center_y: 0.25 * id as f64 - 0.001 * t * t,
                    center_z: 0.0,
                    heading: 0.01 * i as f64 - 0.3,
                    velocity_x: vx,
                    velocity_y: -0.002 * t,
                    valid: true,
                    ..ObjectState::default()
                }
            })
            .collect(),
        av2: None,
    };
    let lane = |id: i64, y: f64, ty: LaneType, entry: Vec<i64>, exit: Vec<i64>| MapFeature {
        id,
        kind: MapFeatureKind::Lane(LaneCenter {
            lane_type: ty,
            polyline: vec![
                MapPoint::new(0.0, y, 0.0),
                MapPoint::new(12.5, y, 0.0),
                MapPoint::new(40.0, y, 0.0),
                MapPoint::new(50.0, y, 0.0),
            ],
            entry_lanes: entry,
            exit_lanes: exit,
            left_neighbors: if id == 100 {
                vec![LaneNeighbor {
                    feature_id: 101,
                    ..LaneNeighbor::default()
                }]
            } else {
                vec![]
            },
            ..LaneCenter::default()
        }),
    };
    Scenario {
        id: "synthetic-0001".into(),
        source: SourceFormat::Synthetic,
        timestamps_seconds: (0..n).map(|i| i as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks: vec![
            track(3, ObjectType::Vehicle, 0.0, 8.0, &|_| true),
            track(17, ObjectType::Vehicle, 5.0, 6.5, &|_| true),
            track(42, ObjectType::Pedestrian, -3.0, 1.2, &|i| i >= 2),
            track(8, ObjectType::Cyclist, 10.0, 4.0, &|i| (4..30).contains(&i)),
            track(9, ObjectType::Other, 0.0, 0.0, &|_| false),
            track(11, ObjectType::Other, 20.0, 0.0, &|i| i % 3 != 1),
        ],
        map_features: vec![
            lane(100, 0.0, LaneType::SurfaceStreet, vec![], vec![102]),
            lane(101, 3.5, LaneType::BikeLane, vec![7], vec![]),
            MapFeature {
                id: 200,
                kind: MapFeatureKind::Crosswalk(vec![
                    MapPoint::new(30.0, -2.0, 0.5),
                    MapPoint::new(30.0, 6.0, 0.5),
                    MapPoint::new(33.0, 6.0, 0.5),
                    MapPoint::new(33.0, -2.0, 0.5),
                ]),
            },
            MapFeature {
                id: 300,
                kind: MapFeatureKind::DrivableArea(vec![
                    MapPoint::new(-1.0, -2.0, 0.0),
                    MapPoint::new(51.0, -2.0, 0.0),
                    MapPoint::new(51.0, 6.0, 0.0),
                    MapPoint::new(-1.0, 6.0, 0.0),
                ]),
            },
            MapFeature {
                id: 400,
                kind: MapFeatureKind::RoadLine(RoadLine {
                    line_type: RoadLineType::SolidSingleWhite,
                    polyline: vec![
                        MapPoint::new(0.0, 1.75, 0.0),
                        MapPoint::new(50.0, 1.75, 0.0),
                    ],
                }),
            },
        ],
        dynamic_map_states: vec![],
        sdc_track_index: Some(0),
        objects_of_interest: vec![17],
        tracks_to_predict: vec![
            RequiredPrediction {
                track_index: 1,
                difficulty: scene::Difficulty::Level1,
            },
            RequiredPrediction {
                track_index: 2,
                difficulty: scene::Difficulty::None,
            },
        ],
        av2: None,
    }
}

/// Read a parquet file into one record batch.
pub fn read_batch(path: &Path) -> RecordBatch {
    let file = std::fs::File::open(path).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .with_batch_size(1 << 20)
        .build()
        .unwrap();
    let batches: Vec<RecordBatch> = reader.map(|b| b.unwrap()).collect();
    assert_eq!(batches.len(), 1);
    batches.into_iter().next().unwrap()
}

/// Write `batch` to `path` as parquet (arrow defaults).
pub fn write_batch(path: &Path, batch: &RecordBatch) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = ArrowWriter::try_new(file, batch.schema(), None).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
}

/// Rewrite the parquet at `path`, letting `edit` replace, drop (`None`) or keep each column.
pub fn rewrite_columns(
    path: &Path,
    mut edit: impl FnMut(&Field, &ArrayRef) -> Option<(Field, ArrayRef)>,
) {
    let batch = read_batch(path);
    let schema = batch.schema();
    let mut fields = Vec::new();
    let mut cols = Vec::new();
    for (f, c) in schema.fields().iter().zip(batch.columns()) {
        if let Some((f2, c2)) = edit(f, c) {
            fields.push(f2);
            cols.push(c2);
        }
    }
    let out = RecordBatch::try_new(Arc::new(Schema::new(fields)), cols).unwrap();
    write_batch(path, &out);
}
