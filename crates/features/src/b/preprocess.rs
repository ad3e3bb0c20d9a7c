//! Variant B stage 2 (README 3.4-3.6): a [`PackedScene`] -> the agent-centric model inputs of
//! 8 targets (a one-scene [`BBatch`]), equal to the reference's `AgentCentricPreProcessing` +
//! `AgentCentricGlobal` (eval mode by default), plus `ref/*`, `gt/*`, `sel/*` and `meta/*`.

use super::batch::BBatch;
use super::packed::*;
use super::select::{
    eval_target_weights, masked_distances, nearest, select_targets, train_target_weights,
};
use crate::rng::Rng;

/// Targets per scene.
pub const N_TARGET: usize = 8;
/// Other agents per target.
pub const N_OTHER: usize = 48;
/// Polylines per target.
pub const N_MAP: usize = 128;
/// Stop points per target and step.
pub const N_TL: usize = 24;
/// Future steps of `gt/*`.
pub const N_FUTURE: usize = 80;
/// Agent feature width.
pub const AGENT_ATTR: usize = 26;
/// Map feature width.
pub const MAP_ATTR: usize = 38;
/// Traffic-light feature width.
pub const TL_ATTR: usize = 23;

/// Training-mode history dropout (`dropout_p_history`, 0.15 in the reference): every history
/// validity bit of the target (except the current step), of the others, polylines nodes and
/// lights is cleared with probability `p`, drawn from `seed` per scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryDropout {
    pub p: f32,
    pub seed: u64,
}

/// Options of [`preprocess`]; the default is the reference's evaluation mode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PreprocessOptions {
    /// Training mode: targets by roles + current validity (no tracks_to_predict bonus), inputs
    /// from the 91-step `agent/*` arrays instead of `history/agent/*`.
    pub training: bool,
    pub dropout: Option<HistoryDropout>,
}

/// float32 cos / sin (correctly rounded from float64; torch's float32 kernels agree to 1 ulp).
pub(crate) fn cos_sin(a: f32) -> (f32, f32) {
    let a = a as f64;
    (a.cos() as f32, a.sin() as f32)
}

/// The 7-d `mpa_pl` pose feature of a segment with local start `p` and vector `d`
/// (README 3.6): [r, Q/(r+eps), D/(|D|+eps), |D|, |P + D - Q|].
pub fn mpa_pl(p: [f32; 2], d: [f32; 2]) -> [f32; 7] {
    let eps = f32::EPSILON;
    let dd = d[0] * d[0] + d[1] * d[1];
    let u = ((-(p[0] * d[0] + p[1] * d[1])) / (dd + eps)).clamp(0.0, 1.0);
    let q = [p[0] + u * d[0], p[1] + u * d[1]];
    let r = (q[0] * q[0] + q[1] * q[1]).sqrt();
    let dn = dd.sqrt();
    let e = [p[0] + d[0] - q[0], p[1] + d[1] - q[1]];
    [
        r,
        q[0] / (r + eps),
        q[1] / (r + eps),
        d[0] / (dn + eps),
        d[1] / (dn + eps),
        dn,
        (e[0] * e[0] + e[1] * e[1]).sqrt(),
    ]
}

/// [`mpa_pl`] of the 20 nodes of one polyline, already in the target frame: `p` / `d` are the
/// x and y rows of the start points and vectors. Written as element-wise loops over the nodes
/// so that they vectorise; every operation is the scalar one, so the values are identical.
fn mpa_pl_nodes(p: [[f32; N_PL_NODE]; 2], d: [[f32; N_PL_NODE]; 2]) -> [[f32; N_PL_NODE]; 7] {
    let eps = f32::EPSILON;
    let mut f = [[0.0f32; N_PL_NODE]; 7];
    for k in 0..N_PL_NODE {
        let (p0, p1, d0, d1) = (p[0][k], p[1][k], d[0][k], d[1][k]);
        let dd = d0 * d0 + d1 * d1;
        let u = ((-(p0 * d0 + p1 * d1)) / (dd + eps)).clamp(0.0, 1.0);
        let q0 = p0 + u * d0;
        let q1 = p1 + u * d1;
        let r = (q0 * q0 + q1 * q1).sqrt();
        let dn = dd.sqrt();
        let e0 = p0 + d0 - q0;
        let e1 = p1 + d1 - q1;
        f[0][k] = r;
        f[1][k] = q0 / (r + eps);
        f[2][k] = q1 / (r + eps);
        f[3][k] = d0 / (dn + eps);
        f[4][k] = d1 / (dn + eps);
        f[5][k] = dn;
        f[6][k] = (e0 * e0 + e1 * e1).sqrt();
    }
    f
}

/// A target frame of stage 2 (float32, as torch computes it).
#[derive(Debug, Clone, Copy)]
struct Ref {
    pos: [f32; 2],
    yaw: f32,
    c: f32,
    s: f32,
}

impl Ref {
    fn point(&self, p: [f32; 2]) -> [f32; 2] {
        self.vector([p[0] - self.pos[0], p[1] - self.pos[1]])
    }
    fn vector(&self, v: [f32; 2]) -> [f32; 2] {
        [
            v[0] * self.c + v[1] * self.s,
            -v[0] * self.s + v[1] * self.c,
        ]
    }
}

/// Appends the 26-d agent feature of slot `j` at step `k` of `b` (README 3.6).
fn agent_attr(out: &mut Vec<f32>, b: &AgentBlock, j: usize, k: usize, r: &Ref) {
    let at = b.at(k, j);
    let p = r.point(b.pos[at]);
    let (c, s) = cos_sin(b.yaw_bbox[at] - r.yaw);
    let v = r.vector(b.vel[at]);
    let mut row = [0.0f32; AGENT_ATTR];
    row[..9].copy_from_slice(&[
        p[0],
        p[1],
        c,
        s,
        v[0],
        v[1],
        b.spd[at],
        b.yaw_rate[at],
        b.acc[at],
    ]);
    row[9..12].copy_from_slice(&b.size[j]);
    for (x, &t) in row[12..15].iter_mut().zip(&b.agent_type[j]) {
        *x = f32::from(u8::from(t));
    }
    row[15 + k] = 1.0;
    out.extend_from_slice(&row);
}

/// Stage 2 for one packed scene.
pub fn preprocess(p: &PackedScene, opts: &PreprocessOptions) -> BBatch {
    let hist = if opts.training {
        &p.agent
    } else {
        &p.history_agent
    };
    let tl = if opts.training { &p.tl } else { &p.history_tl };
    let n = hist.slots;
    let now = |j: usize| hist.valid[hist.at(STEP_CURRENT, j)];
    let valid_now: Vec<bool> = (0..n).map(now).collect();
    let weights = if opts.training {
        train_target_weights(&hist.role, &valid_now)
    } else {
        eval_target_weights(&hist.role, &valid_now)
    };
    let targets = select_targets(&weights, N_TARGET);
    let mut out = BBatch::one_scene(
        p.scenario_id.clone(),
        p.center,
        p.yaw,
        p.history_agent.object_id.clone(),
    );
    let h = N_HIST;
    out.inputs.target_attr.reserve(N_TARGET * h * AGENT_ATTR);
    out.inputs
        .other_attr
        .reserve(N_TARGET * N_OTHER * h * AGENT_ATTR);
    out.inputs
        .map_attr
        .reserve(N_TARGET * N_MAP * N_PL_NODE * MAP_ATTR);
    out.inputs.tl_attr.reserve(N_TARGET * h * N_TL * TL_ATTR);
    out.inputs.other_valid.reserve(N_TARGET * N_OTHER * h);
    out.inputs.map_valid.reserve(N_TARGET * N_MAP * N_PL_NODE);
    let now_pos: Vec<[f32; 2]> = (0..n).map(|j| hist.pos[hist.at(STEP_CURRENT, j)]).collect();
    let first_nodes: Vec<[f32; 2]> = (0..N_PL).map(|i| p.map.pos[i * N_PL_NODE]).collect();
    let first_valid: Vec<bool> = (0..N_PL).map(|i| p.map.valid[i * N_PL_NODE]).collect();
    for &t in &targets {
        let t = t as usize;
        let at = hist.at(STEP_CURRENT, t);
        let yaw = hist.yaw_bbox[at];
        let (c, s) = cos_sin(yaw);
        let r = Ref {
            pos: hist.pos[at],
            yaw,
            c,
            s,
        };
        let t_now = valid_now[t];
        out.ref_idx.push(t as i64);
        out.ref_pos.extend_from_slice(&r.pos);
        out.ref_rot.extend_from_slice(&[c, -s, s, c]);
        out.ref_role.extend_from_slice(&hist.role[t]);
        out.ref_type.extend_from_slice(&hist.agent_type[t]);
        out.inputs
            .target_type
            .extend_from_slice(&hist.agent_type[t]);
        out.target_object_id.push(hist.object_id[t]);
        for k in 0..N_HIST {
            out.inputs.target_valid.push(hist.valid[hist.at(k, t)]);
            agent_attr(&mut out.inputs.target_attr, hist, t, k, &r);
        }
        // Ground truth from the 91-step arrays.
        for k in N_HIST..N_STEP {
            let a = p.agent.at(k, t);
            out.gt_valid.push(p.agent.valid[a]);
            out.gt_pos.extend_from_slice(&r.point(p.agent.pos[a]));
            out.gt_vel.extend_from_slice(&r.vector(p.agent.vel[a]));
            out.gt_spd.push(p.agent.spd[a]);
            out.gt_yaw_bbox.push(p.agent.yaw_bbox[a] - yaw);
        }
        out.gt_cmd.extend_from_slice(&p.cmd[t]);
        // Others.
        let d = masked_distances(&now_pos, &valid_now, r.pos, Some(t));
        let others = nearest(&d, N_OTHER);
        for &j in &others {
            let j = j as usize;
            let close = d[j] < 2000.0;
            for k in 0..N_HIST {
                out.inputs
                    .other_valid
                    .push(j != t && hist.valid[hist.at(k, j)] && close && t_now);
                agent_attr(&mut out.inputs.other_attr, hist, j, k, &r);
            }
        }
        out.sel_other.extend_from_slice(&others);
        // Map.
        let d = masked_distances(&first_nodes, &first_valid, r.pos, None);
        let maps = nearest(&d, N_MAP);
        for &m in &maps {
            let m = m as usize;
            let close = d[m] < 3000.0;
            let (mut lp, mut ld) = ([[0.0f32; N_PL_NODE]; 2], [[0.0f32; N_PL_NODE]; 2]);
            for k in 0..N_PL_NODE {
                let at = m * N_PL_NODE + k;
                out.inputs.map_valid.push(p.map.valid[at] && close && t_now);
                let q = r.point(p.map.pos[at]);
                let v = r.vector(p.map.dir[at]);
                (lp[0][k], lp[1][k], ld[0][k], ld[1][k]) = (q[0], q[1], v[0], v[1]);
            }
            let f = mpa_pl_nodes(lp, ld);
            // [7 pose | 11 type one-hot | 20 node one-hot]
            let mut row = [0.0f32; MAP_ATTR];
            for (x, &b) in row[7..18].iter_mut().zip(&p.map.pl_type[m]) {
                *x = f32::from(u8::from(b));
            }
            for k in 0..N_PL_NODE {
                for (c, fc) in f.iter().enumerate() {
                    row[c] = fc[k];
                }
                if k > 0 {
                    row[18 + k - 1] = 0.0;
                }
                row[18 + k] = 1.0;
                out.inputs.map_attr.extend_from_slice(&row);
            }
        }
        out.sel_map.extend_from_slice(&maps);
        // Traffic lights per history step.
        for k in 0..N_HIST {
            let range = k * N_TL_STOP..(k + 1) * N_TL_STOP;
            let d = masked_distances(
                &tl.stop_pos[range.clone()],
                &tl.stop_valid[range.clone()],
                r.pos,
                None,
            );
            let lights = nearest(&d, N_TL);
            for &l in &lights {
                let l = l as usize;
                let at = k * N_TL_STOP + l;
                out.inputs
                    .tl_valid
                    .push(tl.stop_valid[at] && d[l] < 1000.0 && t_now);
                let f = mpa_pl(r.point(tl.stop_pos[at]), r.vector(tl.stop_dir[at]));
                // [7 pose | 5 state one-hot | 11 step one-hot]
                let mut row = [0.0f32; TL_ATTR];
                row[..7].copy_from_slice(&f);
                for (x, &b) in row[7..12].iter_mut().zip(&tl.stop_state[at]) {
                    *x = f32::from(u8::from(b));
                }
                row[12 + k] = 1.0;
                out.inputs.tl_attr.extend_from_slice(&row);
            }
            out.sel_tl.extend_from_slice(&lights);
        }
    }
    if let Some(dr) = opts.dropout
        && opts.training
        && dr.p > 0.0
        && dr.p <= 1.0
    {
        let mut rng = Rng::derive(dr.seed, &[crate::a::sample::stable_hash(&p.scenario_id)]);
        let mut keep = |v: &mut bool| {
            let drop = rng.unit_f32() < dr.p;
            *v &= !drop;
        };
        for (i, v) in out.inputs.target_valid.iter_mut().enumerate() {
            if i % N_HIST != STEP_CURRENT {
                keep(v);
            }
        }
        out.inputs.other_valid.iter_mut().for_each(&mut keep);
        out.inputs.tl_valid.iter_mut().for_each(&mut keep);
        out.inputs.map_valid.iter_mut().for_each(&mut keep);
    }
    out
}
