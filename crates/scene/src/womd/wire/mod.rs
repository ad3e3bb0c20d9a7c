//! The decoder of WOMD `Scenario` records: the protobuf wire format read straight into
//! [`Scenario`], with no intermediate messages (one allocation per repeated field), then checked
//! as [`super::convert::scenario_from_proto`] checks a prost message.
//!
//! It accepts what prost accepts, with the same values: the last occurrence of a scalar wins,
//! optional messages merge, a oneof member merges into the same member and replaces another,
//! repeated scalars come packed or one by one, unknown fields are skipped (groups included, up
//! to prost's recursion limit), strings are UTF-8 checked. That agreement is tested against
//! prost + `scenario_from_proto` on encoded scenes, on mutated records (below), on synthetic
//! worlds (`synth/tests/decoders.rs`) and in the fuzz target; prost itself is used for writing.
//!
//! A record is rejected in this order: a structural fault ([`WireFault::Malformed`]: the caller
//! asks [`super::locate`] where), no id or no timestamps ([`WireFault::NotAScenario`]), then the
//! first failed value check ([`WireFault::Invalid`]; value checks do not stop the walk, so that a
//! structural fault later in the record still wins).

mod cursor;
mod messages;
mod object_state;
#[cfg(test)]
mod tests;

use crate::scenario::*;
use cursor::{Malformed, WireCursor, WireResult, as_i32};
use messages::{dynamic_state, map_feature, required, track};

/// Why a record is not a scene.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum WireFault {
    /// The bytes are not a sound `Scenario` message; the decoder's own words.
    Malformed(&'static str),
    /// Sound, but without a `scenario_id` or `timestamps_seconds` (e.g. a tf.Example).
    NotAScenario,
    /// Sound, but a value fails a check: the scenario id and the element, field and value.
    Invalid { id: String, what: String },
}

/// The first failed value check of a message, as the message text (element, field, value).
/// Checks are cheap; the text is only built for the first failure.
#[derive(Default)]
struct Findings(Option<String>);

impl Findings {
    /// Keeps `what` unless a check failed before.
    fn note(&mut self, what: impl FnOnce() -> String) {
        if self.0.is_none() {
            self.0 = Some(what());
        }
    }

    /// The enum variant of `raw`; an undefined value is noted (`what` names the field) and
    /// read as the default.
    fn enum_value<T: Default>(
        &mut self,
        raw: i32,
        parse: fn(i32) -> Option<T>,
        what: impl FnOnce() -> String,
    ) -> T {
        parse(raw).unwrap_or_else(|| {
            self.note(|| format!("{}: enum value {raw} is not defined", what()));
            T::default()
        })
    }

    /// A nested message's finding, its field path prefixed by `path`.
    fn nested(&mut self, inner: Findings, path: impl FnOnce() -> String) {
        if let Some(what) = inner.0 {
            self.note(|| format!("{}{what}", path()));
        }
    }
}

/// Decodes and checks one `Scenario` record.
pub(super) fn decode(bytes: &[u8]) -> Result<Scenario, WireFault> {
    let mut found = Findings::default();
    let (s, id, fields) =
        read(bytes, &mut found).map_err(|Malformed(w)| WireFault::Malformed(w))?;
    let Some(id) = id.filter(|i| !i.is_empty()) else {
        return Err(WireFault::NotAScenario);
    };
    if s.timestamps_seconds.is_empty() {
        return Err(WireFault::NotAScenario);
    }
    check(s, id, fields, found)
}

/// The scalars of the top-level message that are checked once the walk is done.
struct TopFields {
    sdc: Option<i32>,
    current: i32,
    /// (track index, difficulty) of each `tracks_to_predict`.
    required: Vec<(i32, i32)>,
}

/// The walk over the top-level message: the scene (indices not yet set), its id, the scalars
/// still to check.
fn read(bytes: &[u8], found: &mut Findings) -> WireResult<(Scenario, Option<String>, TopFields)> {
    let mut b = WireCursor::new(bytes);
    let mut s = Scenario {
        source: SourceFormat::WomdScenario,
        ..Default::default()
    };
    let mut id: Option<String> = None;
    let mut top = TopFields {
        sdc: None,
        current: 0,
        required: Vec::new(),
    };
    while b.more() {
        let (tag, wt) = b.key()?;
        match tag {
            1 => b.doubles(wt, &mut s.timestamps_seconds)?,
            2 => {
                let t = track(
                    b.message(wt)?,
                    s.tracks.len(),
                    s.timestamps_seconds.len(),
                    found,
                )?;
                s.tracks.push(t);
            }
            4 => b.varints(wt, &mut s.objects_of_interest, as_i32)?,
            5 => {
                let raw = b.message(wt)?.b;
                let text = std::str::from_utf8(raw)
                    .map_err(|_| Malformed("a scenario_id that is not UTF-8"))?;
                id = Some(text.to_owned());
            }
            6 => top.sdc = Some(b.int32(wt)?),
            7 => {
                let d = dynamic_state(b.message(wt)?, s.dynamic_map_states.len(), found)?;
                s.dynamic_map_states.push(d);
            }
            8 => {
                let f = map_feature(b.message(wt)?, s.map_features.len(), found)?;
                s.map_features.push(f);
            }
            10 => top.current = b.int32(wt)?,
            11 => top.required.push(required(b.message(wt)?)?),
            _ => b.skip(tag, wt)?,
        }
    }
    Ok((s, id, top))
}

/// The value checks of `scenario_from_proto` on a walked record: the first finding of the
/// walk, then one state per timestamp, track indices, the current step, `Scenario::validate`.
fn check(
    mut s: Scenario,
    id: String,
    top: TopFields,
    found: Findings,
) -> Result<Scenario, WireFault> {
    s.id = id.clone();
    let invalid = |what: String| WireFault::Invalid {
        id: id.clone(),
        what,
    };
    if let Some(what) = found.0 {
        return Err(invalid(what));
    }
    let n = s.timestamps_seconds.len();
    if let Some((ti, t)) = s
        .tracks
        .iter()
        .enumerate()
        .find(|(_, t)| t.states.len() != n)
    {
        return Err(invalid(format!(
            "tracks[{ti}] (id {}): {} states but {n} timestamps",
            t.id,
            t.states.len()
        )));
    }
    let tracks = s.tracks.len();
    let index = |v: i32, what: &dyn Fn() -> String| {
        usize::try_from(v)
            .ok()
            .filter(|&i| i < tracks)
            .ok_or_else(|| invalid(format!("{} {v} is not a track index (0..{tracks})", what())))
    };
    s.sdc_track_index = top
        .sdc
        .map(|v| index(v, &|| "sdc_track_index".into()))
        .transpose()?;
    for (i, &(t, d)) in top.required.iter().enumerate() {
        let track_index = index(t, &|| format!("tracks_to_predict[{i}].track_index"))?;
        let difficulty = Difficulty::from_i32(d).ok_or_else(|| {
            invalid(format!(
                "tracks_to_predict[{i}].difficulty: enum value {d} is not defined"
            ))
        })?;
        s.tracks_to_predict.push(RequiredPrediction {
            track_index,
            difficulty,
        });
    }
    s.current_time_index = usize::try_from(top.current)
        .ok()
        .filter(|&c| c < n)
        .ok_or_else(|| invalid(format!("current_time_index {} outside 0..{n}", top.current)))?;
    s.validate().map_err(|e| {
        invalid(match e {
            crate::SceneError::Invalid { what, .. } => what,
            other => other.to_string(),
        })
    })?;
    Ok(s)
}
