//! Variant A, stage 2: `vector_data` -> road-environment tokens, ego history tokens
//! (red-motion `WaymoRoadEnvGraphDataset.__getitem__`, fixture README 2.5).
//!
//! The reference behaviour is the default. The paper's intended behaviour is available through
//! [`TokenOptions`]: a 50 m circle instead of the square crop, distance-sorted tokens, and
//! truncation at `max_len` keeping the nearest tokens.

use super::example::HISTORY_STEPS;
use super::vectorize::{COL_GLOBAL, COLS, VectorData};
use crate::error::{FeatureError, Result};

/// Token type of padding positions.
pub const PAD_TYPE: i32 = 10;
/// Default padded sequence length.
pub const MAX_LEN: usize = 1200;

/// How lane points are cropped around the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LaneCrop {
    /// Reference: |x| < max_dist and |y| < max_dist (axis-aligned square, float32 x / 50 < 1).
    #[default]
    Square,
    /// Paper: sqrt(x^2 + y^2) < max_dist.
    Circle,
}

/// Options of the token builder; `Default` is the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TokenOptions {
    /// Crop half-size / radius for lane points (m).
    pub max_dist: f32,
    /// Keep every n-th lane row (plus the last).
    pub lane_sampling_rate: usize,
    /// Radius for agent tokens (m).
    pub agent_radius: f32,
    pub lane_crop: LaneCrop,
    /// Paper: sort all tokens by distance to the target (stable; the reference keeps
    /// lanes-then-agents in polyline order).
    pub sort_by_distance: bool,
    /// Paper: keep only the `max_len` nearest tokens (order otherwise unchanged). The reference
    /// never truncates.
    pub truncate_nearest: bool,
    /// Padded length.
    pub max_len: usize,
}

impl Default for TokenOptions {
    fn default() -> Self {
        TokenOptions {
            max_dist: 50.0,
            lane_sampling_rate: 3,
            agent_radius: 25.0,
            lane_crop: LaneCrop::Square,
            sort_by_distance: false,
            truncate_nearest: false,
            max_len: MAX_LEN,
        }
    }
}

/// The unpadded environment tokens of one sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EnvTokens {
    /// Token type 0..9 (README 2.5 table).
    pub idx: Vec<i32>,
    /// Token position in the target frame, metres.
    pub pos: Vec<[f32; 2]>,
    /// Number of lane-point tokens (before truncation/sorting they come first).
    pub n_lane: usize,
    /// Number of agent tokens.
    pub n_agent: usize,
}

/// Padded token arrays (`max_len` long unless there are more tokens, README 2.5).
#[derive(Debug, Clone, PartialEq)]
pub struct PaddedTokens {
    pub idx: Vec<i32>,
    pub pos: Vec<[f32; 2]>,
    /// True = real token.
    pub mask: Vec<bool>,
}

impl EnvTokens {
    /// Pads with type 10 at (0, 0) up to `max_len`; with `max_len` or more tokens nothing is
    /// padded (the reference neither pads nor truncates then).
    pub fn padded(&self, max_len: usize) -> PaddedTokens {
        pad_positions(&self.idx, &self.pos, max_len)
    }
}

/// Pads `idx`/`pos` to `max_len` (see [`EnvTokens::padded`]).
pub fn pad_positions(idx: &[i32], pos: &[[f32; 2]], max_len: usize) -> PaddedTokens {
    let n = idx.len();
    let len = n.max(max_len);
    let mut out = PaddedTokens {
        idx: idx.to_vec(),
        pos: pos.to_vec(),
        mask: vec![true; n],
    };
    out.idx.resize(len, PAD_TYPE);
    out.pos.resize(len, [0.0, 0.0]);
    out.mask.resize(len, false);
    out
}

/// The target's history tokens: 11 steps, oldest first.
#[derive(Debug, Clone, PartialEq)]
pub struct EgoTokens {
    /// Type index minus 4 (0/1 vehicle, 2/3 pedestrian, 4/5 cyclist; -4/-3 unset/other).
    pub idx: [i32; HISTORY_STEPS],
    pub pos: [[f32; 2]; HISTORY_STEPS],
}

/// The float32 columns stage 2 reads.
#[derive(Clone, Copy)]
struct Row {
    x: f32,
    y: f32,
    /// Sum of cols 13..16 (lane-centre one-hot).
    lane: f32,
    /// Sum of cols 5..11 (length, width, agent type one-hot).
    agent: f32,
    type_index: i32,
}

fn read_row(v: &VectorData, r: usize) -> Row {
    let row = v.row(r);
    let c = |i: usize| row[i].to_f32();
    let type_sum = c(14) + 2.0 * c(15) + 3.0 * c(16) + 4.0 * c(8) + 6.0 * c(9) + 8.0 * c(10);
    let speed = c(2);
    Row {
        x: c(0),
        y: c(1),
        lane: c(13) + c(14) + c(15) + c(16),
        agent: (5..=11).map(c).sum(),
        type_index: type_sum as i32 + i32::from(speed > 0.0),
    }
}

/// Rows grouped by equal column 44 (as float32), groups in ascending order, rows in order.
fn groups(v: &VectorData) -> Vec<Vec<usize>> {
    let mut keyed: Vec<(f32, usize)> = (0..v.rows)
        .map(|r| (v.data[r * COLS + COL_GLOBAL].to_f32(), r))
        .collect();
    // Stable sort keeps the stored row order inside a group.
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut last = None;
    for (k, r) in keyed {
        if last != Some(k) {
            out.push(Vec::new());
            last = Some(k);
        }
        out.last_mut().expect("group pushed above").push(r);
    }
    out
}

fn dist(p: [f32; 2]) -> f32 {
    (p[0] * p[0] + p[1] * p[1]).sqrt()
}

/// Builds the environment tokens and the ego tokens of one sample.
///
/// Errors: a NaN position in the input, or no agent row at exactly (0, 0) (the target; the
/// reference crashes there).
pub fn build_tokens(
    scene: &str,
    v: &VectorData,
    opts: &TokenOptions,
) -> Result<(EnvTokens, EgoTokens)> {
    let rows: Vec<Row> = (0..v.rows).map(|r| read_row(v, r)).collect();
    if let Some(r) = rows.iter().position(|r| r.x.is_nan() || r.y.is_nan()) {
        return Err(FeatureError::BadValue {
            scene: scene.to_string(),
            what: format!("vector_data row {r} has a NaN position"),
        });
    }
    let mut lane_idx = Vec::new();
    let mut lane_pos = Vec::new();
    let mut agent_idx = Vec::new();
    let mut agent_pos = Vec::new();
    let mut ego: Option<Vec<usize>> = None;
    let rate = opts.lane_sampling_rate.max(1);
    for g in groups(v) {
        let lane_sum: f32 = g.iter().map(|&r| rows[r].lane).sum();
        if lane_sum > 0.0 {
            let n = g.len();
            for (q, &r) in g.iter().enumerate() {
                let row = rows[r];
                if !(q % rate == 0 || q == n - 1) {
                    continue;
                }
                let inside = match opts.lane_crop {
                    LaneCrop::Square => {
                        (row.x / opts.max_dist).abs() < 1.0 && (row.y / opts.max_dist).abs() < 1.0
                    }
                    LaneCrop::Circle => dist([row.x, row.y]) < opts.max_dist,
                };
                if inside {
                    lane_idx.push(row.type_index);
                    lane_pos.push([row.x, row.y]);
                }
            }
            continue;
        }
        let agent_sum: f32 = g.iter().map(|&r| rows[r].agent).sum();
        if agent_sum > 0.0 {
            let last = rows[*g.last().expect("groups are non-empty")];
            let d = dist([last.x, last.y]);
            if d <= opts.agent_radius {
                agent_idx.push(last.type_index);
                agent_pos.push([last.x, last.y]);
            }
            if d == 0.0 {
                // The reference takes the last agent group at distance exactly 0.
                ego = Some(g);
            }
        }
    }
    let ego_rows = ego.ok_or_else(|| FeatureError::NoSample {
        scene: scene.to_string(),
        what: "no agent row at the target position (0, 0): the target has no valid current step"
            .into(),
    })?;
    let ego = ego_tokens(&rows, &ego_rows);
    let n_lane = lane_idx.len();
    let n_agent = agent_idx.len();
    let mut idx = lane_idx;
    idx.extend(agent_idx);
    let mut pos = lane_pos;
    pos.extend(agent_pos);
    let mut env = EnvTokens {
        idx,
        pos,
        n_lane,
        n_agent,
    };
    reorder(&mut env, opts);
    Ok((env, ego))
}

/// Applies the paper options (distance sort, nearest-`max_len` truncation).
fn reorder(env: &mut EnvTokens, opts: &TokenOptions) {
    let n = env.idx.len();
    let truncate = opts.truncate_nearest && n > opts.max_len;
    if !opts.sort_by_distance && !truncate {
        return;
    }
    let d: Vec<f32> = env.pos.iter().map(|&p| dist(p)).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
    if truncate {
        order.truncate(opts.max_len);
    }
    if !opts.sort_by_distance {
        order.sort_unstable();
    }
    let n_lane = order.iter().filter(|&&i| i < env.n_lane).count();
    env.n_agent = order.len() - n_lane;
    env.n_lane = n_lane;
    env.idx = order.iter().map(|&i| env.idx[i]).collect();
    env.pos = order.iter().map(|&i| env.pos[i]).collect();
}

fn ego_tokens(rows: &[Row], group: &[usize]) -> EgoTokens {
    // Keep the newest 11 rows (a group never has more unless float16 ids merged groups).
    let group = &group[group.len().saturating_sub(HISTORY_STEPS)..];
    let pad = HISTORY_STEPS - group.len();
    let mut idx = [0; HISTORY_STEPS];
    let mut pos = [[0.0; 2]; HISTORY_STEPS];
    for k in 0..HISTORY_STEPS {
        // Edge padding at the front: repeat the oldest row.
        let r = rows[group[k.saturating_sub(pad)]];
        idx[k] = r.type_index - 4;
        pos[k] = [r.x, r.y];
    }
    EgoTokens { idx, pos }
}

#[cfg(test)]
mod tests {
    use super::*;
    use half::f16;

    fn vd(rows: &[&[(usize, f32)]]) -> VectorData {
        let mut data = vec![f16::ZERO; rows.len() * COLS];
        for (r, cols) in rows.iter().enumerate() {
            for &(c, v) in cols.iter() {
                data[r * COLS + c] = f16::from_f32(v);
            }
        }
        VectorData {
            rows: rows.len(),
            data,
        }
    }

    #[test]
    fn lanes_agents_ego_and_padding() {
        let v = vd(&[
            // target (vehicle) two steps, current at origin, moving
            &[(0, -1.0), (2, 1.0), (5, 4.0), (6, 2.0), (8, 1.0), (44, 0.0)],
            &[(0, 0.0), (2, 1.0), (5, 4.0), (6, 2.0), (8, 1.0), (44, 0.0)],
            // pedestrian at 30 m: dropped (radius 25)
            &[(0, 30.0), (5, 1.0), (6, 1.0), (9, 1.0), (44, 1.0)],
            // agent invalid now: length = width = -1 -> negative sum, dropped
            &[(0, 3.0), (5, -1.0), (6, -1.0), (8, 1.0), (44, 2.0)],
            // surface lane, 5 rows: q = 0, 3, 4 kept; the x = 60 row is outside the square
            &[(0, 1.0), (15, 1.0), (44, 3.0)],
            &[(0, 2.0), (15, 1.0), (44, 3.0)],
            &[(0, 3.0), (15, 1.0), (44, 3.0)],
            &[(0, 60.0), (15, 1.0), (44, 3.0)],
            &[(0, 5.0), (15, 1.0), (44, 3.0)],
            // road edge (type 15 -> col 28): never a token
            &[(0, 1.0), (28, 1.0), (44, 4.0)],
        ]);
        let (env, ego) = build_tokens("t", &v, &TokenOptions::default()).unwrap();
        assert_eq!(env.idx, vec![2, 2, 5]);
        assert_eq!(env.pos, vec![[1.0, 0.0], [5.0, 0.0], [0.0, 0.0]]);
        assert_eq!((env.n_lane, env.n_agent), (2, 1));
        // 2 rows -> front edge padding with the oldest row.
        assert_eq!(ego.idx, [1; 11]);
        assert_eq!(ego.pos[0], [-1.0, 0.0]);
        assert_eq!(ego.pos[9], [-1.0, 0.0]);
        assert_eq!(ego.pos[10], [0.0, 0.0]);
        let p = env.padded(5);
        assert_eq!(p.idx, vec![2, 2, 5, 10, 10]);
        assert_eq!(p.mask, vec![true, true, true, false, false]);
        // More tokens than max_len: nothing padded, nothing truncated.
        let p = env.padded(2);
        assert_eq!(p.idx.len(), 3);
        assert!(p.mask.iter().all(|&m| m));
    }

    #[test]
    fn paper_options_sort_and_truncate() {
        let v = vd(&[
            &[(0, 0.0), (5, 4.0), (8, 1.0), (44, 0.0)],
            &[(0, 40.0), (1, 40.0), (14, 1.0), (44, 1.0)],
            &[(0, 10.0), (14, 1.0), (44, 1.0)],
        ]);
        let opts = TokenOptions {
            lane_sampling_rate: 1,
            ..Default::default()
        };
        let (env, _) = build_tokens("t", &v, &opts).unwrap();
        assert_eq!(env.pos, vec![[40.0, 40.0], [10.0, 0.0], [0.0, 0.0]]);
        let circle = TokenOptions {
            lane_crop: LaneCrop::Circle,
            ..opts
        };
        let (env, _) = build_tokens("t", &v, &circle).unwrap();
        assert_eq!(env.pos, vec![[10.0, 0.0], [0.0, 0.0]]);
        let sorted = TokenOptions {
            sort_by_distance: true,
            ..opts
        };
        let (env, _) = build_tokens("t", &v, &sorted).unwrap();
        assert_eq!(env.idx, vec![4, 1, 1]);
        let trunc = TokenOptions {
            truncate_nearest: true,
            max_len: 2,
            ..opts
        };
        let (env, _) = build_tokens("t", &v, &trunc).unwrap();
        assert_eq!(env.pos, vec![[10.0, 0.0], [0.0, 0.0]]);
        assert_eq!((env.n_lane, env.n_agent), (1, 1));
    }

    #[test]
    fn unset_type_collides_and_missing_target_is_an_error() {
        // Unset agent (col 7) at the origin: type 0 (+1 when moving), ego index -4 / -3.
        let v = vd(&[&[(0, 0.0), (2, 0.5), (5, 4.0), (7, 1.0), (44, 0.0)]]);
        let (env, ego) = build_tokens("t", &v, &TokenOptions::default()).unwrap();
        assert_eq!(env.idx, vec![1]);
        assert_eq!(ego.idx, [-3; 11]);
        let v = vd(&[&[(0, 3.0), (5, 4.0), (8, 1.0), (44, 0.0)]]);
        assert!(matches!(
            build_tokens("t", &v, &TokenOptions::default()),
            Err(FeatureError::NoSample { .. })
        ));
        let v = vd(&[&[(0, f32::NAN), (5, 4.0), (8, 1.0), (44, 0.0)]]);
        assert!(matches!(
            build_tokens("t", &v, &TokenOptions::default()),
            Err(FeatureError::BadValue { .. })
        ));
    }
}
