//! The agents a benchmark asks predictions for.

use scene::Scenario;

/// One agent to forecast.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// Index into `Scenario::tracks`.
    pub track_index: usize,
    /// WOMD `Track.id` (for AV2 scenes the numeric id the reader assigned).
    pub object_id: i32,
}

/// The benchmark's targets of a scene: the AV2 focal track for AV2 scenes (the only track the
/// single-agent challenge scores), otherwise WOMD `tracks_to_predict` in their stored order.
/// A `tracks_to_predict` entry pointing outside the tracks is skipped by
/// [`Scenario::validate`]'s contract; here it is an error in the caller's data, reported by
/// [`targets_checked`].
pub fn benchmark_targets(s: &Scenario) -> Vec<Target> {
    if let Some(focal) = s.av2.as_ref().map(|a| a.focal_track_id.as_str()) {
        return s
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.av2.as_ref().is_some_and(|a| a.track_id == focal))
            .map(|(i, t)| Target {
                track_index: i,
                object_id: t.id,
            })
            .collect();
    }
    s.tracks_to_predict
        .iter()
        .filter_map(|r| {
            s.tracks.get(r.track_index).map(|t| Target {
                track_index: r.track_index,
                object_id: t.id,
            })
        })
        .collect()
}

/// [`benchmark_targets`] that fails when a `tracks_to_predict` index is out of range or an AV2
/// scene has no focal track.
pub fn targets_checked(s: &Scenario) -> crate::Result<Vec<Target>> {
    let bad = |what: String| crate::PredictError::Scene {
        scenario_id: s.id.clone(),
        what,
    };
    if let Some(r) = s
        .tracks_to_predict
        .iter()
        .find(|r| r.track_index >= s.tracks.len())
    {
        return Err(bad(format!(
            "tracks_to_predict index {} out of range ({} tracks)",
            r.track_index,
            s.tracks.len()
        )));
    }
    let t = benchmark_targets(s);
    if s.av2.is_some() && t.is_empty() {
        return Err(bad("AV2 focal track not among the tracks".into()));
    }
    Ok(t)
}

/// Every track valid at the current step (for qualitative rendering or dense evaluation).
pub fn valid_now_targets(s: &Scenario) -> Vec<Target> {
    s.tracks
        .iter()
        .enumerate()
        .filter(|(_, t)| {
            t.states
                .get(s.current_time_index)
                .is_some_and(|st| st.valid)
        })
        .map(|(i, t)| Target {
            track_index: i,
            object_id: t.id,
        })
        .collect()
}
