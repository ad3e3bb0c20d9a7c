//! Direct protobuf wire decoding of one WOMD `Scenario` record into the scene model.
//!
//! [`super::decode_scenario`] tries this first: it reads the wire format straight into
//! [`Scenario`] (no intermediate `Option` messages, one allocation per repeated field) and then
//! runs the same checks as [`super::convert::scenario_from_proto`]. It accepts exactly what
//! prost accepts with the same values (last occurrence of a scalar wins, optional messages
//! merge, packed and unpacked repeated scalars, unknown fields skipped, UTF-8 checked) and gives
//! up ([`FallBackToProst`]) on anything else: malformed bytes, a failed check, or an encoding it leaves to
//! prost (groups, a second member of the `MapFeature` oneof). The caller then decodes with
//! prost, which produces the error message (or, for the rare encodings, the scene).

use crate::scenario::*;

/// The fast path gave up; decode with prost instead.
pub struct FallBackToProst;

type WireResult<T> = Result<T, FallBackToProst>;

const VARINT: u8 = 0;
const FIXED64: u8 = 1;
const LEN: u8 = 2;
const FIXED32: u8 = 5;

/// A cursor over one message's bytes.
struct WireCursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> WireCursor<'a> {
    fn new(b: &'a [u8]) -> Self {
        WireCursor { b, pos: 0 }
    }

    #[inline]
    fn more(&self) -> bool {
        self.pos < self.b.len()
    }

    /// LEB128, at most 10 bytes, the 10th at most 1 (prost's overflow rule).
    #[inline]
    fn varint(&mut self) -> WireResult<u64> {
        let mut v = 0u64;
        for i in 0..10 {
            let byte = *self.b.get(self.pos).ok_or(FallBackToProst)?;
            self.pos += 1;
            v |= u64::from(byte & 0x7f) << (7 * i);
            if byte < 0x80 {
                if i == 9 && byte > 1 {
                    return Err(FallBackToProst);
                }
                return Ok(v);
            }
        }
        Err(FallBackToProst)
    }

    /// (field number, wire type); groups and invalid wire types give up.
    #[inline]
    fn key(&mut self) -> WireResult<(u32, u8)> {
        let k = self.varint()?;
        if k > u64::from(u32::MAX) {
            return Err(FallBackToProst);
        }
        let wt = (k & 7) as u8;
        let tag = (k as u32) >> 3;
        if tag == 0 || !matches!(wt, VARINT | FIXED64 | LEN | FIXED32) {
            return Err(FallBackToProst);
        }
        Ok((tag, wt))
    }

    #[inline]
    fn take(&mut self, n: usize) -> WireResult<&'a [u8]> {
        if self.b.len() - self.pos < n {
            return Err(FallBackToProst);
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    #[inline]
    fn f64(&mut self) -> WireResult<f64> {
        let s = self.take(8)?;
        Ok(f64::from_le_bytes(
            s.try_into().map_err(|_| FallBackToProst)?,
        ))
    }

    #[inline]
    fn f32(&mut self) -> WireResult<f32> {
        let s = self.take(4)?;
        Ok(f32::from_le_bytes(
            s.try_into().map_err(|_| FallBackToProst)?,
        ))
    }

    #[inline]
    fn bytes(&mut self) -> WireResult<&'a [u8]> {
        let n = self.varint()?;
        if n > (self.b.len() - self.pos) as u64 {
            return Err(FallBackToProst);
        }
        self.take(n as usize)
    }

    fn skip(&mut self, wt: u8) -> WireResult<()> {
        match wt {
            VARINT => self.varint().map(|_| ()),
            FIXED64 => self.take(8).map(|_| ()),
            LEN => self.bytes().map(|_| ()),
            FIXED32 => self.take(4).map(|_| ()),
            _ => Err(FallBackToProst),
        }
    }

    // Typed field readers: the wire type must be the declared one.

    #[inline]
    fn double(&mut self, wt: u8) -> WireResult<f64> {
        if wt != FIXED64 {
            return Err(FallBackToProst);
        }
        self.f64()
    }

    #[inline]
    fn float(&mut self, wt: u8) -> WireResult<f32> {
        if wt != FIXED32 {
            return Err(FallBackToProst);
        }
        self.f32()
    }

    #[inline]
    fn int32(&mut self, wt: u8) -> WireResult<i32> {
        if wt != VARINT {
            return Err(FallBackToProst);
        }
        Ok(self.varint()? as i32)
    }

    #[inline]
    fn int64(&mut self, wt: u8) -> WireResult<i64> {
        if wt != VARINT {
            return Err(FallBackToProst);
        }
        Ok(self.varint()? as i64)
    }

    #[inline]
    fn boolean(&mut self, wt: u8) -> WireResult<bool> {
        if wt != VARINT {
            return Err(FallBackToProst);
        }
        Ok(self.varint()? != 0)
    }

    #[inline]
    fn message(&mut self, wt: u8) -> WireResult<WireCursor<'a>> {
        if wt != LEN {
            return Err(FallBackToProst);
        }
        Ok(WireCursor::new(self.bytes()?))
    }

    /// One occurrence of a repeated double (packed or not).
    fn doubles(&mut self, wt: u8, out: &mut Vec<f64>) -> WireResult<()> {
        match wt {
            LEN => {
                let mut s = WireCursor::new(self.bytes()?);
                out.reserve(s.b.len() / 8);
                while s.more() {
                    out.push(s.f64()?);
                }
                Ok(())
            }
            FIXED64 => {
                out.push(self.f64()?);
                Ok(())
            }
            _ => Err(FallBackToProst),
        }
    }

    /// One occurrence of a repeated varint field (packed or not), mapped by `f`.
    fn varints<T>(&mut self, wt: u8, out: &mut Vec<T>, f: fn(u64) -> T) -> WireResult<()> {
        match wt {
            LEN => {
                let mut s = WireCursor::new(self.bytes()?);
                while s.more() {
                    out.push(f(s.varint()?));
                }
                Ok(())
            }
            VARINT => {
                out.push(f(self.varint()?));
                Ok(())
            }
            _ => Err(FallBackToProst),
        }
    }
}

fn as_i32(v: u64) -> i32 {
    v as i32
}

fn as_i64(v: u64) -> i64 {
    v as i64
}

fn check<T>(v: Option<T>) -> WireResult<T> {
    v.ok_or(FallBackToProst)
}

/// `MapPoint`, merged into `p` (an optional message seen twice merges field by field).
fn map_point_into(mut b: WireCursor, p: &mut MapPoint) -> WireResult<()> {
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => p.x = b.double(wt)?,
            2 => p.y = b.double(wt)?,
            3 => p.z = b.double(wt)?,
            _ => b.skip(wt)?,
        }
    }
    Ok(())
}

fn map_point(b: WireCursor) -> WireResult<MapPoint> {
    // The usual encodings: x, y, z once each as one-byte keys, in any order (27 bytes).
    if let Ok(a) = <&[u8; 27]>::try_from(b.b) {
        let mut p = MapPoint::default();
        let mut seen = 0u8;
        for i in [0, 9, 18] {
            let v = le64(a, i + 1);
            match a[i] {
                0x09 => p.x = v,
                0x11 => p.y = v,
                0x19 => p.z = v,
                _ => break,
            }
            seen += 1;
        }
        if seen == 3 {
            return Ok(p);
        }
    }
    let mut p = MapPoint::default();
    map_point_into(b, &mut p)?;
    Ok(p)
}

#[inline]
fn le64(b: &[u8], i: usize) -> f64 {
    f64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}

#[inline]
fn le32(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"))
}

/// Key offsets of the two complete `ObjectState` layouts of real files (59 bytes: fields 2..=10
/// fixed, `valid` a one-byte varint), in field order 2, 3, ..., 11: written in field order,
/// and in reverse field order.
const STATE_KEYS: [u8; 10] = [0x11, 0x19, 0x21, 0x2d, 0x35, 0x3d, 0x45, 0x4d, 0x55, 0x58];
const STATE_FORWARD: [usize; 10] = [0, 9, 18, 27, 32, 37, 42, 47, 52, 57];
const STATE_REVERSE: [usize; 10] = [50, 41, 32, 27, 22, 17, 12, 7, 2, 0];

/// `ObjectState` in one of the layouts real files use (complete state in field order or in
/// reverse order; invalid state as `center_z` + `valid` in either order), read at fixed
/// offsets; `None` for any other layout.
#[inline]
fn object_state_layout(b: &[u8]) -> Option<ObjectState> {
    match b.len() {
        59 => {
            let at = if STATE_KEYS
                .iter()
                .zip(STATE_FORWARD)
                .all(|(&k, o)| b[o] == k)
            {
                STATE_FORWARD
            } else if STATE_KEYS
                .iter()
                .zip(STATE_REVERSE)
                .all(|(&k, o)| b[o] == k)
            {
                STATE_REVERSE
            } else {
                return None;
            };
            let v = b[at[9] + 1];
            if v >= 0x80 {
                return None;
            }
            Some(ObjectState {
                center_x: le64(b, at[0] + 1),
                center_y: le64(b, at[1] + 1),
                center_z: le64(b, at[2] + 1),
                length: le32(b, at[3] + 1),
                width: le32(b, at[4] + 1),
                height: le32(b, at[5] + 1),
                heading: le32(b, at[6] + 1) as f64,
                velocity_x: le32(b, at[7] + 1) as f64,
                velocity_y: le32(b, at[8] + 1) as f64,
                valid: v != 0,
            })
        }
        11 => {
            let (z, v) = if b[0] == 0x21 && b[9] == 0x58 {
                (1, 10)
            } else if b[0] == 0x58 && b[2] == 0x21 {
                (3, 1)
            } else {
                return None;
            };
            if b[v] >= 0x80 {
                return None;
            }
            Some(ObjectState {
                center_z: le64(b, z),
                valid: b[v] != 0,
                ..Default::default()
            })
        }
        _ => None,
    }
}

/// `ObjectState` when every key is one of its one-byte keys with the declared wire type and
/// `valid` is a one-byte varint (any field order, repeats: last wins); `None` otherwise.
#[inline]
fn object_state_simple(b: &[u8]) -> Option<ObjectState> {
    let mut s = ObjectState::default();
    let n = b.len();
    let mut i = 0;
    while i < n {
        let k = b[i];
        if k & 7 == FIXED64 {
            if i + 9 > n {
                return None;
            }
            let v = le64(b, i + 1);
            match k {
                0x11 => s.center_x = v,
                0x19 => s.center_y = v,
                0x21 => s.center_z = v,
                _ => return None,
            }
            i += 9;
        } else if k & 7 == FIXED32 {
            if i + 5 > n {
                return None;
            }
            let v = le32(b, i + 1);
            match k {
                0x2d => s.length = v,
                0x35 => s.width = v,
                0x3d => s.height = v,
                0x45 => s.heading = v as f64,
                0x4d => s.velocity_x = v as f64,
                0x55 => s.velocity_y = v as f64,
                _ => return None,
            }
            i += 5;
        } else if k == 0x58 && i + 2 <= n && b[i + 1] < 0x80 {
            s.valid = b[i + 1] != 0;
            i += 2;
        } else {
            return None;
        }
    }
    Some(s)
}

fn object_state(mut b: WireCursor) -> WireResult<ObjectState> {
    if let Some(s) = object_state_layout(b.b).or_else(|| object_state_simple(b.b)) {
        return Ok(s);
    }
    let mut s = ObjectState::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            2 => s.center_x = b.double(wt)?,
            3 => s.center_y = b.double(wt)?,
            4 => s.center_z = b.double(wt)?,
            5 => s.length = b.float(wt)?,
            6 => s.width = b.float(wt)?,
            7 => s.height = b.float(wt)?,
            8 => s.heading = b.float(wt)? as f64,
            9 => s.velocity_x = b.float(wt)? as f64,
            10 => s.velocity_y = b.float(wt)? as f64,
            11 => s.valid = b.boolean(wt)?,
            _ => b.skip(wt)?,
        }
    }
    Ok(s)
}

fn track(mut b: WireCursor, steps_hint: usize) -> WireResult<Track> {
    let (mut id, mut object_type) = (0i32, 0i32);
    let mut states = Vec::with_capacity(steps_hint);
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => id = b.int32(wt)?,
            2 => object_type = b.int32(wt)?,
            3 => states.push(object_state(b.message(wt)?)?),
            _ => b.skip(wt)?,
        }
    }
    Ok(Track {
        id,
        object_type: check(ObjectType::from_i32(object_type))?,
        states,
        av2: None,
    })
}

fn boundary(mut b: WireCursor) -> WireResult<BoundarySegment> {
    let mut s = BoundarySegment::default();
    let mut t = 0i32;
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => s.lane_start_index = b.int32(wt)?,
            2 => s.lane_end_index = b.int32(wt)?,
            3 => s.boundary_feature_id = b.int64(wt)?,
            4 => t = b.int32(wt)?,
            _ => b.skip(wt)?,
        }
    }
    s.boundary_type = check(RoadLineType::from_i32(t))?;
    Ok(s)
}

fn neighbor(mut b: WireCursor) -> WireResult<LaneNeighbor> {
    let mut n = LaneNeighbor::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => n.feature_id = b.int64(wt)?,
            2 => n.self_start_index = b.int32(wt)?,
            3 => n.self_end_index = b.int32(wt)?,
            4 => n.neighbor_start_index = b.int32(wt)?,
            5 => n.neighbor_end_index = b.int32(wt)?,
            6 => n.boundaries.push(boundary(b.message(wt)?)?),
            _ => b.skip(wt)?,
        }
    }
    Ok(n)
}

/// Repeated `MapPoint` field occurrence. The first one reserves room for as many points as
/// the rest of the message could hold (29 bytes each in the usual encoding).
fn push_point(b: &mut WireCursor, wt: u8, out: &mut Vec<MapPoint>) -> WireResult<()> {
    if out.is_empty() {
        out.reserve((b.b.len() - b.pos) / 29 + 1);
    }
    out.push(map_point(b.message(wt)?)?);
    Ok(())
}

fn lane(mut b: WireCursor) -> WireResult<LaneCenter> {
    let mut l = LaneCenter::default();
    let mut t = 0i32;
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => l.speed_limit_mph = b.double(wt)?,
            2 => t = b.int32(wt)?,
            3 => l.interpolating = b.boolean(wt)?,
            8 => push_point(&mut b, wt, &mut l.polyline)?,
            9 => b.varints(wt, &mut l.entry_lanes, as_i64)?,
            10 => b.varints(wt, &mut l.exit_lanes, as_i64)?,
            11 => l.left_neighbors.push(neighbor(b.message(wt)?)?),
            12 => l.right_neighbors.push(neighbor(b.message(wt)?)?),
            13 => l.left_boundaries.push(boundary(b.message(wt)?)?),
            14 => l.right_boundaries.push(boundary(b.message(wt)?)?),
            _ => b.skip(wt)?,
        }
    }
    l.lane_type = check(LaneType::from_i32(t))?;
    Ok(l)
}

/// `RoadLine` / `RoadEdge` (type = 1, polyline = 2): the raw type and the points.
fn line(mut b: WireCursor) -> WireResult<(i32, Vec<MapPoint>)> {
    let mut t = 0i32;
    let mut pts = Vec::new();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => t = b.int32(wt)?,
            2 => push_point(&mut b, wt, &mut pts)?,
            _ => b.skip(wt)?,
        }
    }
    Ok((t, pts))
}

fn stop_sign(mut b: WireCursor) -> WireResult<StopSign> {
    let mut s = StopSign::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => b.varints(wt, &mut s.lanes, as_i64)?,
            2 => map_point_into(b.message(wt)?, &mut s.position)?,
            _ => b.skip(wt)?,
        }
    }
    Ok(s)
}

fn polygon(mut b: WireCursor) -> WireResult<Vec<MapPoint>> {
    let mut pts = Vec::new();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => push_point(&mut b, wt, &mut pts)?,
            _ => b.skip(wt)?,
        }
    }
    Ok(pts)
}

fn map_feature(mut b: WireCursor) -> WireResult<MapFeature> {
    let mut id = 0i64;
    let mut kind = None;
    while b.more() {
        let (tag, wt) = b.key()?;
        let k = match tag {
            1 => {
                id = b.int64(wt)?;
                continue;
            }
            3 => MapFeatureKind::Lane(lane(b.message(wt)?)?),
            4 => {
                let (t, polyline) = line(b.message(wt)?)?;
                MapFeatureKind::RoadLine(RoadLine {
                    line_type: check(RoadLineType::from_i32(t))?,
                    polyline,
                })
            }
            5 => {
                let (t, polyline) = line(b.message(wt)?)?;
                MapFeatureKind::RoadEdge(RoadEdge {
                    edge_type: check(RoadEdgeType::from_i32(t))?,
                    polyline,
                })
            }
            7 => MapFeatureKind::StopSign(stop_sign(b.message(wt)?)?),
            8 => MapFeatureKind::Crosswalk(polygon(b.message(wt)?)?),
            9 => MapFeatureKind::SpeedBump(polygon(b.message(wt)?)?),
            10 => MapFeatureKind::Driveway(polygon(b.message(wt)?)?),
            _ => {
                b.skip(wt)?;
                continue;
            }
        };
        // A second oneof member merges (same kind) or replaces (other kind): left to prost.
        if kind.is_some() {
            return Err(FallBackToProst);
        }
        kind = Some(k);
    }
    Ok(MapFeature {
        id,
        kind: check(kind)?,
    })
}

fn lane_state(mut b: WireCursor) -> WireResult<TrafficSignalLaneState> {
    let mut s = TrafficSignalLaneState::default();
    let mut state = 0i32;
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => s.lane = b.int64(wt)?,
            2 => state = b.int32(wt)?,
            3 => map_point_into(b.message(wt)?, &mut s.stop_point)?,
            _ => b.skip(wt)?,
        }
    }
    s.state = check(SignalState::from_i32(state))?;
    Ok(s)
}

fn dynamic_state(mut b: WireCursor) -> WireResult<DynamicMapState> {
    let mut d = DynamicMapState::default();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => d.lane_states.push(lane_state(b.message(wt)?)?),
            _ => b.skip(wt)?,
        }
    }
    Ok(d)
}

/// (track index, difficulty) of a `RequiredPrediction`, unchecked.
fn required(mut b: WireCursor) -> WireResult<(i32, i32)> {
    let (mut index, mut difficulty) = (0i32, 0i32);
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => index = b.int32(wt)?,
            2 => difficulty = b.int32(wt)?,
            _ => b.skip(wt)?,
        }
    }
    Ok((index, difficulty))
}

/// Decodes and checks one `Scenario` record. `Err(FallBackToProst)` means: use the prost path.
pub fn decode(bytes: &[u8]) -> WireResult<Scenario> {
    let mut b = WireCursor::new(bytes);
    let mut s = Scenario {
        source: SourceFormat::WomdScenario,
        ..Default::default()
    };
    let mut id: Option<String> = None;
    let mut sdc: Option<i32> = None;
    let mut current = 0i32;
    let mut ttp: Vec<(i32, i32)> = Vec::new();
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => b.doubles(wt, &mut s.timestamps_seconds)?,
            2 => {
                let t = track(b.message(wt)?, s.timestamps_seconds.len())?;
                s.tracks.push(t);
            }
            4 => b.varints(wt, &mut s.objects_of_interest, as_i32)?,
            5 => {
                let raw = b.message(wt)?.b;
                id = Some(
                    std::str::from_utf8(raw)
                        .map_err(|_| FallBackToProst)?
                        .to_owned(),
                );
            }
            6 => sdc = Some(b.int32(wt)?),
            7 => s.dynamic_map_states.push(dynamic_state(b.message(wt)?)?),
            8 => s.map_features.push(map_feature(b.message(wt)?)?),
            10 => current = b.int32(wt)?,
            11 => ttp.push(required(b.message(wt)?)?),
            _ => b.skip(wt)?,
        }
    }
    // The checks of `decode_scenario` and `scenario_from_proto`.
    s.id = id.filter(|i| !i.is_empty()).ok_or(FallBackToProst)?;
    let n = s.timestamps_seconds.len();
    if n == 0 || s.tracks.iter().any(|t| t.states.len() != n) {
        return Err(FallBackToProst);
    }
    let index = |v: i32| {
        usize::try_from(v)
            .ok()
            .filter(|&i| i < s.tracks.len())
            .ok_or(FallBackToProst)
    };
    s.sdc_track_index = sdc.map(index).transpose()?;
    s.tracks_to_predict = ttp
        .iter()
        .map(|&(i, d)| {
            Ok(RequiredPrediction {
                track_index: index(i)?,
                difficulty: check(Difficulty::from_i32(d))?,
            })
        })
        .collect::<WireResult<_>>()?;
    s.current_time_index = usize::try_from(current)
        .ok()
        .filter(|&c| c < n)
        .ok_or(FallBackToProst)?;
    s.validate().map_err(|_| FallBackToProst)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use prost::Message;

    use super::*;
    use crate::womd::{proto, scenario_from_proto, scenario_to_proto};

    /// The prost path: decode + convert (the reference this decoder must equal).
    fn prost_path(bytes: &[u8]) -> Option<Scenario> {
        let msg = proto::Scenario::decode(bytes).ok()?;
        if msg.scenario_id.as_deref().is_none_or(str::is_empty) || msg.timestamps_seconds.is_empty()
        {
            return None;
        }
        scenario_from_proto(&msg).ok()
    }

    /// Both paths accept `bytes` and agree.
    fn agree(bytes: &[u8]) -> Scenario {
        let fast = decode(bytes).ok().expect("wire decoder accepts the record");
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

    #[test]
    fn what_the_fast_path_leaves_to_prost() {
        let s = rich_scenario();
        let good = scenario_to_proto(&s).encode_to_vec();
        // Truncated, a wrong wire type, invalid UTF-8 id, an undefined enum, and a second
        // oneof member: the fast path gives up (the caller then uses prost).
        let mut wrong_type = good.clone();
        int_field(5, 1, &mut wrong_type);
        let mut bad_utf8 = good.clone();
        len_field(5, &[0xff, 0xfe], &mut bad_utf8);
        let mut bad_enum = good.clone();
        let mut track = Vec::new();
        int_field(2, 9, &mut track);
        len_field(2, &track, &mut bad_enum);
        for bytes in [&good[..good.len() - 3], &wrong_type, &bad_utf8, &bad_enum] {
            assert!(decode(bytes).is_err());
            assert!(prost_path(bytes).is_none());
        }
        let mut two_kinds = Vec::new();
        len_field(5, b"x", &mut two_kinds);
        f64_field(1, 0.0, &mut two_kinds);
        let mut feature = Vec::new();
        len_field(9, &[], &mut feature);
        len_field(10, &[], &mut feature);
        len_field(8, &feature, &mut two_kinds);
        assert!(decode(&two_kinds).is_err());
        assert!(prost_path(&two_kinds).is_some());
        // Through the public entry point both records decode as prost decodes them.
        let rec = |data: Vec<u8>| crate::tfrecord::Record {
            index: 0,
            offset: 0,
            data,
        };
        let path = std::path::Path::new("<test>");
        assert_eq!(
            crate::womd::decode_scenario(path, &rec(two_kinds.clone())).expect("decodes"),
            prost_path(&two_kinds).expect("decodes")
        );
        assert!(crate::womd::decode_scenario(path, &rec(bad_enum)).is_err());
    }
}
