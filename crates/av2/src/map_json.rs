//! The `log_map_archive_<id>.json` schema (serde), read and written in file order.
//!
//! The three top-level objects are keyed by the feature id as a string; the entries keep the
//! order they have in the file (the AV2 API iterates them in that order), so they are held as
//! ordered lists of `(key, value)` rather than in a sorted map.

use std::fmt;
use std::marker::PhantomData;

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One map point as stored in the JSON (`{"x":..,"y":..,"z":..}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JsonPoint {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A lane segment (`lane_segments.<id>`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonLaneSegment {
    pub id: i64,
    pub is_intersection: bool,
    pub lane_type: String,
    pub left_lane_boundary: Vec<JsonPoint>,
    pub right_lane_boundary: Vec<JsonPoint>,
    pub left_lane_mark_type: String,
    pub right_lane_mark_type: String,
    /// `null` when there is no neighbour. The key itself is required: a plain `Option` field
    /// would silently read a missing key as "no neighbour", `deserialize_with` keeps serde's
    /// "missing field" error.
    #[serde(deserialize_with = "required_nullable")]
    pub left_neighbor_id: Option<i64>,
    #[serde(deserialize_with = "required_nullable")]
    pub right_neighbor_id: Option<i64>,
    pub predecessors: Vec<i64>,
    pub successors: Vec<i64>,
    pub centerline: Vec<JsonPoint>,
}

/// A pedestrian crossing (`pedestrian_crossings.<id>`): two opposite edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonCrossing {
    pub id: i64,
    pub edge1: Vec<JsonPoint>,
    pub edge2: Vec<JsonPoint>,
}

/// A drivable area (`drivable_areas.<id>`): its boundary polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonDrivableArea {
    pub id: i64,
    pub area_boundary: Vec<JsonPoint>,
}

/// The whole map archive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonMap {
    pub drivable_areas: Entries<JsonDrivableArea>,
    pub lane_segments: Entries<JsonLaneSegment>,
    pub pedestrian_crossings: Entries<JsonCrossing>,
}

fn required_nullable<'de, D: Deserializer<'de>>(d: D) -> Result<Option<i64>, D::Error> {
    Option::<i64>::deserialize(d)
}

/// A JSON object read as an ordered list of `(key, value)` entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Entries<T>(pub Vec<(String, T)>);

impl<T> Default for Entries<T> {
    fn default() -> Self {
        Entries(Vec::new())
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Entries<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = Entries<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object keyed by feature id")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::with_capacity(m.size_hint().unwrap_or(0));
                while let Some(k) = m.next_key::<String>()? {
                    let v = m.next_value::<T>()?;
                    out.push((k, v));
                }
                Ok(Entries(out))
            }
        }
        d.deserialize_map(V(PhantomData))
    }
}

impl<T: Serialize> Serialize for Entries<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// Lane types the AV2 API knows (`LaneType`).
pub const LANE_TYPES: [&str; 3] = ["VEHICLE", "BIKE", "BUS"];

/// Lane mark types the AV2 API knows (`LaneMarkType`).
pub const LANE_MARK_TYPES: [&str; 15] = [
    "DASH_SOLID_YELLOW",
    "DASH_SOLID_WHITE",
    "DASHED_WHITE",
    "DASHED_YELLOW",
    "DOUBLE_SOLID_YELLOW",
    "DOUBLE_SOLID_WHITE",
    "DOUBLE_DASH_YELLOW",
    "DOUBLE_DASH_WHITE",
    "SOLID_YELLOW",
    "SOLID_WHITE",
    "SOLID_DASH_WHITE",
    "SOLID_DASH_YELLOW",
    "SOLID_BLUE",
    "NONE",
    "UNKNOWN",
];
