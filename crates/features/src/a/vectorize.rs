//! Variant A, stage 1: one scene's raw arrays -> per-target `vector_data` rows `[N, 48]`
//! (kbrodt `prerender.py --use-vectorize`), float16 as the reference stores them.
//!
//! Rules (fixture README 2.4): agent rows first (every slot with a valid history step gets a
//! global index; one row per valid step), then road rows (valid roadgraph samples grouped by id in
//! ascending order, thinned to {first, last, every 3rd}). Agent coordinates are rotated in float32
//! with a fused multiply-add (the reference's "fma" kernel, the one the fixtures were made with),
//! road coordinates in float64; the whole array is rounded once to float16 at the end.

use half::f16;

use super::example::{CURRENT, ExampleArrays, FUTURE_STEPS, HISTORY_STEPS};
use crate::error::{FeatureError, Result};
use crate::f16round::f16_from_f64;
use crate::frame::Frame;

fn f16_of(x: f32) -> f16 {
    f16_from_f64(x as f64)
}

/// Columns per `vector_data` row.
pub const COLS: usize = 48;
/// Column of the time index of agent rows.
pub const COL_TIME: usize = 43;
/// Column of the polyline / agent "global index".
pub const COL_GLOBAL: usize = 44;

/// `vector_data`: row-major `[rows, 48]` float16.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorData {
    pub rows: usize,
    pub data: Vec<f16>,
}

impl VectorData {
    /// Row `r` as 48 float16 values.
    pub fn row(&self, r: usize) -> &[f16] {
        &self.data[r * COLS..(r + 1) * COLS]
    }
}

/// Which agents become samples.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum TargetSelection {
    /// The reference rule (`validate=True`): `tracks_to_predict` slots valid at the current
    /// step, in slot order. Use it for evaluation and for reference-equal training.
    #[default]
    TracksToPredict,
    /// Every agent valid at the current step (more training samples per scene).
    AllValidNow,
    /// Explicit slots; a slot that is not valid now is an error (no frame can be built).
    Slots(Vec<usize>),
}

/// One stage-1 sample: the npz of the reference prerender.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorSample {
    pub scenario_id: String,
    /// Position among the scene's samples (the reference's `{i:05d}` index).
    pub prerender_index: usize,
    /// Agent slot in the scene arrays.
    pub slot: usize,
    /// WOMD `state/id` (float32 as stored).
    pub object_id: f32,
    /// WOMD `state/type` (float32 as stored).
    pub self_type: f32,
    pub frame: Frame,
    pub vector_data: VectorData,
    /// `[80]` future positions in the target frame (float32).
    pub gt_future: Vec<[f32; 2]>,
    /// `[80]` future validity (0/1).
    pub gt_future_avail: Vec<i64>,
    /// `[80]` future positions in the world frame (invalid steps keep the source fill).
    pub gt_future_world: Vec<[f32; 2]>,
    /// The target's recorded velocity at the current step in the target frame (m/s), for the
    /// constant-velocity baseline of validation ([`crate::kinematics`]).
    pub velocity: [f32; 2],
}

/// The slots that become samples under `selection`, in sample order.
pub fn select_targets(ex: &ExampleArrays, selection: &TargetSelection) -> Result<Vec<usize>> {
    let now = |j: usize| ex.valid[j * HISTORY_STEPS + CURRENT];
    Ok(match selection {
        TargetSelection::TracksToPredict => (0..ex.num_agents)
            .filter(|&j| ex.tracks_to_predict[j] && now(j))
            .collect(),
        TargetSelection::AllValidNow => (0..ex.num_agents).filter(|&j| now(j)).collect(),
        TargetSelection::Slots(s) => {
            for &j in s {
                if j >= ex.num_agents || !now(j) {
                    return Err(FeatureError::NoSample {
                        scene: ex.scenario_id.clone(),
                        what: format!(
                            "requested target slot {j} is not an agent valid at the current step"
                        ),
                    });
                }
            }
            s.clone()
        }
    })
}

/// The scene-level part shared by all targets: which rows exist and their frame-free columns.
struct SceneRows {
    /// (slot, step, global index) per agent row.
    agent_rows: Vec<(usize, usize, usize)>,
    /// (sample index, group k) per kept road row.
    road_rows: Vec<(usize, usize)>,
    n_global_agents: usize,
}

fn check_finite(ex: &ExampleArrays) -> Result<()> {
    for j in 0..ex.num_agents {
        for t in 0..HISTORY_STEPS {
            let i = j * HISTORY_STEPS + t;
            if !ex.valid[i] {
                continue;
            }
            let vals = [
                ("x", ex.x[i]),
                ("y", ex.y[i]),
                ("speed", ex.speed[i]),
                ("vel_yaw", ex.vel_yaw[i]),
                ("bbox_yaw", ex.bbox_yaw[i]),
            ];
            if let Some((name, v)) = vals.iter().find(|(_, v)| !v.is_finite()) {
                return Err(FeatureError::BadValue {
                    scene: ex.scenario_id.clone(),
                    what: format!("agent slot {j} step {t}: valid state has {name} = {v}"),
                });
            }
        }
        let t = ex.object_type[j];
        if !(t == 0.0 || t == 1.0 || t == 2.0 || t == 3.0 || t == 4.0) {
            return Err(FeatureError::BadValue {
                scene: ex.scenario_id.clone(),
                what: format!("agent slot {j}: state/type {t} is not one of 0..4"),
            });
        }
        if !ex.id[j].is_finite() {
            return Err(FeatureError::BadValue {
                scene: ex.scenario_id.clone(),
                what: format!("agent slot {j}: state/id is {}", ex.id[j]),
            });
        }
    }
    for i in 0..ex.road_x.len() {
        if !ex.road_valid[i] {
            continue;
        }
        if !(ex.road_x[i].is_finite() && ex.road_y[i].is_finite()) {
            return Err(FeatureError::BadValue {
                scene: ex.scenario_id.clone(),
                what: format!(
                    "roadgraph sample {i}: valid sample at ({}, {})",
                    ex.road_x[i], ex.road_y[i]
                ),
            });
        }
        // 13 + type must stay left of the time column.
        if !(0..30).contains(&ex.road_type[i]) {
            return Err(FeatureError::BadValue {
                scene: ex.scenario_id.clone(),
                what: format!(
                    "roadgraph sample {i}: type {} outside 0..29",
                    ex.road_type[i]
                ),
            });
        }
    }
    Ok(())
}

fn scene_rows(ex: &ExampleArrays) -> SceneRows {
    let mut agent_rows = Vec::new();
    let mut g = 0;
    for j in 0..ex.num_agents {
        let steps: Vec<usize> = (0..HISTORY_STEPS)
            .filter(|&t| ex.valid[j * HISTORY_STEPS + t])
            .collect();
        if steps.is_empty() {
            continue;
        }
        agent_rows.extend(steps.into_iter().map(|t| (j, t, g)));
        g += 1;
    }
    // Group valid samples by id (ascending), stored order within a group.
    let mut valid: Vec<usize> = (0..ex.road_x.len()).filter(|&i| ex.road_valid[i]).collect();
    valid.sort_by_key(|&i| ex.road_id[i]); // stable: keeps stored order inside a group
    let mut road_rows = Vec::new();
    let mut k = 0;
    let mut start = 0;
    while start < valid.len() {
        let id = ex.road_id[valid[start]];
        let mut end = start;
        while end < valid.len() && ex.road_id[valid[end]] == id {
            end += 1;
        }
        let n = end - start;
        for (q, &i) in valid[start..end].iter().enumerate() {
            if q == 0 || q == n - 1 || q % 3 == 0 {
                road_rows.push((i, k));
            }
        }
        k += 1;
        start = end;
    }
    SceneRows {
        agent_rows,
        road_rows,
        n_global_agents: g,
    }
}

/// Stage 1 for every selected target of one scene.
pub fn vectorize(ex: &ExampleArrays, selection: &TargetSelection) -> Result<Vec<VectorSample>> {
    ex.check_shapes()?;
    check_finite(ex)?;
    let targets = select_targets(ex, selection)?;
    let rows = scene_rows(ex);
    Ok(targets
        .iter()
        .enumerate()
        .map(|(i, &slot)| vectorize_target(ex, &rows, i, slot))
        .collect())
}

fn vectorize_target(ex: &ExampleArrays, rows: &SceneRows, index: usize, a: usize) -> VectorSample {
    let cur = a * HISTORY_STEPS + CURRENT;
    let frame = Frame::new([ex.x[cur], ex.y[cur]], ex.bbox_yaw[cur]);
    let psi = frame.yaw;
    let n_rows = rows.agent_rows.len() + rows.road_rows.len();
    let mut data = vec![f16::ZERO; n_rows * COLS];
    let one = f16::ONE;
    let target_id = ex.id[a];
    for (r, &(j, t, g)) in rows.agent_rows.iter().enumerate() {
        let i = j * HISTORY_STEPS + t;
        let row = &mut data[r * COLS..(r + 1) * COLS];
        let [lx, ly] = frame.to_local_f32([ex.x[i], ex.y[i]]);
        row[0] = f16_of(lx);
        row[1] = f16_of(ly);
        row[2] = f16_of(ex.speed[i]);
        row[3] = f16_of(ex.vel_yaw[i] - psi);
        row[4] = f16_of(ex.bbox_yaw[i] - psi);
        row[5] = f16_of(ex.length[j]);
        row[6] = f16_of(ex.width[j]);
        row[7 + ex.object_type[j] as usize] = one;
        row[COL_TIME] = f16_of(t as f32);
        row[COL_GLOBAL] = f16_from_f64(g as f64);
        row[45] = if ex.id[j] == target_id {
            one
        } else {
            f16::ZERO
        };
        row[46] = if ex.tracks_to_predict[j] {
            one
        } else {
            f16::ZERO
        };
        row[47] = f16_of(ex.id[j]);
    }
    let base = rows.agent_rows.len();
    for (r, &(i, k)) in rows.road_rows.iter().enumerate() {
        let row = &mut data[(base + r) * COLS..(base + r + 1) * COLS];
        let [lx, ly] = frame.to_local_f64([ex.road_x[i], ex.road_y[i]]);
        row[0] = f16_from_f64(lx);
        row[1] = f16_from_f64(ly);
        row[13 + ex.road_type[i] as usize] = one;
        row[COL_GLOBAL] = f16_from_f64((rows.n_global_agents + k) as f64);
    }
    let mut gt_future = Vec::with_capacity(FUTURE_STEPS);
    let mut gt_future_world = Vec::with_capacity(FUTURE_STEPS);
    let mut gt_future_avail = Vec::with_capacity(FUTURE_STEPS);
    for s in 0..FUTURE_STEPS {
        let i = a * FUTURE_STEPS + s;
        let p = [ex.future_x[i], ex.future_y[i]];
        gt_future.push(frame.to_local_f32(p));
        gt_future_world.push(p);
        gt_future_avail.push(i64::from(ex.future_valid[i]));
    }
    VectorSample {
        scenario_id: ex.scenario_id.clone(),
        prerender_index: index,
        slot: a,
        object_id: target_id,
        self_type: ex.object_type[a],
        frame,
        vector_data: VectorData { rows: n_rows, data },
        gt_future,
        gt_future_avail,
        gt_future_world,
        velocity: {
            // speed and direction of travel (not of the box) relative to the frame's heading
            let (speed, angle) = (ex.speed[cur] as f64, (ex.vel_yaw[cur] - psi) as f64);
            [(speed * angle.cos()) as f32, (speed * angle.sin()) as f32]
        },
    }
}
