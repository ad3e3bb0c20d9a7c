//! The raw per-scene arrays that variant A's stage 1 reads, with the dtypes of the WOMD v1.0
//! `tf.Example` layout (float32 states, 0/1 validity, float32 ids and types).
//!
//! Two sources fill it: a decoded `tf.Example` ([`ExampleArrays::from_example`], the
//! reference's input, bit-exact) and a [`scene::Scenario`] ([`ExampleArrays::from_scenario`],
//! the equivalent rules for WOMD Scenario protos and AV2 scenes; differences listed there).

use scene::womd::tf_example::ExampleScene;
use scene::{MapFeatureKind, Scenario};

use crate::error::{FeatureError, Result};

/// History steps (10 past + current).
pub const HISTORY_STEPS: usize = 11;
/// Future steps (0.1 .. 8.0 s).
pub const FUTURE_STEPS: usize = 80;
/// Index of the current step inside the history.
pub const CURRENT: usize = 10;

/// Per-agent history and future arrays plus the roadgraph samples of one scene.
///
/// Agent arrays are row-major `[agent, step]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExampleArrays {
    pub scenario_id: String,
    /// Number of agent slots (128 in WOMD v1.0).
    pub num_agents: usize,
    /// `[agent, 11]` history (past 10 + current), float32 as stored.
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub speed: Vec<f32>,
    pub vel_yaw: Vec<f32>,
    pub bbox_yaw: Vec<f32>,
    pub valid: Vec<bool>,
    /// `[agent]` current-step box length / width.
    pub length: Vec<f32>,
    pub width: Vec<f32>,
    /// `[agent]` WOMD object id and type, float32 as in `state/id` / `state/type`.
    pub id: Vec<f32>,
    pub object_type: Vec<f32>,
    pub tracks_to_predict: Vec<bool>,
    /// `[agent, 80]` future positions and validity.
    pub future_x: Vec<f32>,
    pub future_y: Vec<f32>,
    pub future_valid: Vec<bool>,
    /// `[sample]` roadgraph samples (x, y of `roadgraph_samples/xyz`).
    pub road_x: Vec<f32>,
    pub road_y: Vec<f32>,
    pub road_id: Vec<i64>,
    pub road_type: Vec<i64>,
    pub road_valid: Vec<bool>,
}

fn floats<'a>(ex: &'a ExampleScene, key: &str, want: usize) -> Result<&'a [f32]> {
    let v = ex
        .floats(key)
        .map_err(|e| FeatureError::bad_input(&ex.scenario_id, key, e.to_string()))?;
    if v.len() != want {
        return Err(FeatureError::bad_input(
            &ex.scenario_id,
            key,
            format!("has {} values, expected {want}", v.len()),
        ));
    }
    Ok(v)
}

fn ints<'a>(ex: &'a ExampleScene, key: &str, want: Option<usize>) -> Result<&'a [i64]> {
    let v = ex
        .ints(key)
        .map_err(|e| FeatureError::bad_input(&ex.scenario_id, key, e.to_string()))?;
    if let Some(want) = want
        && v.len() != want
    {
        return Err(FeatureError::bad_input(
            &ex.scenario_id,
            key,
            format!("has {} values, expected {want}", v.len()),
        ));
    }
    Ok(v)
}

/// 0/1 flags; any other value is an error rather than a guess.
fn flags(scene: &str, key: &str, v: &[i64]) -> Result<Vec<bool>> {
    v.iter()
        .enumerate()
        .map(|(i, &x)| match x {
            0 => Ok(false),
            1 => Ok(true),
            other => Err(FeatureError::bad_input(
                scene,
                key,
                format!("value {other} at index {i}, expected 0 or 1"),
            )),
        })
        .collect()
}

/// Interleaves `[agent, past 10]` and `[agent, 1]` into `[agent, 11]`.
fn join_history<T: Copy>(past: &[T], current: &[T], n: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(n * HISTORY_STEPS);
    for a in 0..n {
        out.extend_from_slice(&past[a * CURRENT..(a + 1) * CURRENT]);
        out.push(current[a]);
    }
    out
}

impl ExampleArrays {
    /// The arrays of a decoded WOMD v1.0 `tf.Example`, exactly as stored.
    pub fn from_example(ex: &ExampleScene) -> Result<Self> {
        let sid = ex.scenario_id.as_str();
        let id = ex
            .floats("state/id")
            .map_err(|e| FeatureError::bad_input(sid, "state/id", e.to_string()))?;
        let n = id.len();
        let hist = |name: &str| -> Result<Vec<f32>> {
            let past = floats(ex, &format!("state/past/{name}"), n * CURRENT)?;
            let cur = floats(ex, &format!("state/current/{name}"), n)?;
            Ok(join_history(past, cur, n))
        };
        let past_valid = ints(ex, "state/past/valid", Some(n * CURRENT))?;
        let cur_valid = ints(ex, "state/current/valid", Some(n))?;
        let valid = flags(
            sid,
            "state/{past,current}/valid",
            &join_history(past_valid, cur_valid, n),
        )?;
        let ttp = ints(ex, "state/tracks_to_predict", Some(n))?;
        let fut_valid = ints(ex, "state/future/valid", Some(n * FUTURE_STEPS))?;
        let xyz = ex
            .floats("roadgraph_samples/xyz")
            .map_err(|e| FeatureError::bad_input(sid, "roadgraph_samples/xyz", e.to_string()))?;
        if xyz.len() % 3 != 0 {
            return Err(FeatureError::bad_input(
                sid,
                "roadgraph_samples/xyz",
                format!("{} values, not a multiple of 3", xyz.len()),
            ));
        }
        let ns = xyz.len() / 3;
        let road_valid = ints(ex, "roadgraph_samples/valid", Some(ns))?;
        Ok(ExampleArrays {
            scenario_id: sid.to_string(),
            num_agents: n,
            x: hist("x")?,
            y: hist("y")?,
            speed: hist("speed")?,
            vel_yaw: hist("vel_yaw")?,
            bbox_yaw: hist("bbox_yaw")?,
            valid,
            length: floats(ex, "state/current/length", n)?.to_vec(),
            width: floats(ex, "state/current/width", n)?.to_vec(),
            id: id.to_vec(),
            object_type: floats(ex, "state/type", n)?.to_vec(),
            tracks_to_predict: flags(sid, "state/tracks_to_predict", ttp)?,
            future_x: floats(ex, "state/future/x", n * FUTURE_STEPS)?.to_vec(),
            future_y: floats(ex, "state/future/y", n * FUTURE_STEPS)?.to_vec(),
            future_valid: flags(sid, "state/future/valid", fut_valid)?,
            road_x: xyz.iter().step_by(3).copied().collect(),
            road_y: xyz.iter().skip(1).step_by(3).copied().collect(),
            road_id: ints(ex, "roadgraph_samples/id", Some(ns))?.to_vec(),
            road_type: ints(ex, "roadgraph_samples/type", Some(ns))?.to_vec(),
            road_valid: flags(sid, "roadgraph_samples/valid", road_valid)?,
        })
    }

    /// The equivalent arrays of a [`Scenario`] (WOMD Scenario proto, AV2, synthetic).
    ///
    /// Rules (the v1.0 converter is not available, see the fixture README section 6):
    /// - agents: every track, in track order (no 128-slot limit); history = the 11 steps ending at
    ///   `current_time_index`, future = the next 80 steps (steps past the end are invalid, e.g.
    ///   AV2 has only 60); steps before the start of the scene are invalid.
    /// - speed = |v| and vel_yaw = atan2(vy, vx) computed in float64 then stored float32 (the
    ///   Scenario has no speed fields); length/width of the current step (WOMD's -1 fill when
    ///   invalid); tracks_to_predict from `Scenario::tracks_to_predict`.
    /// - roadgraph samples: every map-feature point (Scenario maps are already sampled at
    ///   about 0.5 m like v1.0), v1.0 type codes: lane 0..3 = lane type, road line 6..13,
    ///   road edge 15/16, stop sign 17, crosswalk 18, speed bump 19, driveway 20; AV2 drivable
    ///   areas become road edges (15). Unknown-type road lines/edges keep code 5/14 (unused by
    ///   the tokens, which only use lane centres).
    ///
    /// Differences to the tf.Example path: v1.0 stores at most 20000 samples and 128 agents,
    /// and resamples/truncates some polylines; lane tokens may therefore differ slightly.
    pub fn from_scenario(s: &Scenario) -> Result<Self> {
        let n = s.tracks.len();
        let now = s.current_time_index as isize;
        let mut out = ExampleArrays {
            scenario_id: s.id.clone(),
            num_agents: n,
            ..Default::default()
        };
        let ttp: std::collections::HashSet<usize> =
            s.tracks_to_predict.iter().map(|r| r.track_index).collect();
        for (ti, t) in s.tracks.iter().enumerate() {
            let state_at = |step: isize| {
                if step < 0 {
                    None
                } else {
                    t.states.get(step as usize).filter(|st| st.valid)
                }
            };
            for k in 0..HISTORY_STEPS as isize {
                let st = state_at(now - CURRENT as isize + k);
                match st {
                    Some(st) => {
                        out.x.push(st.center_x as f32);
                        out.y.push(st.center_y as f32);
                        out.speed.push(st.velocity_x.hypot(st.velocity_y) as f32);
                        out.vel_yaw.push(st.velocity_y.atan2(st.velocity_x) as f32);
                        out.bbox_yaw.push(st.heading as f32);
                        out.valid.push(true);
                    }
                    None => {
                        // WOMD's fill for invalid states.
                        out.x.push(-1.0);
                        out.y.push(-1.0);
                        out.speed.push(-1.0);
                        out.vel_yaw.push(-1.0);
                        out.bbox_yaw.push(-1.0);
                        out.valid.push(false);
                    }
                }
            }
            match state_at(now) {
                Some(st) => {
                    out.length.push(st.length);
                    out.width.push(st.width);
                }
                None => {
                    out.length.push(-1.0);
                    out.width.push(-1.0);
                }
            }
            out.id.push(t.id as f32);
            out.object_type.push(t.object_type as i32 as f32);
            out.tracks_to_predict.push(ttp.contains(&ti));
            for k in 1..=FUTURE_STEPS as isize {
                match state_at(now + k) {
                    Some(st) => {
                        out.future_x.push(st.center_x as f32);
                        out.future_y.push(st.center_y as f32);
                        out.future_valid.push(true);
                    }
                    None => {
                        out.future_x.push(-1.0);
                        out.future_y.push(-1.0);
                        out.future_valid.push(false);
                    }
                }
            }
        }
        for f in &s.map_features {
            let code = match &f.kind {
                MapFeatureKind::Lane(l) => l.lane_type as i64,
                MapFeatureKind::RoadLine(l) => l.line_type as i64 + 5,
                MapFeatureKind::RoadEdge(e) => e.edge_type as i64 + 14,
                MapFeatureKind::StopSign(_) => 17,
                MapFeatureKind::Crosswalk(_) => 18,
                MapFeatureKind::SpeedBump(_) => 19,
                MapFeatureKind::Driveway(_) => 20,
                MapFeatureKind::DrivableArea(_) => 15,
            };
            for p in f.kind.points() {
                out.road_x.push(p.x as f32);
                out.road_y.push(p.y as f32);
                out.road_id.push(f.id);
                out.road_type.push(code);
                out.road_valid.push(true);
            }
        }
        Ok(out)
    }

    /// Checks that every array has the length implied by `num_agents` and the sample count.
    pub fn check_shapes(&self) -> Result<()> {
        let n = self.num_agents;
        let ns = self.road_x.len();
        let checks: [(&str, usize, usize); 18] = [
            ("x", self.x.len(), n * HISTORY_STEPS),
            ("y", self.y.len(), n * HISTORY_STEPS),
            ("speed", self.speed.len(), n * HISTORY_STEPS),
            ("vel_yaw", self.vel_yaw.len(), n * HISTORY_STEPS),
            ("bbox_yaw", self.bbox_yaw.len(), n * HISTORY_STEPS),
            ("valid", self.valid.len(), n * HISTORY_STEPS),
            ("length", self.length.len(), n),
            ("width", self.width.len(), n),
            ("id", self.id.len(), n),
            ("type", self.object_type.len(), n),
            ("tracks_to_predict", self.tracks_to_predict.len(), n),
            ("future_x", self.future_x.len(), n * FUTURE_STEPS),
            ("future_y", self.future_y.len(), n * FUTURE_STEPS),
            ("future_valid", self.future_valid.len(), n * FUTURE_STEPS),
            ("road_y", self.road_y.len(), ns),
            ("road_id", self.road_id.len(), ns),
            ("road_type", self.road_type.len(), ns),
            ("road_valid", self.road_valid.len(), ns),
        ];
        for (field, got, want) in checks {
            if got != want {
                return Err(FeatureError::bad_input(
                    &self.scenario_id,
                    field,
                    format!("has {got} values, expected {want}"),
                ));
            }
        }
        Ok(())
    }
}
