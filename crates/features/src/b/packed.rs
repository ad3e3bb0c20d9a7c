//! The packed scene of variant B (stage 1 output, README 3.1): plain arrays named and shaped
//! like the reference's h5 datasets, and their safetensors file (`*.packed.safetensors`).
//!
//! Shapes use T = steps (91, or 11 for `history/`), A = agent slots (64 sim, 256 no-sim),
//! P = 1024 polylines, N = 20 nodes, L = 100 tl-lane entries, S = 40 stop points.

use std::path::Path;

use crate::error::{FeatureError, Result};
use crate::tensor::{Array, TensorFile};

/// Sim agent slots.
pub const N_AGENT: usize = 64;
/// No-sim agent slots.
pub const N_AGENT_NO_SIM: usize = 256;
/// Polyline slots.
pub const N_PL: usize = 1024;
/// Nodes per polyline.
pub const N_PL_NODE: usize = 20;
/// Polyline types (HPTR classes, README 3.3).
pub const N_PL_TYPE: usize = 11;
/// tl_lane entries per step.
pub const N_TL_LANE: usize = 100;
/// Stop-point entries per step.
pub const N_TL_STOP: usize = 40;
/// Traffic-light state classes.
pub const N_TL_STATE: usize = 5;
/// Trajectory classes of `agent/cmd`.
pub const N_CMD: usize = 8;
/// Steps of the full window (history + future).
pub const N_STEP: usize = 91;
/// History steps.
pub const N_HIST: usize = 11;
/// Index of the current step.
pub const STEP_CURRENT: usize = 10;

/// One group of agent arrays (`agent/*`, `history/agent/*`, `agent_no_sim/*`, ...).
///
/// Per-step arrays are row-major `[T, A]`; per-agent arrays `[A]`. `acc`, `yaw_rate` and
/// `role` are empty for the no-sim groups, which the reference does not give them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AgentBlock {
    pub steps: usize,
    pub slots: usize,
    /// `[T, A]`.
    pub valid: Vec<bool>,
    /// `[T, A]` scene-frame position, metres.
    pub pos: Vec<[f32; 2]>,
    /// `[T, A]` scene-frame velocity, m/s.
    pub vel: Vec<[f32; 2]>,
    /// `[T, A]` signed speed.
    pub spd: Vec<f32>,
    /// `[T, A]` (sim groups only).
    pub acc: Vec<f32>,
    /// `[T, A]` bbox yaw, rad, not wrapped.
    pub yaw_bbox: Vec<f32>,
    /// `[T, A]` (sim groups only).
    pub yaw_rate: Vec<f32>,
    /// `[A]` one-hot vehicle, pedestrian, cyclist.
    pub agent_type: Vec<[bool; 3]>,
    /// `[A]` sdc, interest, predict (sim groups only).
    pub role: Vec<[bool; 3]>,
    /// `[A]` length, width, height.
    pub size: Vec<[f32; 3]>,
    /// `[A]` WOMD id, -1 empty.
    pub object_id: Vec<i64>,
}

impl AgentBlock {
    /// An empty block of `steps` x `slots`; `sim` adds acc, yaw_rate and role.
    pub fn new(steps: usize, slots: usize, sim: bool) -> Self {
        let n = steps * slots;
        AgentBlock {
            steps,
            slots,
            valid: vec![false; n],
            pos: vec![[0.0; 2]; n],
            vel: vec![[0.0; 2]; n],
            spd: vec![0.0; n],
            acc: if sim { vec![0.0; n] } else { Vec::new() },
            yaw_bbox: vec![0.0; n],
            yaw_rate: if sim { vec![0.0; n] } else { Vec::new() },
            agent_type: vec![[false; 3]; slots],
            role: if sim {
                vec![[false; 3]; slots]
            } else {
                Vec::new()
            },
            size: vec![[0.0; 3]; slots],
            object_id: vec![-1; slots],
        }
    }

    /// Flat index of (step, slot).
    pub fn at(&self, step: usize, slot: usize) -> usize {
        step * self.slots + slot
    }
}

/// The map polylines (`map/*`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapBlock {
    /// `[P, N]`.
    pub valid: Vec<bool>,
    /// `[P]` one-hot of the 11 types.
    pub pl_type: Vec<[bool; N_PL_TYPE]>,
    /// `[P, N]` node start point, scene frame.
    pub pos: Vec<[f32; 2]>,
    /// `[P, N]` segment vector.
    pub dir: Vec<[f32; 2]>,
    /// `[P]` source feature id, -1 empty.
    pub id: Vec<i64>,
    /// xmin, xmax, ymin, ymax over valid nodes.
    pub boundary: [f32; 4],
}

/// Traffic lights of one step range (`tl_lane/*`, `tl_stop/*` or their `history/` copies).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TlBlock {
    pub steps: usize,
    /// `[T, L]`.
    pub lane_valid: Vec<bool>,
    /// `[T, L]` one-hot.
    pub lane_state: Vec<[bool; N_TL_STATE]>,
    /// `[T, L]` polyline index, -1 empty.
    pub lane_idx: Vec<i64>,
    /// `[T, S]`.
    pub stop_valid: Vec<bool>,
    /// `[T, S]` one-hot.
    pub stop_state: Vec<[bool; N_TL_STATE]>,
    /// `[T, S]` stop point, scene frame.
    pub stop_pos: Vec<[f32; 2]>,
    /// `[T, S]` first node vector of the lane.
    pub stop_dir: Vec<[f32; 2]>,
}

impl TlBlock {
    /// An empty block of `steps` steps.
    pub fn new(steps: usize) -> Self {
        TlBlock {
            steps,
            lane_valid: vec![false; steps * N_TL_LANE],
            lane_state: vec![[false; N_TL_STATE]; steps * N_TL_LANE],
            lane_idx: vec![-1; steps * N_TL_LANE],
            stop_valid: vec![false; steps * N_TL_STOP],
            stop_state: vec![[false; N_TL_STATE]; steps * N_TL_STOP],
            stop_pos: vec![[0.0; 2]; steps * N_TL_STOP],
            stop_dir: vec![[0.0; 2]; steps * N_TL_STOP],
        }
    }
}

/// A whole packed scene (README 3.1), validation layout (`agent/*` and `history/*`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PackedScene {
    pub scenario_id: String,
    /// Scene frame: world position and yaw of its origin (README 3.3).
    pub center: [f32; 2],
    pub yaw: f32,
    /// True when at least one polyline survived the map filter.
    pub with_map: bool,
    /// `agent/*` over 91 steps (interpolated).
    pub agent: AgentBlock,
    /// `[64]` `agent/cmd` one-hot (with the reference's un-swapped slot 0, README 3.9).
    pub cmd: Vec<[bool; N_CMD]>,
    /// `[64]` last valid [x, y, yaw, spd].
    pub goal: Vec<[f32; 4]>,
    /// `[64]` destination polyline: not computed (random and unused in the reference), -1.
    pub dest: Vec<i64>,
    /// `history/agent/*` over 11 steps.
    pub history_agent: AgentBlock,
    pub agent_no_sim: AgentBlock,
    pub history_agent_no_sim: AgentBlock,
    pub map: MapBlock,
    pub tl: TlBlock,
    pub history_tl: TlBlock,
    /// What this port did where the reference would have crashed or misbehaved (one line each;
    /// empty for scenes the reference packs).
    pub notes: Vec<String>,
}

fn flat<const K: usize, T: Copy>(v: &[[T; K]]) -> Vec<T> {
    v.iter().flat_map(|x| x.iter().copied()).collect()
}

fn chunks<const K: usize, T: Copy + Default>(v: &[T]) -> Vec<[T; K]> {
    v.chunks_exact(K)
        .map(|c| {
            let mut a = [T::default(); K];
            a.copy_from_slice(c);
            a
        })
        .collect()
}

fn put_agent(f: &mut TensorFile, prefix: &str, b: &AgentBlock) {
    let (t, a) = (b.steps, b.slots);
    f.insert(
        format!("{prefix}/valid"),
        Array::bool(&[t, a], b.valid.clone()),
    );
    f.insert(
        format!("{prefix}/pos"),
        Array::f32(&[t, a, 2], flat(&b.pos)),
    );
    f.insert(
        format!("{prefix}/vel"),
        Array::f32(&[t, a, 2], flat(&b.vel)),
    );
    f.insert(
        format!("{prefix}/spd"),
        Array::f32(&[t, a, 1], b.spd.clone()),
    );
    f.insert(
        format!("{prefix}/yaw_bbox"),
        Array::f32(&[t, a, 1], b.yaw_bbox.clone()),
    );
    if !b.acc.is_empty() {
        f.insert(
            format!("{prefix}/acc"),
            Array::f32(&[t, a, 1], b.acc.clone()),
        );
        f.insert(
            format!("{prefix}/yaw_rate"),
            Array::f32(&[t, a, 1], b.yaw_rate.clone()),
        );
        f.insert(
            format!("{prefix}/role"),
            Array::bool(&[a, 3], flat(&b.role)),
        );
    }
    f.insert(
        format!("{prefix}/type"),
        Array::bool(&[a, 3], flat(&b.agent_type)),
    );
    f.insert(format!("{prefix}/size"), Array::f32(&[a, 3], flat(&b.size)));
    f.insert(
        format!("{prefix}/object_id"),
        Array::i64(&[a], b.object_id.clone()),
    );
}

fn put_tl(f: &mut TensorFile, prefix: &str, b: &TlBlock) {
    let t = b.steps;
    f.insert(
        format!("{prefix}tl_lane/valid"),
        Array::bool(&[t, N_TL_LANE], b.lane_valid.clone()),
    );
    f.insert(
        format!("{prefix}tl_lane/state"),
        Array::bool(&[t, N_TL_LANE, N_TL_STATE], flat(&b.lane_state)),
    );
    f.insert(
        format!("{prefix}tl_lane/idx"),
        Array::i64(&[t, N_TL_LANE], b.lane_idx.clone()),
    );
    f.insert(
        format!("{prefix}tl_stop/valid"),
        Array::bool(&[t, N_TL_STOP], b.stop_valid.clone()),
    );
    f.insert(
        format!("{prefix}tl_stop/state"),
        Array::bool(&[t, N_TL_STOP, N_TL_STATE], flat(&b.stop_state)),
    );
    f.insert(
        format!("{prefix}tl_stop/pos"),
        Array::f32(&[t, N_TL_STOP, 2], flat(&b.stop_pos)),
    );
    f.insert(
        format!("{prefix}tl_stop/dir"),
        Array::f32(&[t, N_TL_STOP, 2], flat(&b.stop_dir)),
    );
}

/// Typed access to a tensor of a file, with the expected shape checked.
struct Reader<'a> {
    f: &'a TensorFile,
    path: &'a Path,
}

impl Reader<'_> {
    fn get(&self, name: &str, shape: &[usize]) -> Result<&Array> {
        let a = self.f.get(self.path, name)?;
        if a.shape != shape {
            return Err(FeatureError::Tensor {
                path: self.path.to_path_buf(),
                what: format!(
                    "tensor `{name}` has shape {:?}, expected {shape:?}",
                    a.shape
                ),
            });
        }
        Ok(a)
    }
    fn bad(&self, name: &str, dtype: &str) -> FeatureError {
        FeatureError::Tensor {
            path: self.path.to_path_buf(),
            what: format!("tensor `{name}` is not {dtype}"),
        }
    }
    fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        self.get(name, shape)?
            .as_f32()
            .map(<[f32]>::to_vec)
            .ok_or_else(|| self.bad(name, "F32"))
    }
    fn bools(&self, name: &str, shape: &[usize]) -> Result<Vec<bool>> {
        self.get(name, shape)?
            .as_bool()
            .map(<[bool]>::to_vec)
            .ok_or_else(|| self.bad(name, "BOOL"))
    }
    fn i64s(&self, name: &str, shape: &[usize]) -> Result<Vec<i64>> {
        self.get(name, shape)?
            .as_i64()
            .map(<[i64]>::to_vec)
            .ok_or_else(|| self.bad(name, "I64"))
    }

    fn agent(&self, prefix: &str, steps: usize, slots: usize, sim: bool) -> Result<AgentBlock> {
        let (t, a) = (steps, slots);
        let n = |k: &str| format!("{prefix}/{k}");
        Ok(AgentBlock {
            steps,
            slots,
            valid: self.bools(&n("valid"), &[t, a])?,
            pos: chunks(&self.f32s(&n("pos"), &[t, a, 2])?),
            vel: chunks(&self.f32s(&n("vel"), &[t, a, 2])?),
            spd: self.f32s(&n("spd"), &[t, a, 1])?,
            acc: if sim {
                self.f32s(&n("acc"), &[t, a, 1])?
            } else {
                Vec::new()
            },
            yaw_bbox: self.f32s(&n("yaw_bbox"), &[t, a, 1])?,
            yaw_rate: if sim {
                self.f32s(&n("yaw_rate"), &[t, a, 1])?
            } else {
                Vec::new()
            },
            agent_type: chunks(&self.bools(&n("type"), &[a, 3])?),
            role: if sim {
                chunks(&self.bools(&n("role"), &[a, 3])?)
            } else {
                Vec::new()
            },
            size: chunks(&self.f32s(&n("size"), &[a, 3])?),
            object_id: self.i64s(&n("object_id"), &[a])?,
        })
    }

    fn tl(&self, prefix: &str, t: usize) -> Result<TlBlock> {
        let n = |k: &str| format!("{prefix}{k}");
        Ok(TlBlock {
            steps: t,
            lane_valid: self.bools(&n("tl_lane/valid"), &[t, N_TL_LANE])?,
            lane_state: chunks(&self.bools(&n("tl_lane/state"), &[t, N_TL_LANE, N_TL_STATE])?),
            lane_idx: self.i64s(&n("tl_lane/idx"), &[t, N_TL_LANE])?,
            stop_valid: self.bools(&n("tl_stop/valid"), &[t, N_TL_STOP])?,
            stop_state: chunks(&self.bools(&n("tl_stop/state"), &[t, N_TL_STOP, N_TL_STATE])?),
            stop_pos: chunks(&self.f32s(&n("tl_stop/pos"), &[t, N_TL_STOP, 2])?),
            stop_dir: chunks(&self.f32s(&n("tl_stop/dir"), &[t, N_TL_STOP, 2])?),
        })
    }
}

impl PackedScene {
    /// The tensors of README 3.1 with the fixture names, dtypes and metadata.
    pub fn to_tensor_file(&self) -> TensorFile {
        let mut f = TensorFile::default();
        put_agent(&mut f, "agent", &self.agent);
        let a = self.agent.slots;
        f.insert("agent/cmd", Array::bool(&[a, N_CMD], flat(&self.cmd)));
        f.insert("agent/goal", Array::f32(&[a, 4], flat(&self.goal)));
        f.insert("agent/dest", Array::i64(&[a], self.dest.clone()));
        put_agent(&mut f, "history/agent", &self.history_agent);
        put_agent(&mut f, "agent_no_sim", &self.agent_no_sim);
        put_agent(&mut f, "history/agent_no_sim", &self.history_agent_no_sim);
        let m = &self.map;
        let p = m.id.len();
        f.insert("map/valid", Array::bool(&[p, N_PL_NODE], m.valid.clone()));
        f.insert("map/type", Array::bool(&[p, N_PL_TYPE], flat(&m.pl_type)));
        f.insert("map/pos", Array::f32(&[p, N_PL_NODE, 2], flat(&m.pos)));
        f.insert("map/dir", Array::f32(&[p, N_PL_NODE, 2], flat(&m.dir)));
        f.insert("map/id", Array::i64(&[p], m.id.clone()));
        f.insert("map/boundary", Array::f32(&[4], m.boundary.to_vec()));
        put_tl(&mut f, "", &self.tl);
        put_tl(&mut f, "history/", &self.history_tl);
        f.insert(
            "attr/scenario_center",
            Array::f32(&[2], self.center.to_vec()),
        );
        f.insert("attr/scenario_yaw", Array::f32(&[1], vec![self.yaw]));
        f.insert("attr/with_map", Array::bool(&[1], vec![self.with_map]));
        f.metadata
            .insert("scenario_id".into(), self.scenario_id.clone());
        f.metadata.insert(
            "scenario_center".into(),
            format!("[{}, {}]", self.center[0], self.center[1]),
        );
        f.metadata
            .insert("scenario_yaw".into(), self.yaw.to_string());
        f.metadata
            .insert("with_map".into(), self.with_map.to_string());
        if !self.notes.is_empty() {
            f.metadata.insert(
                "notes".into(),
                serde_json::to_string(&self.notes).unwrap_or_default(),
            );
        }
        f
    }

    /// Reads a packed file in the fixture layout (ours or the reference's); `path` labels
    /// errors. `agent/dest` is ignored.
    pub fn from_tensor_file(f: &TensorFile, path: &Path) -> Result<PackedScene> {
        let r = Reader { f, path };
        let a = N_AGENT;
        let b = N_AGENT_NO_SIM;
        let center = r.f32s("attr/scenario_center", &[2])?;
        Ok(PackedScene {
            scenario_id: f.metadata.get("scenario_id").cloned().unwrap_or_default(),
            center: [center[0], center[1]],
            yaw: r.f32s("attr/scenario_yaw", &[1])?[0],
            with_map: r.bools("attr/with_map", &[1])?[0],
            agent: r.agent("agent", N_STEP, a, true)?,
            cmd: chunks(&r.bools("agent/cmd", &[a, N_CMD])?),
            goal: chunks(&r.f32s("agent/goal", &[a, 4])?),
            dest: vec![-1; a],
            history_agent: r.agent("history/agent", N_HIST, a, true)?,
            agent_no_sim: r.agent("agent_no_sim", N_STEP, b, false)?,
            history_agent_no_sim: r.agent("history/agent_no_sim", N_HIST, b, false)?,
            map: MapBlock {
                valid: r.bools("map/valid", &[N_PL, N_PL_NODE])?,
                pl_type: chunks(&r.bools("map/type", &[N_PL, N_PL_TYPE])?),
                pos: chunks(&r.f32s("map/pos", &[N_PL, N_PL_NODE, 2])?),
                dir: chunks(&r.f32s("map/dir", &[N_PL, N_PL_NODE, 2])?),
                id: r.i64s("map/id", &[N_PL])?,
                boundary: {
                    let v = r.f32s("map/boundary", &[4])?;
                    [v[0], v[1], v[2], v[3]]
                },
            },
            tl: r.tl("", N_STEP)?,
            history_tl: r.tl("history/", N_HIST)?,
            notes: Vec::new(),
        })
    }

    /// Reads `*.packed.safetensors`.
    pub fn read(path: &Path) -> Result<PackedScene> {
        Self::from_tensor_file(&TensorFile::read(path)?, path)
    }
}
