//! Bad input: every case is an `Av2Error` naming the file and the column/field, never a panic.
//! The inputs are made here: a synthetic scene written by the crate, then damaged.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::Float64Type;
use arrow_array::{Array, ArrayRef, DictionaryArray, Float64Array, LargeStringArray, StringArray};
use arrow_schema::{DataType, Field};
use av2::Av2Error;

/// A freshly written scenario folder: (folder, parquet, map JSON).
fn scenario(tag: &str) -> (PathBuf, PathBuf, PathBuf) {
    let out = testdata::temp_dir(tag);
    let dir = av2::write_scenario_dir(&out, &common::synthetic_scene()).unwrap();
    let (p, m) = av2::scenario_files(&dir).unwrap();
    (dir, p, m)
}

fn read_err(dir: &Path) -> Av2Error {
    av2::read_scenario_dir(dir).expect_err("damaged input must be an error")
}

/// The error message names the file and contains each of `parts`.
fn assert_names(err: &Av2Error, file: &Path, parts: &[&str]) {
    let msg = err.to_string();
    assert!(
        msg.contains(&file.display().to_string()),
        "no file in: {msg}"
    );
    for p in parts {
        assert!(msg.contains(p), "{p:?} missing in: {msg}");
    }
}

#[test]
fn missing_column() {
    let (dir, parquet, _) = scenario("av2-bad-missing");
    common::rewrite_columns(&parquet, |f, c| {
        (f.name() != "heading").then(|| (f.clone(), c.clone()))
    });
    let err = read_err(&dir);
    assert!(
        matches!(
            err,
            Av2Error::MissingColumn {
                column: "heading",
                ..
            }
        ),
        "{err}"
    );
    assert_names(&err, &parquet, &["heading"]);
}

#[test]
fn optional_columns_may_be_absent() {
    let (dir, parquet, _) = scenario("av2-optional");
    common::rewrite_columns(&parquet, |f, c| {
        (!["map_id", "slice_id"].contains(&f.name().as_str())).then(|| (f.clone(), c.clone()))
    });
    let s = av2::read_scenario_dir(&dir).unwrap();
    assert_eq!(s.av2.unwrap().map_id, 0);
}

#[test]
fn wrong_column_type() {
    let (dir, parquet, _) = scenario("av2-bad-type");
    common::rewrite_columns(&parquet, |f, c| {
        if f.name() == "position_x" {
            let strings: StringArray = c
                .as_primitive::<Float64Type>()
                .iter()
                .map(|v| v.map(|x| x.to_string()))
                .collect();
            Some((
                Field::new("position_x", DataType::Utf8, true),
                Arc::new(strings),
            ))
        } else {
            Some((f.clone(), c.clone()))
        }
    });
    let err = read_err(&dir);
    assert!(
        matches!(
            err,
            Av2Error::ColumnType {
                column: "position_x",
                ..
            }
        ),
        "{err}"
    );
    assert_names(&err, &parquet, &["position_x", "Utf8", "float64"]);
}

/// Replace row `row` of the float column `name` by `value`.
fn set_float(parquet: &Path, name: &str, row: usize, value: Option<f64>) {
    common::rewrite_columns(parquet, |f, c| {
        if f.name() != name {
            return Some((f.clone(), c.clone()));
        }
        let mut v: Vec<Option<f64>> = c.as_primitive::<Float64Type>().iter().collect();
        v[row] = value;
        Some((f.clone(), Arc::new(Float64Array::from(v)) as ArrayRef))
    });
}

#[test]
fn nan_and_infinite_coordinates() {
    for (column, value) in [
        ("position_x", f64::NAN),
        ("position_y", f64::INFINITY),
        ("heading", f64::NEG_INFINITY),
        ("velocity_y", f64::NAN),
    ] {
        let (dir, parquet, _) = scenario("av2-bad-nan");
        set_float(&parquet, column, 17, Some(value));
        let err = read_err(&dir);
        assert!(
            matches!(&err, Av2Error::BadValue { column: c, row: 17, .. } if *c == column),
            "{err}"
        );
        assert_names(&err, &parquet, &[column, "row 17", "finite"]);
    }
}

#[test]
fn null_value() {
    let (dir, parquet, _) = scenario("av2-bad-null");
    set_float(&parquet, "velocity_x", 3, None);
    let err = read_err(&dir);
    assert!(
        matches!(
            err,
            Av2Error::NullValue {
                column: "velocity_x",
                row: 3,
                ..
            }
        ),
        "{err}"
    );
    assert_names(&err, &parquet, &["velocity_x", "row 3", "null"]);
}

#[test]
fn garbage_truncated_and_empty_parquet() {
    let (dir, parquet, _) = scenario("av2-bad-bytes");
    let good = std::fs::read(&parquet).unwrap();
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    for bytes in [
        garbage,
        good[..good.len() / 2].to_vec(),
        Vec::new(),
        b"PAR1".to_vec(),
    ] {
        std::fs::write(&parquet, &bytes).unwrap();
        let err = read_err(&dir);
        assert!(
            matches!(err, Av2Error::Parquet { .. }),
            "{} bytes: {err}",
            bytes.len()
        );
        assert_names(&err, &parquet, &["parquet"]);
    }
    // A valid parquet header and footer around damaged pages.
    let mut damaged = good.clone();
    for b in damaged.iter_mut().skip(64).take(200) {
        *b ^= 0x5a;
    }
    std::fs::write(&parquet, &damaged).unwrap();
    let err = read_err(&dir);
    assert_names(&err, &parquet, &[]);
}

#[test]
fn bad_enum_values_and_duplicate_rows() {
    let (dir, parquet, _) = scenario("av2-bad-enum");
    common::rewrite_columns(&parquet, |f, c| {
        if f.name() != "object_type" {
            return Some((f.clone(), c.clone()));
        }
        let mut v: Vec<Option<String>> = c
            .as_string::<i32>()
            .iter()
            .map(|s| s.map(String::from))
            .collect();
        v[5] = Some("spaceship".into());
        Some((f.clone(), Arc::new(StringArray::from(v)) as ArrayRef))
    });
    let err = read_err(&dir);
    assert_names(&err, &parquet, &["object_type", "row 5", "spaceship"]);

    let (dir, parquet, _) = scenario("av2-bad-dup");
    common::rewrite_columns(&parquet, |f, c| {
        if f.name() != "timestep" {
            return Some((f.clone(), c.clone()));
        }
        let mut v: Vec<i64> = c
            .as_primitive::<arrow_array::types::Int64Type>()
            .values()
            .to_vec();
        v[1] = v[0];
        Some((
            f.clone(),
            Arc::new(arrow_array::Int64Array::from(v)) as ArrayRef,
        ))
    });
    let err = read_err(&dir);
    assert_names(&err, &parquet, &["timestep", "row 1", "second row"]);
}

#[test]
fn large_utf8_and_dictionary_strings_are_accepted() {
    let (dir, parquet, _) = scenario("av2-large-utf8");
    let before = av2::read_scenario_dir(&dir).unwrap();
    let mut n = 0;
    common::rewrite_columns(&parquet, |f, c| {
        if f.data_type() != &DataType::Utf8 {
            return Some((f.clone(), c.clone()));
        }
        n += 1;
        let s = c.as_string::<i32>();
        // Alternate the two encodings over the string columns.
        if n % 2 == 0 {
            let large: LargeStringArray = s.iter().collect();
            Some((
                Field::new(f.name(), DataType::LargeUtf8, true),
                Arc::new(large) as ArrayRef,
            ))
        } else {
            let dict: DictionaryArray<arrow_array::types::Int32Type> = s.iter().collect();
            let dt = dict.data_type().clone();
            Some((Field::new(f.name(), dt, true), Arc::new(dict) as ArrayRef))
        }
    });
    assert_eq!(n, 6);
    let batch = common::read_batch(&parquet);
    let schema = batch.schema();
    let types: Vec<String> = schema
        .fields()
        .iter()
        .map(|f| f.data_type().to_string())
        .collect();
    assert!(types.iter().any(|t| t == "LargeUtf8"), "{types:?}");
    assert_eq!(av2::read_scenario_dir(&dir).unwrap(), before);
}

/// Edit the map JSON as a `serde_json::Value`.
fn edit_map(map: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(map).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(map, serde_json::to_vec(&v).unwrap()).unwrap();
}

#[test]
fn map_json_missing_fields() {
    let (dir, _, map) = scenario("av2-bad-map-field");
    edit_map(&map, |v| {
        v["lane_segments"]["101"]
            .as_object_mut()
            .unwrap()
            .remove("left_lane_boundary");
    });
    let err = read_err(&dir);
    assert!(matches!(err, Av2Error::Json { .. }), "{err}");
    assert_names(
        &err,
        &map,
        &["lane_segments.101", "missing field `left_lane_boundary`"],
    );

    let (dir, _, map) = scenario("av2-bad-map-neighbor");
    edit_map(&map, |v| {
        v["lane_segments"]["100"]
            .as_object_mut()
            .unwrap()
            .remove("right_neighbor_id");
    });
    assert_names(
        &read_err(&dir),
        &map,
        &["lane_segments.100", "right_neighbor_id"],
    );

    let (dir, _, map) = scenario("av2-bad-map-z");
    edit_map(&map, |v| {
        v["drivable_areas"]["300"]["area_boundary"][2]
            .as_object_mut()
            .unwrap()
            .remove("z");
    });
    assert_names(
        &read_err(&dir),
        &map,
        &["drivable_areas.300.area_boundary[2]", "`z`"],
    );

    let (dir, _, map) = scenario("av2-bad-map-dict");
    edit_map(&map, |v| {
        v.as_object_mut().unwrap().remove("pedestrian_crossings");
    });
    assert_names(&read_err(&dir), &map, &["pedestrian_crossings"]);
}

#[test]
fn map_json_bad_values() {
    // NaN is not JSON; Python's json module writes it anyway.
    let (dir, _, map) = scenario("av2-bad-map-nan");
    let text = std::fs::read_to_string(&map).unwrap();
    let damaged = text.replacen("\"x\":30.0", "\"x\":NaN", 1);
    assert_ne!(damaged, text);
    std::fs::write(&map, damaged).unwrap();
    assert_names(
        &read_err(&dir),
        &map,
        &["pedestrian_crossings.200.edge1[0].x"],
    );

    let (dir, _, map) = scenario("av2-bad-map-inf");
    let text = std::fs::read_to_string(&map).unwrap();
    std::fs::write(&map, text.replacen("\"x\":30.0", "\"x\":1e999", 1)).unwrap();
    assert_names(
        &read_err(&dir),
        &map,
        &["pedestrian_crossings.200.edge1[0].x"],
    );

    let (dir, _, map) = scenario("av2-bad-map-type");
    edit_map(&map, |v| {
        v["lane_segments"]["100"]["lane_type"] = "HOVERCRAFT".into()
    });
    assert_names(
        &read_err(&dir),
        &map,
        &["lane_segments.100.lane_type", "HOVERCRAFT"],
    );

    let (dir, _, map) = scenario("av2-bad-map-key");
    edit_map(&map, |v| v["lane_segments"]["100"]["id"] = 5.into());
    assert_names(
        &read_err(&dir),
        &map,
        &["lane_segments.100.id", "does not match"],
    );

    let (dir, _, map) = scenario("av2-bad-map-empty");
    edit_map(&map, |v| {
        v["lane_segments"]["101"]["right_lane_boundary"] = serde_json::json!([])
    });
    assert_names(
        &read_err(&dir),
        &map,
        &[
            "lane_segments.101.right_lane_boundary",
            "at least one point",
        ],
    );

    let (dir, _, map) = scenario("av2-bad-map-garbage");
    std::fs::write(&map, b"\x00\x01garbage").unwrap();
    assert_names(&read_err(&dir), &map, &[]);
    std::fs::write(&map, b"").unwrap();
    assert_names(&read_err(&dir), &map, &["EOF"]);
}

#[test]
fn scenario_folder_problems() {
    let (dir, _, map) = scenario("av2-bad-dir");
    std::fs::remove_file(&map).unwrap();
    let err = read_err(&dir);
    assert!(matches!(err, Av2Error::ScenarioDir { .. }), "{err}");
    assert!(err.to_string().contains("log_map_archive"), "{err}");

    let empty = testdata::temp_dir("av2-empty-split");
    let err = av2::find_scenario_dirs(std::slice::from_ref(&empty)).unwrap_err();
    assert!(
        err.to_string().contains(&empty.display().to_string()),
        "{err}"
    );
    let missing = empty.join("nope");
    assert!(matches!(
        av2::find_scenario_dirs(&[missing]),
        Err(Av2Error::Io { .. })
    ));
}

/// Set every row of the int64 column `name` to `f(row, old value)`.
fn map_ints(parquet: &Path, name: &str, f: impl Fn(usize, i64) -> i64) {
    common::rewrite_columns(parquet, |field, c| {
        if field.name() != name {
            return Some((field.clone(), c.clone()));
        }
        let v: Vec<i64> = c
            .as_primitive::<arrow_array::types::Int64Type>()
            .values()
            .iter()
            .enumerate()
            .map(|(i, x)| f(i, *x))
            .collect();
        Some((
            field.clone(),
            Arc::new(arrow_array::Int64Array::from(v)) as ArrayRef,
        ))
    });
}

#[test]
fn out_of_range_integers() {
    let (dir, parquet, _) = scenario("av2-bad-num-ts");
    map_ints(&parquet, "num_timestamps", |_, _| 1_000_000_000);
    assert_names(
        &read_err(&dir),
        &parquet,
        &["num_timestamps", "row 0", "outside"],
    );

    let (dir, parquet, _) = scenario("av2-bad-timestep");
    map_ints(&parquet, "timestep", |i, t| if i == 7 { 91 } else { t });
    assert_names(
        &read_err(&dir),
        &parquet,
        &["timestep", "row 7", "outside the valid range 0..91"],
    );

    let (dir, parquet, _) = scenario("av2-bad-category");
    map_ints(
        &parquet,
        "object_category",
        |i, c| if i == 2 { 7 } else { c },
    );
    assert_names(
        &read_err(&dir),
        &parquet,
        &["object_category", "row 2", "unknown track category 7"],
    );

    // A scenario-level value that changes between rows.
    let (dir, parquet, _) = scenario("av2-bad-num-ts-mixed");
    map_ints(
        &parquet,
        "num_timestamps",
        |i, n| if i == 40 { n + 1 } else { n },
    );
    assert_names(
        &read_err(&dir),
        &parquet,
        &["num_timestamps", "row 40", "differs"],
    );
}
