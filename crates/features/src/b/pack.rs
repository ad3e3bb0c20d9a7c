//! Variant B stage 1 (README 3.3): a [`Scenario`] -> [`PackedScene`], equal to the reference's
//! validation packing (`pack_h5_womd.py --dataset validation`).
//!
//! Order of the reference, kept here: collect map / signals / agents in world frame (float32
//! storage), swap the SDC into slot 0, move everything into the scene frame (SDC pose at step
//! 0), filter the map (box, short polylines, distance halving) to 1024 polylines, re-pack the
//! traffic lights onto the reduced map, filter agents on the 11-step history to 64 sim agents,
//! and interpolate the sim agents' gaps. Where the reference crashes this port does something
//! defined and records it in [`PackedScene::notes`] (see the crate README section of
//! [`crate::b`]).

use scene::{ObjectType, Scenario, SignalState};

use super::pack_map::{MapSlot, chunk_polylines, collect_polylines, pl_type};
use super::packed::*;
use crate::error::{FeatureError, Result};
use crate::frame::cos_sin_f32;
use crate::rng::Rng;

/// Training-time random scene frame (`--rand-pos`, `--rand-yaw` of the reference packer,
/// defaults 50 m and 3.14 rad there): the centre moves by U(-pos, pos) per axis and the yaw
/// by U(-yaw, yaw), drawn from `seed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneJitter {
    pub pos: f32,
    pub yaw: f32,
    pub seed: u64,
}

/// Options of [`pack_scenario`]. The default is the reference's validation packing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PackOptions {
    pub scene_jitter: Option<SceneJitter>,
}

/// Map filter distance, metres.
const THRESH_MAP: f32 = 120.0;
/// Agent filter distance, metres.
const THRESH_AGENT: f32 = 120.0;
/// Most lane states per step the reference can hold.
const N_TL_MAX: usize = 40;

/// World-frame agent arrays of all tracks (the reference's 1300-slot episode arrays).
struct Episode {
    n: usize,
    /// `[n, 91]` (indexed with [`Episode::at`]).
    valid: Vec<bool>,
    pos: Vec<[f32; 3]>,
    vel: Vec<[f32; 2]>,
    spd: Vec<f32>,
    yaw: Vec<f32>,
    agent_type: Vec<[bool; 3]>,
    role: Vec<[bool; 3]>,
    size: Vec<[f32; 3]>,
    goal: Vec<[f32; 4]>,
    /// Indexed by the original track index (not swapped, README 3.9).
    cmd: Vec<[bool; N_CMD]>,
    id: Vec<i64>,
}

impl Episode {
    /// Flat index of (step `k`, slot `i`): slot-major, so one track's steps are contiguous.
    fn at(&self, k: usize, i: usize) -> usize {
        i * N_STEP + k
    }
    fn swap_slots(&mut self, a: usize, b: usize) {
        for k in 0..N_STEP {
            let (ia, ib) = (self.at(k, a), self.at(k, b));
            self.valid.swap(ia, ib);
            self.pos.swap(ia, ib);
            self.vel.swap(ia, ib);
            self.spd.swap(ia, ib);
            self.yaw.swap(ia, ib);
        }
        self.agent_type.swap(a, b);
        self.role.swap(a, b);
        self.size.swap(a, b);
        self.goal.swap(a, b);
        self.id.swap(a, b);
    }
}

/// numpy's float32 `np.mod` (sign of the divisor).
fn mod_f32(a: f32, b: f32) -> f32 {
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) { m + b } else { m }
    } else {
        0.0f32.copysign(b)
    }
}

/// `np.unwrap` of a float32 series (period 2 pi, float32 arithmetic).
pub fn unwrap_f32(p: &[f32]) -> Vec<f32> {
    let pi = std::f64::consts::PI as f32;
    let period = (2.0 * std::f64::consts::PI) as f32;
    let mut out = p.to_vec();
    let mut cum = 0.0f32;
    for k in 1..p.len() {
        let dd = p[k] - p[k - 1];
        let mut m = mod_f32(dd + pi, period) - pi;
        if m == -pi && dd > 0.0 {
            m = pi;
        }
        let corr = if dd.abs() < pi { 0.0 } else { m - dd };
        cum += corr;
        out[k] = p[k] + cum;
    }
    out
}

/// SciPy `interp1d` (linear) at the integer step `x` from float32 knots: the slope is the
/// float32 difference widened, the result float64 (README 3.3 "Interpolation"). The
/// definition [`fill_sim`] computes incrementally (the tests compare both).
#[cfg(test)]
fn interp(knots: &[usize], y: &[f32], x: usize) -> f64 {
    let idx = knots.partition_point(|&k| k < x).clamp(1, knots.len() - 1);
    let (lo, hi) = (idx - 1, idx);
    let slope = (y[hi] - y[lo]) as f64 / (knots[hi] - knots[lo]) as f64;
    slope * (x - knots[lo]) as f64 + y[lo] as f64
}

/// The WOMD trajectory class as the packer computes it (README 3.3 `cmd`), float32.
fn classify(valid: &[bool], pos: &[[f32; 3]], yaw: &[f32], spd: &[f32]) -> usize {
    let i0 = valid.iter().position(|&v| v).unwrap_or(0);
    let i1 = valid.iter().rposition(|&v| v).unwrap_or(valid.len() - 1);
    let x = pos[i1][0] - pos[i0][0];
    let y = pos[i1][1] - pos[i0][1];
    let disp = (x * x + y * y).sqrt();
    let (c, s) = cos_sin_f32(-yaw[i0]);
    let dx = x * c - y * s;
    let dy = x * s + y * c;
    let hd = (yaw[i1] - yaw[i0]) as f64;
    let max_speed = spd[i0].max(spd[i1]) as f64;
    let (dx, dy, disp) = (dx as f64, dy as f64, disp as f64);
    // The reference's literal (not pi / 6).
    #[allow(clippy::approx_constant)]
    const HD: f64 = 0.5236;
    if max_speed < 2.0 && disp < 5.0 {
        return 0;
    }
    if hd.abs() < HD {
        if dy.abs() < 5.0 {
            return 1;
        }
        return if dy > 0.0 { 2 } else { 3 };
    }
    if hd < -HD && dy < 0.0 {
        return if dx < -5.0 { 6 } else { 7 };
    }
    if dx < -5.0 { 4 } else { 5 }
}

fn check_finite(s: &Scenario) -> Result<()> {
    let bad = |what: String| FeatureError::BadValue {
        scene: s.id.clone(),
        what,
    };
    for (ti, t) in s.tracks.iter().enumerate() {
        // Fast path: a sum of finite values is finite or overflows; a NaN or infinity makes it
        // non-finite. Only then look for the offending state.
        let sum = t
            .states
            .iter()
            .filter(|st| st.valid)
            .fold(0.0f64, |acc, st| {
                acc + (st.center_x
                    + st.center_y
                    + st.center_z
                    + st.heading
                    + st.velocity_x
                    + st.velocity_y
                    + st.length as f64
                    + st.width as f64
                    + st.height as f64)
                    * 0.0
            });
        if sum == 0.0 {
            continue;
        }
        for (k, st) in t.states.iter().enumerate() {
            let vals = [
                st.center_x,
                st.center_y,
                st.center_z,
                st.heading,
                st.velocity_x,
                st.velocity_y,
                st.length as f64,
                st.width as f64,
                st.height as f64,
            ];
            if st.valid && vals.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "track {ti} (id {}) step {k}: non-finite state value",
                    t.id
                )));
            }
        }
    }
    for mf in &s.map_features {
        let points = mf.kind.points();
        if points
            .iter()
            .fold(0.0f64, |acc, p| acc + (p.x + p.y + p.z) * 0.0)
            == 0.0
        {
            continue;
        }
        if points
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(bad(format!("map feature {}: non-finite point", mf.id)));
        }
    }
    Ok(())
}

/// The row-vector transform of the reference (`p R^T + t`, float64), R = Rz(-yaw).
struct SceneTransform {
    m: [[f64; 2]; 2],
    t: [f64; 2],
    dyaw: f32,
}

impl SceneTransform {
    fn new(center: [f32; 2], yaw: f32) -> Self {
        let a = -(yaw as f64);
        let (ck, sk) = (a.cos(), a.sin());
        let m = [[ck, -sk], [sk, ck]];
        let (cx, cy) = (-(center[0] as f64), -(center[1] as f64));
        let t = [m[0][0] * cx + m[0][1] * cy, m[1][0] * cx + m[1][1] * cy];
        SceneTransform {
            m,
            t,
            dyaw: sk.atan2(ck) as f32,
        }
    }
    fn point(&self, p: [f32; 2]) -> [f32; 2] {
        let (x, y) = (p[0] as f64, p[1] as f64);
        [
            (x * self.m[0][0] + y * self.m[0][1] + self.t[0]) as f32,
            (x * self.m[1][0] + y * self.m[1][1] + self.t[1]) as f32,
        ]
    }
    fn vector(&self, p: [f32; 2]) -> [f32; 2] {
        let (x, y) = (p[0] as f64, p[1] as f64);
        [
            (x * self.m[0][0] + y * self.m[0][1]) as f32,
            (x * self.m[1][0] + y * self.m[1][1]) as f32,
        ]
    }
}

fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    (dx * dx + dy * dy).sqrt()
}

fn dist3(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

fn min_dist2(points: &[[f32; 2]], p: [f32; 2]) -> f32 {
    points
        .iter()
        .map(|&q| dist2(q, p))
        .fold(f32::INFINITY, f32::min)
}

/// Reads the tracks into world-frame episode arrays over the 91-step window
/// `current - 10 ..= current + 80` (steps outside the scene are invalid).
fn collect_agents(s: &Scenario, notes: &mut Vec<String>) -> Episode {
    let n = s.tracks.len();
    let base = s.current_time_index - STEP_CURRENT;
    let mut e = Episode {
        n,
        valid: vec![false; N_STEP * n],
        pos: vec![[0.0; 3]; N_STEP * n],
        vel: vec![[0.0; 2]; N_STEP * n],
        spd: vec![0.0; N_STEP * n],
        yaw: vec![0.0; N_STEP * n],
        agent_type: vec![[false; 3]; n],
        role: vec![[false; 3]; n],
        size: vec![[0.0; 3]; n],
        goal: vec![[0.0; 4]; n],
        cmd: vec![[false; N_CMD]; n],
        id: vec![-1; n],
    };
    let ttp: Vec<usize> = s.tracks_to_predict.iter().map(|r| r.track_index).collect();
    for (i, t) in s.tracks.iter().enumerate() {
        e.id[i] = t.id as i64;
        match t.object_type {
            ObjectType::Vehicle => e.agent_type[i][0] = true,
            ObjectType::Pedestrian => e.agent_type[i][1] = true,
            ObjectType::Cyclist => e.agent_type[i][2] = true,
            // object_type - 1 = -1 indexes the last column.
            ObjectType::Unset => e.agent_type[i][2] = true,
            ObjectType::Other => notes.push(format!(
                "track {i} (id {}) is TYPE_OTHER (reference: IndexError); packed with no type bit",
                t.id
            )),
        }
        e.role[i] = [
            s.sdc_track_index == Some(i),
            s.objects_of_interest.contains(&t.id),
            ttp.contains(&i),
        ];
        let (mut l, mut w, mut h, mut count) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for k in 0..N_STEP {
            let Some(st) = t.states.get(base + k).filter(|st| st.valid) else {
                continue;
            };
            let at = e.at(k, i);
            e.valid[at] = true;
            e.pos[at] = [st.center_x as f32, st.center_y as f32, st.center_z as f32];
            l += st.length as f64;
            w += st.width as f64;
            h += st.height as f64;
            count += 1.0;
            let yaw = st.heading as f32;
            let v = [st.velocity_x as f32, st.velocity_y as f32];
            e.yaw[at] = yaw;
            e.vel[at] = v;
            let norm = (v[0] * v[0] + v[1] * v[1]).sqrt();
            // Only the sign of the projection is used: float64 sin/cos rounded to float32
            // (NumPy's float32 kernel differs by at most an ulp, which cannot flip a sign
            // except for projections within an ulp of zero). A zero velocity projects to
            // (+/-) 0 whatever the yaw: sign 0, speed +0.
            e.spd[at] = if v[0] == 0.0 && v[1] == 0.0 {
                0.0
            } else {
                let (sn, c) = (yaw as f64).sin_cos();
                let (c, sn) = (c as f32, sn as f32);
                let proj = c * v[0] + sn * v[1];
                let sign = if proj > 0.0 {
                    1.0
                } else if proj < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                norm * sign
            };
            e.goal[i] = [e.pos[at][0], e.pos[at][1], yaw, e.spd[at]];
        }
        if count > 0.0 {
            e.size[i] = [(l / count) as f32, (w / count) as f32, (h / count) as f32];
        }
        // Steps current..91 of this track are contiguous.
        let r = e.at(STEP_CURRENT, i)..e.at(N_STEP - 1, i) + 1;
        let class = classify(
            &e.valid[r.clone()],
            &e.pos[r.clone()],
            &e.yaw[r.clone()],
            &e.spd[r],
        );
        e.cmd[i][class] = true;
    }
    e
}

/// One signal of one step, before filtering: (state class, lane id, stop point f32).
type Signal = (usize, i64, [f32; 3]);

fn state_class(s: SignalState) -> usize {
    use SignalState::*;
    match s {
        Unknown => 0,
        ArrowStop | Stop => 1,
        ArrowCaution | Caution => 2,
        ArrowGo | Go => 3,
        FlashingStop | FlashingCaution => 4,
    }
}

fn collect_signals(s: &Scenario, notes: &mut Vec<String>) -> Vec<Vec<Signal>> {
    let base = s.current_time_index - STEP_CURRENT;
    (0..N_STEP)
        .map(|k| {
            let Some(d) = s.dynamic_map_states.get(base + k) else {
                return Vec::new();
            };
            if d.lane_states.len() > N_TL_MAX {
                notes.push(format!(
                    "step {k}: {} lane states > {N_TL_MAX} (reference: broadcast error); the first {N_TL_MAX} kept",
                    d.lane_states.len()
                ));
            }
            d.lane_states
                .iter()
                .take(N_TL_MAX)
                .map(|ls| {
                    let p = ls.stop_point;
                    (
                        state_class(ls.state),
                        ls.lane,
                        [p.x as f32, p.y as f32, p.z as f32],
                    )
                })
                .collect()
        })
        .collect()
}

/// The map filter (README 3.3 "Map filter") on the scene-frame slots; returns the indices of
/// the surviving slots in order. `rel` are the relevant agents' (x, y, z) history points.
fn filter_map(slots: &mut [MapSlot], rel: &[[f32; 3]]) -> Vec<usize> {
    let any = |s: &MapSlot| s.valid.iter().any(|&v| v);
    if !rel.is_empty() {
        let lo = |k: usize| rel.iter().map(|p| p[k]).fold(f32::INFINITY, f32::min);
        let hi = |k: usize| rel.iter().map(|p| p[k]).fold(f32::NEG_INFINITY, f32::max);
        let (xmin, xmax, ymin, ymax, zmin, zmax) = (lo(0), hi(0), lo(1), hi(1), lo(2), hi(2));
        let xt = (xmax - xmin).max(THRESH_MAP);
        let yt = (ymax - ymin).max(THRESH_MAP);
        let zt = (zmax - zmin).max(3.0);
        let old: Vec<[bool; N_PL_NODE]> = slots.iter().map(|s| s.valid).collect();
        for s in slots.iter_mut() {
            for k in 0..N_PL_NODE {
                let p = s.pos[k];
                s.valid[k] &= p[0] > xmin - xt
                    && p[0] < xmax + xt
                    && p[1] > ymin - yt
                    && p[1] < ymax + yt
                    && p[2] > zmin - zt
                    && p[2] < zmax + zt;
            }
        }
        if slots.iter().filter(|s| any(s)).count() < 10 {
            for (s, o) in slots.iter_mut().zip(old) {
                s.valid = o;
            }
        }
    }
    for s in slots.iter_mut() {
        if s.valid.iter().filter(|&&v| v).count() <= 3 {
            s.valid = [false; N_PL_NODE];
        }
    }
    let mut count = slots.iter().filter(|s| any(s)).count();
    let mut d = THRESH_MAP;
    while count > N_PL {
        let remain: Vec<bool> = slots.iter().map(any).collect();
        for (i, s) in slots.iter_mut().enumerate() {
            if remain[i] {
                let first = s.valid.iter().position(|&v| v).expect("remaining slot");
                let last = s.valid.iter().rposition(|&v| v).expect("remaining slot");
                let near = |p: [f32; 3]| {
                    rel.iter()
                        .map(|&q| dist3(q, p))
                        .fold(f32::INFINITY, f32::min)
                };
                if near(s.pos[first]).min(near(s.pos[last])) >= d {
                    s.valid = [false; N_PL_NODE];
                    count -= 1;
                }
                if count == N_PL {
                    break;
                }
            }
        }
        d *= 0.5;
    }
    (0..slots.len()).filter(|&i| any(&slots[i])).collect()
}

/// True when some point `q` of `points` has `dist2(q, p) <= r`, with `dist2`'s exact float32
/// rounding. A vectorised squared-distance test with a 1 % margin picks the chunks that can
/// hold such a point (sqrt is monotone, so x > 1.0201 r^2 means dist2 > r); those are checked
/// exactly. NaN distances never count, as in the reference's `min`.
fn any_within(points: &[[f32; 2]], p: [f32; 2], r: f32) -> bool {
    let bound = r * r * 1.0201;
    points.chunks(32).any(|chunk| {
        let maybe = chunk.iter().fold(false, |hit, q| {
            let dx = q[0] - p[0];
            let dy = q[1] - p[1];
            hit | (dx * dx + dy * dy <= bound)
        });
        maybe && chunk.iter().any(|&q| dist2(q, p) <= r)
    })
}

/// True when some vehicle-lane node lies within 3 m of `p` (strictly, `dist2`'s rounding) and
/// points along the heading (c, s) (strictly positive dot product); chunked as [`any_within`].
fn on_vehicle_lane(pos: &[[f32; 2]], dir: &[[f32; 2]], p: [f32; 2], c: f32, s: f32) -> bool {
    let bound = 9.0 * 1.0201;
    pos.chunks(32).zip(dir.chunks(32)).any(|(pc, dc)| {
        let maybe = pc.iter().fold(false, |hit, q| {
            let dx = q[0] - p[0];
            let dy = q[1] - p[1];
            hit | (dx * dx + dy * dy < bound)
        });
        maybe
            && pc
                .iter()
                .zip(dc)
                .any(|(&q, d)| dist2(q, p) < 3.0 && d[0] * c + d[1] * s > 0.0)
    })
}

/// The agent filter (README 3.3 "Agent selection", validation) on the 11-step history;
/// returns (sim mask, no-sim mask) over the episode slots.
// Slot loops mirror the reference's, whose decisions depend on the masks changing as it goes.
#[allow(clippy::needless_range_loop)]
fn filter_agents(e: &Episode, map: &MapBlock, notes: &mut Vec<String>) -> (Vec<bool>, Vec<bool>) {
    let n = e.n;
    let relevant: Vec<bool> = e.role.iter().map(|r| r.iter().any(|&b| b)).collect();
    // `alive[i]`: agent i has a valid history step left. Agents are only ever removed whole
    // (all history steps cleared), so this mask and its count describe the reference's
    // per-step mask completely.
    let mut alive: Vec<bool> = (0..n)
        .map(|i| (0..N_HIST).any(|k| e.valid[e.at(k, i)]))
        .collect();
    let mut count = alive.iter().filter(|&&a| a).count();
    let rel: Vec<[f32; 2]> = (0..N_HIST)
        .flat_map(|k| (0..n).map(move |i| (k, i)))
        .filter(|&(k, i)| relevant[i] && e.valid[e.at(k, i)])
        .map(|(k, i)| {
            let p = e.pos[e.at(k, i)];
            [p[0], p[1]]
        })
        .collect();
    // First and last valid history position of a (still alive) agent.
    let ends = |i: usize| -> ([f32; 2], [f32; 2]) {
        let first = (0..N_HIST)
            .find(|&k| e.valid[e.at(k, i)])
            .expect("alive agent");
        let last = (0..N_HIST)
            .rfind(|&k| e.valid[e.at(k, i)])
            .expect("alive agent");
        let p = |k: usize| [e.pos[e.at(k, i)][0], e.pos[e.at(k, i)][1]];
        (p(first), p(last))
    };
    let slow: Vec<bool> = (0..n)
        .map(|i| {
            let mut sum = 0.0f32;
            for k in 0..N_HIST {
                sum += e.spd[e.at(k, i)];
            }
            sum * 0.1 < 0.5
        })
        .collect();
    let still: Vec<bool> = (0..n)
        .map(|i| slow[i] && !relevant[i] && alive[i])
        .collect();
    let lane_pos: Vec<[f32; 2]> = map
        .pos
        .iter()
        .zip(&map.valid)
        .filter(|(_, v)| **v)
        .map(|(p, _)| *p)
        .collect();
    let mut start = None;
    let mut end = None;
    for i in 0..n {
        if still[i] && count > N_AGENT {
            let (s0, s1) = ends(i);
            start = Some(s0);
            end = Some(s1);
            let far_rel = min_dist2(&rel, s0) > 20.0 && min_dist2(&rel, s1) > 20.0;
            // min distance > 20 <=> no distance <= 20 (NaN ignored by both).
            if far_rel && !any_within(&lane_pos, s0, 20.0) && !any_within(&lane_pos, s1, 20.0) {
                alive[i] = false;
                count -= 1;
            }
        }
    }
    // Parked vehicles, with the reference's stale start/end of step 1.
    let mut veh_pos = Vec::new();
    let mut veh_dir = Vec::new();
    for p in 0..map.id.len() {
        if map.pl_type[p][..3].iter().any(|&b| b) {
            for k in 0..N_PL_NODE {
                if map.valid[p * N_PL_NODE + k] {
                    let d = map.dir[p * N_PL_NODE + k];
                    let norm = (d[0] * d[0] + d[1] * d[1]).sqrt();
                    veh_pos.push(map.pos[p * N_PL_NODE + k]);
                    veh_dir.push([d[0] / norm, d[1] / norm]);
                }
            }
        }
    }
    let parked: Vec<bool> = (0..n)
        .map(|i| slow[i] && !relevant[i] && alive[i] && e.agent_type[i][0])
        .collect();
    for i in 0..n {
        if parked[i] && count > N_AGENT {
            let last = (0..N_HIST)
                .rfind(|&k| e.valid[e.at(k, i)])
                .expect("valid agent");
            let last = e.at(last, i);
            let p = [e.pos[last][0], e.pos[last][1]];
            // Step 1 always examined an agent before this one can be examined (the count
            // only decreases), so start/end are set.
            let (s0, s1) = (start.unwrap_or(p), end.unwrap_or(p));
            let far_rel = min_dist2(&rel, s0) > 10.0 && min_dist2(&rel, s1) > 10.0;
            if far_rel {
                let (c, s) = cos_sin_f32(e.yaw[last]);
                if !on_vehicle_lane(&veh_pos, &veh_dir, p, c, s) {
                    alive[i] = false;
                    count -= 1;
                }
            }
        }
    }
    let mut d = THRESH_AGENT;
    let mut cnt = count;
    while cnt > N_AGENT {
        let remain: Vec<bool> = (0..n).map(|i| !relevant[i] && alive[i]).collect();
        if !remain.iter().any(|&r| r) {
            notes.push(format!(
                "{cnt} relevant agents > {N_AGENT} (reference: endless loop); the first {N_AGENT} kept"
            ));
            break;
        }
        for i in 0..n {
            if remain[i] {
                let (p0, p1) = ends(i);
                let near = min_dist2(&rel, p0).min(min_dist2(&rel, p1));
                if near >= d {
                    alive[i] = false;
                    cnt -= 1;
                }
                if cnt == N_AGENT {
                    break;
                }
            }
        }
        d *= 0.5;
    }
    let no_sim: Vec<bool> = (0..n)
        .map(|i| !alive[i] && (0..N_HIST).any(|k| e.valid[e.at(k, i)]))
        .collect();
    (alive, no_sim)
}

/// Fills sim slot `slot` of `out` from episode slot `idx` over the first `steps` steps, with
/// gap interpolation ([`interp`] at every step; the segment and its slopes are found once per
/// segment instead of per step, which gives the same numbers).
fn fill_sim(out: &mut AgentBlock, slot: usize, e: &Episode, idx: usize, steps: usize) {
    let mut knots = [0usize; N_STEP];
    let mut nk = 0;
    for k in 0..steps {
        if e.valid[e.at(k, idx)] {
            knots[nk] = k;
            nk += 1;
        }
    }
    let knots = &knots[..nk];
    if knots.len() > 1 {
        // Series at the knots: px, py, vx, vy, spd, unwrapped yaw.
        let mut y = [[0.0f32; N_STEP]; 6];
        let mut yaw = [0.0f32; N_STEP];
        for (j, &k) in knots.iter().enumerate() {
            let a = e.at(k, idx);
            y[0][j] = e.pos[a][0];
            y[1][j] = e.pos[a][1];
            y[2][j] = e.vel[a][0];
            y[3][j] = e.vel[a][1];
            y[4][j] = e.spd[a];
            yaw[j] = e.yaw[a];
        }
        let yw = unwrap_f32(&yaw[..nk]);
        y[5][..nk].copy_from_slice(&yw);
        let (s0, s1) = (knots[0], knots[knots.len() - 1]);
        let mut prev: Option<(f64, f64)> = None;
        let mut seg = 0;
        let mut slope = [0.0f64; 6];
        let mut v = [0.0f64; 6];
        for x in s0..=s1 {
            // interp's segment: the first knot >= x, at least the second one.
            let mut hi = seg.max(1);
            while knots[hi] < x {
                hi += 1;
            }
            let lo = hi - 1;
            if hi != seg {
                seg = hi;
                let span = (knots[hi] - knots[lo]) as f64;
                for c in 0..6 {
                    slope[c] = (y[c][hi] - y[c][lo]) as f64 / span;
                }
            }
            let dx = (x - knots[lo]) as f64;
            for c in 0..6 {
                v[c] = slope[c] * dx + y[c][lo] as f64;
            }
            let at = out.at(x, slot);
            let (spd, yaw) = (v[4], v[5]);
            out.valid[at] = true;
            out.pos[at] = [v[0] as f32, v[1] as f32];
            out.vel[at] = [v[2] as f32, v[3] as f32];
            out.spd[at] = spd as f32;
            out.yaw_bbox[at] = yaw as f32;
            if let Some((ps, py)) = prev {
                out.acc[at] = ((spd - ps) / 0.1) as f32;
                out.yaw_rate[at] = ((yaw - py) / 0.1) as f32;
            }
            prev = Some((spd, yaw));
        }
    } else if let Some(&k) = knots.first() {
        let (at, a) = (out.at(k, slot), e.at(k, idx));
        out.valid[at] = true;
        out.pos[at] = [e.pos[a][0], e.pos[a][1]];
        out.vel[at] = e.vel[a];
        out.spd[at] = e.spd[a];
        out.yaw_bbox[at] = e.yaw[a];
    }
    out.object_id[slot] = e.id[idx];
    out.agent_type[slot] = e.agent_type[idx];
    out.role[slot] = e.role[idx];
    out.size[slot] = e.size[idx];
}

fn fill_no_sim(out: &mut AgentBlock, slot: usize, e: &Episode, idx: usize, steps: usize) {
    for k in 0..steps {
        let (at, a) = (out.at(k, slot), e.at(k, idx));
        out.valid[at] = e.valid[a];
        out.pos[at] = [e.pos[a][0], e.pos[a][1]];
        out.vel[at] = e.vel[a];
        out.spd[at] = e.spd[a];
        out.yaw_bbox[at] = e.yaw[a];
    }
    out.object_id[slot] = e.id[idx];
    out.agent_type[slot] = e.agent_type[idx];
    out.size[slot] = e.size[idx];
}

/// Clears the history attributes of an agent never valid in the history (README 3.3).
fn history_attrs(e: &Episode, idx: usize) -> ([bool; 3], [f32; 3], i64) {
    if (0..N_HIST).any(|k| e.valid[e.at(k, idx)]) {
        (e.agent_type[idx], e.size[idx], e.id[idx])
    } else {
        ([false; 3], [0.0; 3], -1)
    }
}

/// Stage 1: packs one scene. Errors: fewer than 10 history steps before the current one, no
/// tracks, or non-finite coordinates of valid states / map points.
/// The scene frame (slot 0 at step 0, with the optional training jitter): its centre and yaw.
fn scene_frame(s: &Scenario, e: &Episode, opts: &PackOptions) -> ([f32; 2], f32) {
    let mut center = [e.pos[0][0], e.pos[0][1]];
    let mut yaw = e.yaw[0];
    if let Some(j) = opts.scene_jitter {
        let mut rng = Rng::derive(j.seed, &[crate::a::sample::stable_hash(&s.id), 0x7a3]);
        if j.pos > 0.0 {
            center[0] += rng.uniform_f32(-j.pos, j.pos);
            center[1] += rng.uniform_f32(-j.pos, j.pos);
        }
        if j.yaw > 0.0 {
            yaw += rng.uniform_f32(-j.yaw, j.yaw);
        }
    }
    (center, yaw)
}

/// Map polylines, agents (positions, velocities, yaws, goals) and stop points into the scene
/// frame `tf`.
fn into_scene_frame(
    tf: &SceneTransform,
    slots: &mut [MapSlot],
    e: &mut Episode,
    signals: Vec<Vec<Signal>>,
) -> Vec<Vec<(usize, i64, [f32; 2])>> {
    for sl in slots.iter_mut() {
        for k in 0..N_PL_NODE {
            if sl.valid[k] {
                let p = tf.point([sl.pos[k][0], sl.pos[k][1]]);
                sl.pos[k][0] = p[0];
                sl.pos[k][1] = p[1];
                let d = tf.vector([sl.dir[k][0], sl.dir[k][1]]);
                sl.dir[k][0] = d[0];
                sl.dir[k][1] = d[1];
            }
        }
    }
    for a in 0..e.valid.len() {
        if e.valid[a] {
            let p = tf.point([e.pos[a][0], e.pos[a][1]]);
            e.pos[a][0] = p[0];
            e.pos[a][1] = p[1];
            e.vel[a] = tf.vector(e.vel[a]);
            e.yaw[a] += tf.dyaw;
        }
    }
    for i in 0..e.n {
        if (0..N_STEP).any(|k| e.valid[e.at(k, i)]) {
            let g = tf.point([e.goal[i][0], e.goal[i][1]]);
            e.goal[i][0] = g[0];
            e.goal[i][1] = g[1];
            e.goal[i][2] += tf.dyaw;
        }
    }
    signals
        .into_iter()
        .map(|st| {
            st.into_iter()
                .map(|(c, lane, p)| (c, lane, tf.point([p[0], p[1]])))
                .collect()
        })
        .collect()
}

/// The map filter around the targets' histories and the repack into [`MapBlock`] (with its
/// boundary); `with_map` is false when no polyline survives.
fn reduce_map(slots: &mut [MapSlot], e: &Episode, notes: &mut Vec<String>) -> (MapBlock, bool) {
    let rel: Vec<[f32; 3]> = (0..N_HIST)
        .flat_map(|k| (0..e.n).map(move |i| (k, i)))
        .filter(|&(k, i)| e.role[i].iter().any(|&b| b) && e.valid[e.at(k, i)])
        .map(|(k, i)| e.pos[e.at(k, i)])
        .collect();
    let kept = filter_map(slots, &rel);
    let with_map = !kept.is_empty();
    let mut map = MapBlock {
        valid: vec![false; N_PL * N_PL_NODE],
        pl_type: vec![[false; N_PL_TYPE]; N_PL],
        pos: vec![[0.0; 2]; N_PL * N_PL_NODE],
        dir: vec![[0.0; 2]; N_PL * N_PL_NODE],
        id: vec![-1; N_PL],
        boundary: [0.0; 4],
    };
    for (r, &i) in kept.iter().take(N_PL).enumerate() {
        let sl = &slots[i];
        map.id[r] = sl.id;
        map.pl_type[r][sl.pl_type as usize] = true;
        for k in 0..N_PL_NODE {
            let at = r * N_PL_NODE + k;
            map.valid[at] = sl.valid[k];
            map.pos[at] = [sl.pos[k][0], sl.pos[k][1]];
            map.dir[at] = [sl.dir[k][0], sl.dir[k][1]];
        }
    }
    if with_map {
        let mut b = [
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for (p, _) in map.pos.iter().zip(&map.valid).filter(|(_, v)| **v) {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].max(p[0]);
            b[2] = b[2].min(p[1]);
            b[3] = b[3].max(p[1]);
        }
        map.boundary = b;
    } else {
        notes.push("no polyline survived the map filter (reference: crash in get_map_boundary); boundary 0".into());
    }

    (map, with_map)
}

/// The traffic lights of every step on the reduced map, and their history part.
fn traffic_lights(
    signals: &[Vec<(usize, i64, [f32; 2])>],
    map: &MapBlock,
    notes: &mut Vec<String>,
) -> (TlBlock, TlBlock) {
    let mut tl = TlBlock::new(N_STEP);
    let mut tl_overflow = false;
    let mut slots_of: std::collections::HashMap<i64, Vec<usize>> = Default::default();
    for r in 0..N_PL {
        if map.id[r] != -1 {
            slots_of.entry(map.id[r]).or_default().push(r);
        }
    }
    for (k, step) in signals.iter().enumerate() {
        let mut n_lane = 0;
        let mut n_stop = 0;
        for &(c, lane, p) in step {
            let Some(idx) = slots_of.get(&lane) else {
                continue;
            };
            for &r in idx {
                if n_lane < N_TL_LANE {
                    let at = k * N_TL_LANE + n_lane;
                    tl.lane_valid[at] = true;
                    tl.lane_state[at][c] = true;
                    tl.lane_idx[at] = r as i64;
                    n_lane += 1;
                } else {
                    tl_overflow = true;
                }
            }
            let at = k * N_TL_STOP + n_stop;
            tl.stop_valid[at] = true;
            tl.stop_state[at][c] = true;
            tl.stop_pos[at] = p;
            tl.stop_dir[at] = map.dir[idx[0] * N_PL_NODE];
            n_stop += 1;
        }
    }
    if tl_overflow {
        notes.push(format!(
            "more than {N_TL_LANE} tl_lane entries in a step (reference: broadcast error); extra entries dropped"
        ));
    }
    let history_tl = TlBlock {
        steps: N_HIST,
        lane_valid: tl.lane_valid[..N_HIST * N_TL_LANE].to_vec(),
        lane_state: tl.lane_state[..N_HIST * N_TL_LANE].to_vec(),
        lane_idx: tl.lane_idx[..N_HIST * N_TL_LANE].to_vec(),
        stop_valid: tl.stop_valid[..N_HIST * N_TL_STOP].to_vec(),
        stop_state: tl.stop_state[..N_HIST * N_TL_STOP].to_vec(),
        stop_pos: tl.stop_pos[..N_HIST * N_TL_STOP].to_vec(),
        stop_dir: tl.stop_dir[..N_HIST * N_TL_STOP].to_vec(),
    };

    (tl, history_tl)
}

/// The agent blocks: simulated agents (targets and their context) and the others, over all
/// steps and over the history.
struct PackedAgents {
    agent: AgentBlock,
    history_agent: AgentBlock,
    cmd: Vec<[bool; N_CMD]>,
    goal: Vec<[f32; 4]>,
    agent_no_sim: AgentBlock,
    history_agent_no_sim: AgentBlock,
}

fn pack_agents(e: &Episode, map: &MapBlock, notes: &mut Vec<String>) -> PackedAgents {
    let (sim, no_sim) = filter_agents(e, map, notes);
    let mut agent = AgentBlock::new(N_STEP, N_AGENT, true);
    let mut history_agent = AgentBlock::new(N_HIST, N_AGENT, true);
    let mut cmd = vec![[false; N_CMD]; N_AGENT];
    let mut goal = vec![[0.0; 4]; N_AGENT];
    let sim_idx: Vec<usize> = (0..e.n).filter(|&i| sim[i]).collect();
    for (slot, &idx) in sim_idx.iter().take(N_AGENT).enumerate() {
        fill_sim(&mut agent, slot, e, idx, N_STEP);
        fill_sim(&mut history_agent, slot, e, idx, N_HIST);
        let (t, sz, id) = history_attrs(e, idx);
        history_agent.agent_type[slot] = t;
        history_agent.size[slot] = sz;
        history_agent.object_id[slot] = id;
        cmd[slot] = e.cmd[idx];
        goal[slot] = e.goal[idx];
    }
    let mut agent_no_sim = AgentBlock::new(N_STEP, N_AGENT_NO_SIM, false);
    let mut history_agent_no_sim = AgentBlock::new(N_HIST, N_AGENT_NO_SIM, false);
    let no_sim_idx: Vec<usize> = (0..e.n).filter(|&i| no_sim[i]).collect();
    if no_sim_idx.len() > N_AGENT_NO_SIM {
        notes.push(format!(
            "{} no-sim agents > {N_AGENT_NO_SIM} (reference: IndexError); the first {N_AGENT_NO_SIM} kept",
            no_sim_idx.len()
        ));
    }
    for (slot, &idx) in no_sim_idx.iter().take(N_AGENT_NO_SIM).enumerate() {
        fill_no_sim(&mut agent_no_sim, slot, e, idx, N_STEP);
        fill_no_sim(&mut history_agent_no_sim, slot, e, idx, N_HIST);
        let (t, sz, id) = history_attrs(e, idx);
        history_agent_no_sim.agent_type[slot] = t;
        history_agent_no_sim.size[slot] = sz;
        history_agent_no_sim.object_id[slot] = id;
    }
    // Pedestrians need a road edge for the reference's (unused, random) destination.
    let has_edge = (0..N_PL).any(|r| {
        map.pl_type[r][pl_type::ROAD_EDGE_BOUNDARY as usize]
            || map.pl_type[r][pl_type::ROAD_EDGE_MEDIAN as usize]
    });
    if !has_edge && !sim_idx.is_empty() {
        notes.push(
            "no road edge in the reduced map (reference: ValueError in find_dest when a pedestrian or off-lane agent is simulated); agent/dest is not computed anyway".into(),
        );
    }
    PackedAgents {
        agent,
        history_agent,
        cmd,
        goal,
        agent_no_sim,
        history_agent_no_sim,
    }
}

pub fn pack_scenario(s: &Scenario, opts: &PackOptions) -> Result<PackedScene> {
    if s.current_time_index < STEP_CURRENT {
        return Err(FeatureError::bad_input(
            &s.id,
            "current_time_index",
            format!(
                "is {}, variant B needs {STEP_CURRENT} history steps before it",
                s.current_time_index
            ),
        ));
    }
    if s.tracks.is_empty() {
        return Err(FeatureError::NoSample {
            scene: s.id.clone(),
            what: "no tracks (variant B needs at least one agent)".into(),
        });
    }
    check_finite(s)?;
    let mut notes = Vec::new();
    let polylines = collect_polylines(s, &mut notes);
    let mut slots = chunk_polylines(&polylines);
    let signals = collect_signals(s, &mut notes);
    let mut e = collect_agents(s, &mut notes);
    match e.role.iter().position(|r| r[0]) {
        Some(sdc) => e.swap_slots(0, sdc),
        None => notes.push(
            "no SDC (reference: IndexError); slot 0 keeps track 0 and defines the scene frame"
                .into(),
        ),
    }
    let (center, yaw) = scene_frame(s, &e, opts);
    let tf = SceneTransform::new(center, yaw);
    let signals = into_scene_frame(&tf, &mut slots, &mut e, signals);
    let (map, with_map) = reduce_map(&mut slots, &e, &mut notes);
    let (tl, history_tl) = traffic_lights(&signals, &map, &mut notes);
    let agents = pack_agents(&e, &map, &mut notes);
    Ok(PackedScene {
        scenario_id: s.id.clone(),
        center,
        yaw,
        with_map,
        agent: agents.agent,
        cmd: agents.cmd,
        goal: agents.goal,
        dest: vec![-1; N_AGENT],
        history_agent: agents.history_agent,
        agent_no_sim: agents.agent_no_sim,
        history_agent_no_sim: agents.history_agent_no_sim,
        map,
        tl,
        history_tl,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_removes_jumps() {
        let u = unwrap_f32(&[3.0, -3.0, -2.9]);
        assert!((u[1] - (2.0 * std::f32::consts::PI - 3.0)).abs() < 1e-5);
        assert!(u[2] > u[1]);
    }

    #[test]
    fn fill_sim_equals_interp_at_every_step() {
        let mut rng = Rng::new(5);
        let n = 3;
        let mut e = Episode {
            n,
            valid: vec![false; N_STEP * n],
            pos: vec![[0.0; 3]; N_STEP * n],
            vel: vec![[0.0; 2]; N_STEP * n],
            spd: vec![0.0; N_STEP * n],
            yaw: vec![0.0; N_STEP * n],
            agent_type: vec![[true, false, false]; n],
            role: vec![[false; 3]; n],
            size: vec![[1.0; 3]; n],
            goal: vec![[0.0; 4]; n],
            cmd: vec![[false; N_CMD]; n],
            id: vec![4; n],
        };
        for a in 0..N_STEP * n {
            e.valid[a] = rng.unit_f32() < 0.4;
            e.pos[a] = [
                rng.uniform_f32(-50.0, 50.0),
                rng.uniform_f32(-50.0, 50.0),
                0.0,
            ];
            e.vel[a] = [rng.uniform_f32(-9.0, 9.0), rng.uniform_f32(-9.0, 9.0)];
            e.spd[a] = rng.uniform_f32(-9.0, 9.0);
            e.yaw[a] = rng.uniform_f32(-7.0, 7.0);
        }
        for idx in 0..n {
            for steps in [N_HIST, N_STEP] {
                let mut out = AgentBlock::new(steps, 1, true);
                fill_sim(&mut out, 0, &e, idx, steps);
                let knots: Vec<usize> = (0..steps).filter(|&k| e.valid[e.at(k, idx)]).collect();
                if knots.len() < 2 {
                    continue;
                }
                let series = |f: &dyn Fn(usize) -> f32| -> Vec<f32> {
                    knots.iter().map(|&k| f(e.at(k, idx))).collect()
                };
                let px = series(&|a| e.pos[a][0]);
                let sp = series(&|a| e.spd[a]);
                let yw = unwrap_f32(&series(&|a| e.yaw[a]));
                for x in knots[0]..=knots[knots.len() - 1] {
                    assert!(out.valid[x]);
                    assert_eq!(out.pos[x][0], interp(&knots, &px, x) as f32);
                    assert_eq!(out.spd[x], interp(&knots, &sp, x) as f32);
                    assert_eq!(out.yaw_bbox[x], interp(&knots, &yw, x) as f32);
                    if x > knots[0] {
                        let acc = (interp(&knots, &sp, x) - interp(&knots, &sp, x - 1)) / 0.1;
                        assert_eq!(out.acc[x], acc as f32);
                    }
                }
            }
        }
    }

    #[test]
    fn within_tests_equal_the_min_distance_tests() {
        let mut rng = Rng::new(9);
        // Points on and near the 20 m and 3 m circles around p, plus random ones.
        let p = [3.25f32, -1.5];
        let mut pts = Vec::new();
        for i in 0..4000 {
            let a = i as f32 * 0.37;
            let r = match i % 4 {
                0 => 20.0,
                1 => 3.0,
                2 => 20.0 * (1.0 + (rng.unit_f32() - 0.5) * 1e-6),
                _ => rng.uniform_f32(0.0, 60.0),
            };
            pts.push([p[0] + r * a.cos(), p[1] + r * a.sin()]);
        }
        let dirs: Vec<[f32; 2]> = pts
            .iter()
            .map(|_| [rng.uniform_f32(-1.0, 1.0), rng.uniform_f32(-1.0, 1.0)])
            .collect();
        for w in (1..pts.len()).step_by(97) {
            let set = &pts[w..(w + 50).min(pts.len())];
            let far = min_dist2(set, p) > 20.0;
            assert_eq!(far, !any_within(set, p, 20.0));
            let (c, s) = (0.6f32, 0.8f32);
            let d = &dirs[w..(w + 50).min(pts.len())];
            let brute = set
                .iter()
                .zip(d)
                .any(|(&q, d)| dist2(q, p) < 3.0 && d[0] * c + d[1] * s > 0.0);
            assert_eq!(brute, on_vehicle_lane(set, d, p, c, s));
        }
        assert!(!any_within(&[], p, 20.0));
        assert!(!any_within(&[[f32::NAN, 0.0]], p, 20.0));
    }

    #[test]
    fn interp_at_knots_and_between() {
        let knots = [0usize, 4];
        let y = [0.0f32, 4.0];
        assert_eq!(interp(&knots, &y, 0), 0.0);
        assert_eq!(interp(&knots, &y, 2), 2.0);
        assert_eq!(interp(&knots, &y, 4), 4.0);
    }
}
