//! Where a damaged `Scenario` record breaks. prost says *that* a record does not decode, naming
//! message types innermost first ("RoadLine.polyline: MapFeature.feature_data: ..."); a user
//! needs the field path with indices (`map_features[12].road_line.polyline[3]`) and the byte
//! where it breaks. [`locate`] walks the wire format against the Scenario schema
//! (`womd-format.md`) and returns the first fault in byte order.

/// How a field is encoded.
#[derive(Clone, Copy)]
enum Kind {
    Message(&'static [Field]),
    /// int32, int64, bool, enums.
    Varint,
    /// double.
    Fixed64,
    /// float.
    Fixed32,
    /// string (UTF-8 checked, as prost checks it).
    Text,
    /// bytes.
    Raw,
}

#[derive(Clone, Copy)]
struct Field {
    number: u32,
    name: &'static str,
    kind: Kind,
    repeated: bool,
}

const fn f(number: u32, name: &'static str, kind: Kind) -> Field {
    Field {
        number,
        name,
        kind,
        repeated: false,
    }
}

const fn r(number: u32, name: &'static str, kind: Kind) -> Field {
    Field {
        number,
        name,
        kind,
        repeated: true,
    }
}

use Kind::{Fixed32, Fixed64, Message, Raw, Text, Varint};

const MAP_POINT: &[Field] = &[f(1, "x", Fixed64), f(2, "y", Fixed64), f(3, "z", Fixed64)];
const OBJECT_STATE: &[Field] = &[
    f(2, "center_x", Fixed64),
    f(3, "center_y", Fixed64),
    f(4, "center_z", Fixed64),
    f(5, "length", Fixed32),
    f(6, "width", Fixed32),
    f(7, "height", Fixed32),
    f(8, "heading", Fixed32),
    f(9, "velocity_x", Fixed32),
    f(10, "velocity_y", Fixed32),
    f(11, "valid", Varint),
];
const TRACK: &[Field] = &[
    f(1, "id", Varint),
    f(2, "object_type", Varint),
    r(3, "states", Message(OBJECT_STATE)),
];
const LANE_STATE: &[Field] = &[
    f(1, "lane", Varint),
    f(2, "state", Varint),
    f(3, "stop_point", Message(MAP_POINT)),
];
const DYNAMIC_MAP_STATE: &[Field] = &[r(1, "lane_states", Message(LANE_STATE))];
const REQUIRED_PREDICTION: &[Field] = &[f(1, "track_index", Varint), f(2, "difficulty", Varint)];
const BOUNDARY: &[Field] = &[
    f(1, "lane_start_index", Varint),
    f(2, "lane_end_index", Varint),
    f(3, "boundary_feature_id", Varint),
    f(4, "boundary_type", Varint),
];
const NEIGHBOR: &[Field] = &[
    f(1, "feature_id", Varint),
    f(2, "self_start_index", Varint),
    f(3, "self_end_index", Varint),
    f(4, "neighbor_start_index", Varint),
    f(5, "neighbor_end_index", Varint),
    r(6, "boundaries", Message(BOUNDARY)),
];
const LANE: &[Field] = &[
    f(1, "speed_limit_mph", Fixed64),
    f(2, "type", Varint),
    f(3, "interpolating", Varint),
    r(8, "polyline", Message(MAP_POINT)),
    r(9, "entry_lanes", Varint),
    r(10, "exit_lanes", Varint),
    r(11, "left_neighbors", Message(NEIGHBOR)),
    r(12, "right_neighbors", Message(NEIGHBOR)),
    r(13, "left_boundaries", Message(BOUNDARY)),
    r(14, "right_boundaries", Message(BOUNDARY)),
];
const ROAD_LINE: &[Field] = &[f(1, "type", Varint), r(2, "polyline", Message(MAP_POINT))];
const STOP_SIGN: &[Field] = &[r(1, "lane", Varint), f(2, "position", Message(MAP_POINT))];
const POLYGON: &[Field] = &[r(1, "polygon", Message(MAP_POINT))];
const MAP_FEATURE: &[Field] = &[
    f(1, "id", Varint),
    f(3, "lane", Message(LANE)),
    f(4, "road_line", Message(ROAD_LINE)),
    f(5, "road_edge", Message(ROAD_LINE)),
    f(7, "stop_sign", Message(STOP_SIGN)),
    f(8, "crosswalk", Message(POLYGON)),
    f(9, "speed_bump", Message(POLYGON)),
    f(10, "driveway", Message(POLYGON)),
];
const SCENARIO: &[Field] = &[
    r(1, "timestamps_seconds", Fixed64),
    r(2, "tracks", Message(TRACK)),
    r(4, "objects_of_interest", Varint),
    f(5, "scenario_id", Text),
    f(6, "sdc_track_index", Varint),
    r(7, "dynamic_map_states", Message(DYNAMIC_MAP_STATE)),
    r(8, "map_features", Message(MAP_FEATURE)),
    f(10, "current_time_index", Varint),
    r(11, "tracks_to_predict", Message(REQUIRED_PREDICTION)),
];

// tf.train.Example (WOMD v1.0): a map<string, Feature> is a repeated entry {key, value}.
const BYTES_LIST: &[Field] = &[r(1, "value", Raw)];
const FLOAT_LIST: &[Field] = &[r(1, "value", Fixed32)];
const INT64_LIST: &[Field] = &[r(1, "value", Varint)];
const FEATURE: &[Field] = &[
    f(1, "bytes_list", Message(BYTES_LIST)),
    f(2, "float_list", Message(FLOAT_LIST)),
    f(3, "int64_list", Message(INT64_LIST)),
];
const FEATURE_ENTRY: &[Field] = &[f(1, "key", Text), f(2, "value", Message(FEATURE))];
const FEATURES: &[Field] = &[r(1, "feature", Message(FEATURE_ENTRY))];
const EXAMPLE: &[Field] = &[f(1, "features", Message(FEATURES))];

/// The first fault of a record that does not decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fault {
    /// Byte offset of the fault within the record's payload.
    pub offset: usize,
    /// The proto field path, e.g. `map_features[12].road_line.polyline[3]` (empty: the
    /// top-level message itself).
    pub field: String,
    pub what: String,
}

/// The first fault of the serialized `Scenario` in `bytes`, or `None` when its wire format is
/// sound (then whatever rejects it is about values, not structure).
pub fn locate(bytes: &[u8]) -> Option<Fault> {
    walk(bytes, 0, SCENARIO, "", RECURSION_LIMIT).err()
}

/// [`locate`] for a serialized `tf.train.Example` (WOMD v1.0 records).
pub fn locate_example(bytes: &[u8]) -> Option<Fault> {
    walk(bytes, 0, EXAMPLE, "", RECURSION_LIMIT).err()
}

const VARINT: u8 = 0;
const I64: u8 = 1;
const LEN: u8 = 2;
const I32: u8 = 5;

/// Reads a varint at `*pos` of `b`; `Err(what)` when it runs past the end or is too long.
fn varint(b: &[u8], pos: &mut usize) -> Result<u64, &'static str> {
    let mut v = 0u64;
    for i in 0..10 {
        let Some(&byte) = b.get(*pos) else {
            return Err("a varint runs past the end of its message");
        };
        *pos += 1;
        // The 10th byte holds bit 63 only (as prost decodes, a larger one overflows).
        if i == 9 && byte > 1 {
            return Err("a varint that overflows 64 bits");
        }
        v |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err("a varint longer than 10 bytes")
}

fn join(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_string()
    } else {
        format!("{path}.{name}")
    }
}

/// prost's recursion limit: nested messages and groups below the top-level message.
pub(super) const RECURSION_LIMIT: u32 = 100;

/// Checks the message `b` (at `base` within the record) against `schema`; `budget` is what is
/// left of prost's recursion limit at this message.
fn walk(b: &[u8], base: usize, schema: &[Field], path: &str, budget: u32) -> Result<(), Fault> {
    let mut pos = 0;
    let mut seen: Vec<(u32, usize)> = Vec::new();
    let fault = |at: usize, field: String, what: String| Fault {
        offset: base + at,
        field,
        what,
    };
    while pos < b.len() {
        let start = pos;
        let key = varint(b, &mut pos).map_err(|w| fault(start, path.into(), w.into()))?;
        // Keys are 32-bit (field numbers below 2^29), as prost decodes them.
        if key > u64::from(u32::MAX) {
            return Err(fault(
                start,
                path.into(),
                format!("field key {key} out of range"),
            ));
        }
        let (number, wire) = ((key >> 3) as u32, (key & 7) as u8);
        let known = schema.iter().find(|x| x.number == number);
        let name = match known {
            Some(x) if x.repeated => {
                let n = match seen.iter_mut().find(|(k, _)| *k == number) {
                    Some((_, n)) => {
                        *n += 1;
                        *n - 1
                    }
                    None => {
                        seen.push((number, 1));
                        0
                    }
                };
                join(path, &format!("{}[{n}]", x.name))
            }
            Some(x) => join(path, x.name),
            None => join(path, &format!("<field {number}>")),
        };
        if number == 0 {
            return Err(fault(start, path.into(), "field number 0".into()));
        }
        if let Some(x) = known {
            let expected: &[u8] = match (x.kind, x.repeated) {
                (Message(_) | Text | Raw, _) => &[LEN],
                (Varint, false) => &[VARINT],
                (Fixed64, false) => &[I64],
                (Fixed32, false) => &[I32],
                // Repeated scalars may come one by one or packed.
                (Varint, true) => &[VARINT, LEN],
                (Fixed64, true) => &[I64, LEN],
                (Fixed32, true) => &[I32, LEN],
            };
            if !expected.contains(&wire) {
                return Err(fault(
                    start,
                    name,
                    format!("wire type {wire}, expected {}", wire_names(expected)),
                ));
            }
        }
        if known.is_none() {
            // Skipped as prost skips unknown fields (groups included).
            skip_unknown(b, &mut pos, number, wire, budget).map_err(|w| fault(start, name, w))?;
            continue;
        }
        match wire {
            VARINT => {
                varint(b, &mut pos).map_err(|w| fault(start, name.clone(), w.into()))?;
            }
            I64 | I32 => {
                let n = if wire == I64 { 8 } else { 4 };
                if pos + n > b.len() {
                    return Err(fault(
                        start,
                        name,
                        format!(
                            "{n}-byte value, {} bytes left in the message",
                            b.len() - pos
                        ),
                    ));
                }
                pos += n;
            }
            LEN => {
                let len = varint(b, &mut pos).map_err(|w| fault(start, name.clone(), w.into()))?;
                let left = b.len() - pos;
                if len > left as u64 {
                    return Err(fault(
                        start,
                        name,
                        format!("length {len}, but {left} bytes left in the message"),
                    ));
                }
                let body = &b[pos..pos + len as usize];
                match known.map(|x| x.kind) {
                    Some(Message(inner)) => {
                        if budget == 0 {
                            return Err(fault(start, name, too_deep()));
                        }
                        walk(body, base + pos, inner, &name, budget - 1)?
                    }
                    Some(Text) if std::str::from_utf8(body).is_err() => {
                        return Err(fault(start, name, "a string that is not UTF-8".into()));
                    }
                    Some(Varint) => {
                        let mut p = 0;
                        while p < body.len() {
                            varint(body, &mut p).map_err(|w| {
                                fault(pos + p, name.clone(), format!("packed: {w}"))
                            })?;
                        }
                    }
                    Some(Fixed64) | Some(Fixed32) => {
                        let n = if matches!(known.map(|x| x.kind), Some(Fixed64)) {
                            8
                        } else {
                            4
                        };
                        if !body.len().is_multiple_of(n) {
                            return Err(fault(
                                start,
                                name,
                                format!("packed {n}-byte values in {} bytes", body.len()),
                            ));
                        }
                    }
                    _ => {}
                }
                pos += len as usize;
            }
            // (Known fields with a group wire type failed the wire-type check above.)
            _ => return Err(fault(start, name, format!("invalid wire type {wire}"))),
        }
    }
    Ok(())
}

fn too_deep() -> String {
    format!("nested more than {RECURSION_LIMIT} levels deep (the decoder's recursion limit)")
}

/// Steps over an unknown field whose key was just read, as prost's `skip_field` does: any
/// wire type but a stray end-group tag, groups up to their matching end tag.
pub(super) fn skip_unknown(
    b: &[u8],
    pos: &mut usize,
    number: u32,
    wire: u8,
    budget: u32,
) -> Result<(), String> {
    if budget == 0 {
        return Err(too_deep());
    }
    let n = match wire {
        VARINT => {
            varint(b, pos)?;
            0
        }
        I64 => 8,
        I32 => 4,
        LEN => varint(b, pos)?,
        3 => loop {
            let key = varint(b, pos)?;
            if key > u64::from(u32::MAX) {
                return Err(format!("field key {key} out of range inside a group"));
            }
            let (inner, inner_wire) = ((key >> 3) as u32, (key & 7) as u8);
            if inner_wire > 5 {
                return Err(format!("invalid wire type {inner_wire} inside a group"));
            }
            if inner == 0 {
                return Err("field number 0 inside a group".into());
            }
            if inner_wire == 4 {
                if inner != number {
                    return Err(format!(
                        "the group of field {number} ends with the end tag of field {inner}"
                    ));
                }
                break 0;
            }
            skip_unknown(b, pos, inner, inner_wire, budget - 1)?;
        },
        4 => return Err("an end-group tag without its start".into()),
        _ => return Err(format!("invalid wire type {wire}")),
    };
    if n > (b.len() - *pos) as u64 {
        return Err(format!(
            "length {n}, but {} bytes left in the message",
            b.len() - *pos
        ));
    }
    *pos += n as usize;
    Ok(())
}

fn wire_names(types: &[u8]) -> String {
    types
        .iter()
        .map(|t| match *t {
            VARINT => "0 (varint)",
            I64 => "1 (64-bit)",
            LEN => "2 (length-delimited)",
            I32 => "5 (32-bit)",
            _ => "?",
        })
        .collect::<Vec<_>>()
        .join(" or ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message as _;

    fn scenario() -> Vec<u8> {
        use crate::womd::proto;
        let point = |x: f64| proto::MapPoint {
            x: Some(x),
            y: Some(1.0),
            z: Some(0.0),
        };
        let s = proto::Scenario {
            scenario_id: Some("abc".into()),
            timestamps_seconds: vec![0.0, 0.1],
            tracks: vec![proto::Track {
                id: Some(1),
                object_type: Some(1),
                states: vec![proto::ObjectState::default(); 2],
            }],
            map_features: (0..3)
                .map(|i| proto::MapFeature {
                    id: Some(i),
                    feature_data: Some(proto::FeatureData::RoadLine(proto::RoadLine {
                        r#type: Some(1),
                        polyline: vec![point(1.0), point(2.0)],
                    })),
                })
                .collect(),
            ..Default::default()
        };
        s.encode_to_vec()
    }

    /// tf.Example: a map entry's value with a damaged float list is named by entry index.
    #[test]
    fn a_damaged_example_is_located() {
        use crate::womd::tf_example::{ExampleScene, FeatureValues};
        let mut features = std::collections::BTreeMap::new();
        features.insert("a".to_string(), FeatureValues::Float(vec![1.0, 2.0]));
        features.insert("b".to_string(), FeatureValues::Int64(vec![3]));
        features.insert(
            "scenario/id".to_string(),
            FeatureValues::Bytes(vec![b"x".to_vec()]),
        );
        let good = ExampleScene::from_features(features).unwrap().encode();
        assert_eq!(locate_example(&good), None);
        let cut = &good[..good.len() - 1];
        let fault = locate_example(cut).expect("a fault");
        // Entries in key order: a, b, scenario/id; the cut is in the last one.
        assert!(fault.field.starts_with("features"), "{fault:?}");
        assert!(fault.what.contains("bytes left"), "{fault:?}");
    }

    #[test]
    fn a_sound_record_has_no_fault() {
        assert_eq!(locate(&scenario()), None);
    }

    /// A damaged key inside the third map feature's polyline: the path names it with indices
    /// and the offset is the byte that was damaged.
    #[test]
    fn the_fault_is_named_by_field_path_and_byte() {
        let good = scenario();
        // The last MapPoint's `x` key (field 1, wire type 1 = 0x09) of the last map feature.
        let at = good.iter().rposition(|&b| b == 0x09).unwrap();
        let mut bad = good.clone();
        bad[at] = 0x0e; // field 1, wire type 6
        assert!(crate::womd::proto::Scenario::decode(bad.as_slice()).is_err());
        let fault = locate(&bad).unwrap();
        assert_eq!(fault.offset, at);
        assert_eq!(fault.field, "map_features[2].road_line.polyline[1].x");
        assert!(fault.what.contains("wire type 6"), "{}", fault.what);
        // A truncated record: the length of the last map feature runs past the end.
        let cut = &good[..good.len() - 3];
        let fault = locate(cut).unwrap();
        assert!(fault.field.starts_with("map_features[2]"), "{fault:?}");
        assert!(fault.what.contains("bytes left"), "{}", fault.what);
    }
}
