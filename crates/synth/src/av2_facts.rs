//! What a synthetic scene on the AV2 time grid needs to look like a real AV2 scenario: a focal
//! track that is observed at all 110 steps (AV2 guarantees it, and its metrics score it), a
//! city, a map id and a UUID-form scenario id.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use scene::{Av2ScenarioInfo, Difficulty, RequiredPrediction, Scenario};

use crate::error::SynthError;

/// The six cities of AV2 motion forecasting, as its `city` column spells them.
pub const AV2_CITIES: [&str; 6] = [
    "austin",
    "dearborn",
    "miami",
    "palo-alto",
    "pittsburgh",
    "washington-dc",
];

fn fully_observed(s: &Scenario, track: usize) -> bool {
    s.tracks[track].states.iter().all(|st| st.valid)
}

/// Path length of a track over its valid states, metres.
fn travelled(s: &Scenario, track: usize) -> f64 {
    let pts: Vec<(f64, f64)> = s.tracks[track]
        .states
        .iter()
        .filter(|st| st.valid)
        .map(|st| (st.center_x, st.center_y))
        .collect();
    pts.windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum()
}

/// Makes the first track to predict a fully observed one: the first such track to predict,
/// else the fully observed track (not the SDC) that travels farthest, added in front (keeping
/// at most `max` tracks to predict). A scene without any fully observed track other than the
/// SDC is an error.
fn choose_focal(s: &mut Scenario, max: usize) -> Result<(), SynthError> {
    if let Some(i) = (0..s.tracks_to_predict.len())
        .find(|&i| fully_observed(s, s.tracks_to_predict[i].track_index))
    {
        let focal = s.tracks_to_predict.remove(i);
        s.tracks_to_predict.insert(0, focal);
        return Ok(());
    }
    let best = (0..s.tracks.len())
        .filter(|&t| Some(t) != s.sdc_track_index && fully_observed(s, t))
        .max_by(|&a, &b| travelled(s, a).total_cmp(&travelled(s, b)));
    let Some(track_index) = best else {
        return Err(SynthError::Config(format!(
            "scene {}: no track other than the SDC is observed at all {} steps, so it has no \
             AV2 focal track",
            s.id,
            s.num_steps()
        )));
    };
    s.tracks_to_predict.retain(|r| r.track_index != track_index);
    s.tracks_to_predict.insert(
        0,
        RequiredPrediction {
            track_index,
            difficulty: Difficulty::default(),
        },
    );
    s.tracks_to_predict.truncate(max.max(1));
    Ok(())
}

/// A version-4 UUID in its 8-4-4-4-12 hex form.
fn uuid_v4(rng: &mut ChaCha8Rng) -> String {
    let mut b: [u8; 16] = rng.random();
    b[6] = (b[6] & 0x0f) | 0x40;
    b[8] = (b[8] & 0x3f) | 0x80;
    let h: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &h[..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..]
    )
}

/// Scene `index` of the dataset with seed `seed` (generated on [`crate::world::Timeline::AV2`])
/// as an AV2 scenario: a fully observed focal track first in `tracks_to_predict`, a UUID
/// scenario id, a city, a map id and a slice id. Its random draws come from a stream of their
/// own, so the scene's tracks and map are those of [`crate::generate_scenario_on`].
pub fn as_av2_scenario(
    mut s: Scenario,
    seed: u64,
    index: u64,
    max_tracks_to_predict: usize,
) -> Result<Scenario, SynthError> {
    let mut rng = crate::world::fact_stream(seed, index);
    choose_focal(&mut s, max_tracks_to_predict)?;
    s.id = uuid_v4(&mut rng);
    let n = s.num_steps();
    let focal = s.tracks[s.tracks_to_predict[0].track_index].id;
    s.av2 = Some(Av2ScenarioInfo {
        city: AV2_CITIES[rng.random_range(0..AV2_CITIES.len())].to_string(),
        map_id: rng.random_range(10_000..100_000),
        slice_id: uuid_v4(&mut rng),
        start_timestamp: s.timestamps_seconds[0] * 1e9,
        end_timestamp: s.timestamps_seconds[n - 1] * 1e9,
        // The AV2 writer names a track by its WOMD id in decimal (the SDC "AV").
        focal_track_id: focal.to_string(),
    });
    Ok(s)
}
