//! The networks' inputs: plain arrays (variant A's [`ModelAInputs`], made from a features
//! `ABatch` by [`ModelAInputs::from_batch`]; variant B's are the features crate's
//! [`BNetworkInputs`], part of its `BBatch`), read from fixture tensors, and beside each the one
//! conversion into device tensors ([`ModelAInputs::to_batch`] -> [`ATensors`],
//! [`BTensors::new`] -> [`BTensors`]).

use burn::tensor::{Device, Int, Tensor};
use features::b::batch::BNetworkInputs;
use features::stream::ABatch;

use crate::config::{ModelAConfig, ModelBConfig};
use crate::error::{ModelError, Result};
use crate::masks::{self, HptrMask, LocalMask};
use crate::nn::{from_host, int_from_host};
use crate::store::{HostTensor, TensorMap};

/// Model A batch, row-major plain arrays (B = `batch`, N = `n_tokens`, T = history steps).
/// Positions are in metres in the target frame; the model divides them by `max_dist` once.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelAInputs {
    /// Batch rows B.
    pub batch: usize,
    /// Tokens per row N (1200 in the reference).
    pub n_tokens: usize,
    /// [B, N] token types 0..=10 (10 = pad). Reference name `env_idxs_src_tokens`.
    pub env_idx: Vec<i32>,
    /// [B, N, 2] token xy. `env_pos_src_tokens`.
    pub env_pos: Vec<f32>,
    /// [B, N] true = real token. `env_src_mask`.
    pub env_mask: Vec<bool>,
    /// [B, N] view-B types (pre-training only). `env_idxs_src_tokens_b`.
    pub env_idx_b: Option<Vec<i32>>,
    /// [B, N, 2] view-B xy (pre-training only). `env_pos_src_tokens_b`.
    pub env_pos_b: Option<Vec<f32>>,
    /// [B, T] ego token types 0..=5. `ego_idxs_semantic_embedding`.
    pub ego_idx: Vec<i32>,
    /// [B, T, 2] ego history xy. `ego_pos_src_tokens`.
    pub ego_pos: Vec<f32>,
}

fn bad(name: &str, message: impl Into<String>) -> ModelError {
    ModelError::Input {
        name: name.to_string(),
        message: message.into(),
    }
}

fn check_len(name: &str, len: usize, want: usize) -> Result<()> {
    if len != want {
        return Err(bad(name, format!("has {len} values, expected {want}")));
    }
    Ok(())
}

impl ModelAInputs {
    /// The reference tensor names of the forward arguments.
    pub const NAMES: [&'static str; 7] = [
        "env_idxs_src_tokens",
        "env_pos_src_tokens",
        "env_idxs_src_tokens_b",
        "env_pos_src_tokens_b",
        "env_src_mask",
        "ego_idxs_semantic_embedding",
        "ego_pos_src_tokens",
    ];

    /// The network's inputs of a features batch (with its RBT view B when the batch has one;
    /// view B keeps the token types of view A).
    pub fn from_batch(b: &ABatch) -> Self {
        ModelAInputs {
            batch: b.size,
            n_tokens: b.max_len,
            env_idx: b.env_idx.clone(),
            env_pos: b.env_pos.clone(),
            env_mask: b.env_mask.clone(),
            env_idx_b: b.env_pos_b.as_ref().map(|_| b.env_idx.clone()),
            env_pos_b: b.env_pos_b.clone(),
            ego_idx: b.ego_idx.clone(),
            ego_pos: b.ego_pos.clone(),
        }
    }

    /// Read from tensors named like the fixtures' `a-inputs` (view B optional).
    pub fn from_tensors(map: &TensorMap) -> Result<Self> {
        let idx = map.require("env_idxs_src_tokens", &[None, None])?;
        let (b, n) = (idx.shape[0], idx.shape[1]);
        let ego = map.require("ego_idxs_semantic_embedding", &[Some(b), None])?;
        let t = ego.shape[1];
        let i32s = |x: &HostTensor| x.to_i64().into_iter().map(|v| v as i32).collect::<Vec<_>>();
        let env_idx_b = match map.get("env_idxs_src_tokens_b") {
            Some(_) => Some(i32s(
                map.require("env_idxs_src_tokens_b", &[Some(b), Some(n)])?,
            )),
            None => None,
        };
        let env_pos_b = match map.get("env_pos_src_tokens_b") {
            Some(_) => Some(
                map.require("env_pos_src_tokens_b", &[Some(b), Some(n), Some(2)])?
                    .to_f32(),
            ),
            None => None,
        };
        Ok(Self {
            batch: b,
            n_tokens: n,
            env_idx: i32s(idx),
            env_pos: map
                .require("env_pos_src_tokens", &[Some(b), Some(n), Some(2)])?
                .to_f32(),
            env_mask: map.require("env_src_mask", &[Some(b), Some(n)])?.to_bool(),
            env_idx_b,
            env_pos_b,
            ego_idx: i32s(ego),
            ego_pos: map
                .require("ego_pos_src_tokens", &[Some(b), Some(t), Some(2)])?
                .to_f32(),
        })
    }

    /// Keep only the rows `rows` (in that order).
    pub fn select_rows(&self, rows: &[usize]) -> Result<Self> {
        let (n, t) = (self.n_tokens, self.ego_idx.len() / self.batch.max(1));
        for &r in rows {
            if r >= self.batch {
                return Err(bad(
                    "rows",
                    format!("row {r} out of range (batch {})", self.batch),
                ));
            }
        }
        fn pick<T: Clone>(v: &[T], rows: &[usize], w: usize) -> Vec<T> {
            rows.iter()
                .flat_map(|&r| v[r * w..(r + 1) * w].to_vec())
                .collect()
        }
        Ok(Self {
            batch: rows.len(),
            n_tokens: n,
            env_idx: pick(&self.env_idx, rows, n),
            env_pos: pick(&self.env_pos, rows, 2 * n),
            env_mask: pick(&self.env_mask, rows, n),
            env_idx_b: self.env_idx_b.as_ref().map(|v| pick(v, rows, n)),
            env_pos_b: self.env_pos_b.as_ref().map(|v| pick(v, rows, 2 * n)),
            ego_idx: pick(&self.ego_idx, rows, t),
            ego_pos: pick(&self.ego_pos, rows, 2 * t),
        })
    }

    /// Check sizes and index ranges.
    pub fn validate(&self, config: &ModelAConfig) -> Result<()> {
        let (b, n, t) = (self.batch, self.n_tokens, config.history);
        if b == 0 || n == 0 {
            return Err(bad("batch", "empty batch"));
        }
        check_len("env_idxs_src_tokens", self.env_idx.len(), b * n)?;
        check_len("env_pos_src_tokens", self.env_pos.len(), b * n * 2)?;
        check_len("env_src_mask", self.env_mask.len(), b * n)?;
        check_len("ego_idxs_semantic_embedding", self.ego_idx.len(), b * t)?;
        check_len("ego_pos_src_tokens", self.ego_pos.len(), b * t * 2)?;
        if let Some(v) = &self.env_idx_b {
            check_len("env_idxs_src_tokens_b", v.len(), b * n)?;
        }
        if let Some(v) = &self.env_pos_b {
            check_len("env_pos_src_tokens_b", v.len(), b * n * 2)?;
        }
        let in_range = |v: &[i32], hi: i32| v.iter().all(|&x| (0..hi).contains(&x));
        if !in_range(&self.env_idx, 11)
            || !self.env_idx_b.as_deref().is_none_or(|v| in_range(v, 11))
        {
            return Err(bad("env_idxs_src_tokens", "token types must be in 0..=10"));
        }
        if !in_range(&self.ego_idx, 6) {
            return Err(bad(
                "ego_idxs_semantic_embedding",
                "ego types must be in 0..=5",
            ));
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !finite(&self.env_pos)
            || !finite(&self.ego_pos)
            || !self.env_pos_b.as_deref().is_none_or(finite)
        {
            return Err(bad("env_pos_src_tokens", "positions must be finite"));
        }
        Ok(())
    }
}

/// Model A inputs as device tensors (built once by [`ModelAInputs::to_batch`]).
#[derive(Debug, Clone)]
pub struct ATensors {
    /// [B, N] token types.
    pub env_idx: Tensor<2, Int>,
    /// [B, N, 2] token positions / max_dist.
    pub env_pos: Tensor<3>,
    /// [B, N] view-B token types (pre-training only).
    pub env_idx_b: Option<Tensor<2, Int>>,
    /// [B, N, 2] view-B positions / max_dist.
    pub env_pos_b: Option<Tensor<3>>,
    /// [B, W, 1, 3w] block-local attention mask.
    pub local_mask: LocalMask<4>,
    /// [B, 1, 1, N] RED cross-attention key bias.
    pub red_bias: Tensor<4>,
    /// [B, N] 1 for real tokens, 0 for padding.
    pub env_valid: Tensor<2>,
    /// [B, T] ego token types.
    pub ego_idx: Tensor<2, Int>,
    /// [B, T, 2] ego positions / max_dist.
    pub ego_pos: Tensor<3>,
    /// [B, T, 1] temporal feature t/(T-1).
    pub ego_time: Tensor<3>,
    /// Batch rows.
    pub batch: usize,
}

impl ATensors {
    /// Rows `start..end` of the batch (all tensors narrowed along dim 0, no copy).
    pub fn rows(&self, start: usize, end: usize) -> ATensors {
        let len = end - start;
        ATensors {
            env_idx: self.env_idx.clone().narrow(0, start, len),
            env_pos: self.env_pos.clone().narrow(0, start, len),
            env_idx_b: self
                .env_idx_b
                .as_ref()
                .map(|t| t.clone().narrow(0, start, len)),
            env_pos_b: self
                .env_pos_b
                .as_ref()
                .map(|t| t.clone().narrow(0, start, len)),
            local_mask: self.local_mask.rows(start, len),
            red_bias: self.red_bias.clone().narrow(0, start, len),
            env_valid: self.env_valid.clone().narrow(0, start, len),
            ego_idx: self.ego_idx.clone().narrow(0, start, len),
            ego_pos: self.ego_pos.clone().narrow(0, start, len),
            ego_time: self.ego_time.clone().narrow(0, start, len),
            batch: len,
        }
    }
}

impl ModelAInputs {
    /// The one conversion of plain arrays into device tensors.
    pub fn to_batch(&self, config: &ModelAConfig, device: &Device) -> Result<ATensors> {
        self.validate(config)?;
        let (b, n, t) = (self.batch, self.n_tokens, config.history);
        let inv = 1.0 / config.max_dist;
        let idx = |v: &[i32]| v.iter().map(|&x| x as i64).collect::<Vec<_>>();
        let pos = |v: &[f32]| v.iter().map(|&x| x * inv).collect::<Vec<_>>();
        let blocked: Vec<bool> = if config.legacy_inverted_red_mask {
            self.env_mask.clone()
        } else {
            // RED tokens attend to real tokens; a sample without any real token attends to all
            // positions instead of producing NaN.
            let mut blk: Vec<bool> = self.env_mask.iter().map(|&m| !m).collect();
            for r in 0..b {
                if blk[r * n..(r + 1) * n].iter().all(|&x| x) {
                    blk[r * n..(r + 1) * n].iter_mut().for_each(|x| *x = false);
                }
            }
            blk
        };
        let mut time = Vec::with_capacity(b * t);
        for _ in 0..b {
            for s in 0..t {
                time.push(if t > 1 {
                    s as f32 / (t - 1) as f32
                } else {
                    0.0
                });
            }
        }
        Ok(ATensors {
            env_idx: int_from_host(idx(&self.env_idx), [b, n], device),
            env_pos: from_host(pos(&self.env_pos), [b, n, 2], device),
            env_idx_b: self
                .env_idx_b
                .as_ref()
                .map(|v| int_from_host(idx(v), [b, n], device)),
            env_pos_b: self
                .env_pos_b
                .as_ref()
                .map(|v| from_host(pos(v), [b, n, 2], device)),
            local_mask: masks::block_local_mask(&self.env_mask, b, n, config.window, device),
            red_bias: masks::key_bias(&blocked, b, n, f32::NEG_INFINITY, device),
            env_valid: from_host(
                self.env_mask
                    .iter()
                    .map(|&m| if m { 1.0 } else { 0.0 })
                    .collect(),
                [b, n],
                device,
            ),
            ego_idx: int_from_host(idx(&self.ego_idx), [b, t], device),
            ego_pos: from_host(pos(&self.ego_pos), [b, t, 2], device),
            ego_time: from_host(time, [b, t, 1], device),
            batch: b,
        })
    }
}

/// Variant B's inputs, read from tensors named like the fixtures' `b-inputs`
/// ([`BNetworkInputs::NAMES`]; sizes other than the reference's are taken from the shapes).
pub fn read_b_inputs(map: &TensorMap, config: &ModelBConfig) -> Result<BNetworkInputs> {
    let tv = map.require("target_valid", &[None, None, Some(config.history)])?;
    let (s, nt) = (tv.shape[0], tv.shape[1]);
    let (h, p) = (Some(config.history), Some(config.pl_nodes));
    let ov = map.require("other_valid", &[Some(s), Some(nt), None, h])?;
    let o = ov.shape[2];
    let mv = map.require("map_valid", &[Some(s), Some(nt), None, p])?;
    let m = mv.shape[2];
    let lv = map.require("tl_valid", &[Some(s), Some(nt), h, None])?;
    let l = lv.shape[3];
    let a = Some(config.agent_attr);
    Ok(BNetworkInputs {
        scenes: s,
        n_target: nt,
        n_other: o,
        n_map: m,
        n_tl: l,
        target_valid: tv.to_bool(),
        target_type: map
            .require("target_type", &[Some(s), Some(nt), Some(3)])?
            .to_bool(),
        target_attr: map
            .require("target_attr", &[Some(s), Some(nt), h, a])?
            .to_f32(),
        other_valid: ov.to_bool(),
        other_attr: map
            .require("other_attr", &[Some(s), Some(nt), Some(o), h, a])?
            .to_f32(),
        tl_valid: lv.to_bool(),
        tl_attr: map
            .require(
                "tl_attr",
                &[Some(s), Some(nt), h, Some(l), Some(config.tl_attr)],
            )?
            .to_f32(),
        map_valid: mv.to_bool(),
        map_attr: map
            .require(
                "map_attr",
                &[Some(s), Some(nt), Some(m), p, Some(config.map_attr)],
            )?
            .to_f32(),
    })
}

/// Checks variant B's inputs against the configuration: every array's length, finite
/// attributes.
pub fn check_b_inputs(x: &BNetworkInputs, c: &ModelBConfig) -> Result<()> {
    let nb = x.n_batch();
    let t = c.history;
    if nb == 0 {
        return Err(bad("target_valid", "empty batch"));
    }
    check_len("target_valid", x.target_valid.len(), nb * t)?;
    check_len("target_type", x.target_type.len(), nb * 3)?;
    check_len("target_attr", x.target_attr.len(), nb * t * c.agent_attr)?;
    check_len("other_valid", x.other_valid.len(), nb * x.n_other * t)?;
    check_len(
        "other_attr",
        x.other_attr.len(),
        nb * x.n_other * t * c.agent_attr,
    )?;
    check_len("tl_valid", x.tl_valid.len(), nb * t * x.n_tl)?;
    check_len("tl_attr", x.tl_attr.len(), nb * t * x.n_tl * c.tl_attr)?;
    check_len("map_valid", x.map_valid.len(), nb * x.n_map * c.pl_nodes)?;
    check_len(
        "map_attr",
        x.map_attr.len(),
        nb * x.n_map * c.pl_nodes * c.map_attr,
    )?;
    for (name, v) in [
        ("target_attr", &x.target_attr),
        ("other_attr", &x.other_attr),
        ("tl_attr", &x.tl_attr),
        ("map_attr", &x.map_attr),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(bad(
                name,
                "attributes must be finite (invalid entries may hold garbage, not NaN)",
            ));
        }
    }
    Ok(())
}

/// Model B inputs as device tensors (built once by [`BTensors::new`]).
#[derive(Debug, Clone)]
pub struct BTensors {
    pub(crate) scenes: usize,
    pub(crate) n_target: usize,
    pub(crate) n_map: usize,
    pub(crate) n_tl: usize,
    /// [S·8] target valid (any history step), host copy.
    pub valid: Vec<bool>,
    pub(crate) target_attr: Tensor<3>,
    pub(crate) target_keep: Tensor<3>,
    pub(crate) target_mask: HptrMask,
    pub(crate) other_attr: Tensor<3>,
    pub(crate) other_keep: Tensor<3>,
    pub(crate) map_attr: Tensor<4>,
    pub(crate) map_keep: Tensor<4>,
    pub(crate) tl_attr: Tensor<4>,
    pub(crate) tl_keep: Tensor<4>,
    pub(crate) local_attn_mask: LocalMask<5>,
    pub(crate) local_mask: HptrMask,
    pub(crate) valid_f: Tensor<3>,
    pub(crate) type_f: Tensor<2>,
    pub(crate) ctx_mask: HptrMask,
    pub(crate) latent_mask: HptrMask,
    /// [S·8, 2985] decoder context validity, host copy.
    pub context_valid: Vec<bool>,
}

impl BTensors {
    /// Target rows `start..end` (rows are `scene * n_target + target`) as a batch of one scene
    /// with `end - start` targets; tensors are narrowed along dim 0 (no copy).
    pub fn rows(&self, start: usize, end: usize) -> BTensors {
        let len = end - start;
        let nb = self.scenes * self.n_target;
        let n_ctx = self.context_valid.len() / nb.max(1);
        let cut3 = |t: &Tensor<3>| t.clone().narrow(0, start, len);
        let cut4 = |t: &Tensor<4>| t.clone().narrow(0, start, len);
        BTensors {
            scenes: 1,
            n_target: len,
            n_map: self.n_map,
            n_tl: self.n_tl,
            valid: self.valid[start..end].to_vec(),
            target_attr: cut3(&self.target_attr),
            target_keep: cut3(&self.target_keep),
            target_mask: self.target_mask.rows(start, len),
            other_attr: cut3(&self.other_attr),
            other_keep: cut3(&self.other_keep),
            map_attr: cut4(&self.map_attr),
            map_keep: cut4(&self.map_keep),
            tl_attr: cut4(&self.tl_attr),
            tl_keep: cut4(&self.tl_keep),
            local_attn_mask: self.local_attn_mask.rows(start, len),
            local_mask: self.local_mask.rows(start, len),
            valid_f: cut3(&self.valid_f),
            type_f: self.type_f.clone().narrow(0, start, len),
            ctx_mask: self.ctx_mask.rows(start, len),
            latent_mask: self.latent_mask.rows(start, len),
            context_valid: self.context_valid[start * n_ctx..end * n_ctx].to_vec(),
        }
    }
}

impl BTensors {
    /// The one conversion of variant B's host arrays into device tensors (checked first).
    pub fn new(x: &BNetworkInputs, c: &ModelBConfig, device: &Device) -> Result<BTensors> {
        check_b_inputs(x, c)?;
        let nb = x.n_batch();
        let (t, o, m, p, l) = (c.history, x.n_other, x.n_map, c.pl_nodes, x.n_tl);
        let valid: Vec<bool> = (0..nb)
            .map(|r| x.target_valid[r * t..(r + 1) * t].iter().any(|&x| x))
            .collect();
        let other_valid: Vec<bool> = (0..nb * o).map(|r| x.other_valid[r * t + t - 1]).collect();
        let other_attr = gather_last_step(&x.other_attr, nb * o, t, c.agent_attr);
        let n_local = m * p + o;
        let mut local_valid = Vec::with_capacity(nb * n_local);
        for r in 0..nb {
            local_valid.extend_from_slice(&x.map_valid[r * m * p..(r + 1) * m * p]);
            local_valid.extend_from_slice(&other_valid[r * o..(r + 1) * o]);
        }
        let n_ctx = 1 + 1 + t + t * l + n_local + c.red_tokens;
        let mut ctx_valid = Vec::with_capacity(nb * n_ctx);
        for r in 0..nb {
            ctx_valid.extend(std::iter::repeat_n(true, 2 + t));
            ctx_valid.extend_from_slice(&x.tl_valid[r * t * l..(r + 1) * t * l]);
            ctx_valid.extend_from_slice(&local_valid[r * n_local..(r + 1) * n_local]);
            ctx_valid.extend(std::iter::repeat_n(true, c.red_tokens));
        }
        let latent_valid: Vec<bool> = valid
            .iter()
            .flat_map(|&v| std::iter::repeat_n(v, c.latents))
            .collect();
        Ok(BTensors {
            scenes: x.scenes,
            n_target: x.n_target,
            n_map: m,
            n_tl: l,
            valid: valid.clone(),
            target_attr: from_host(x.target_attr.clone(), [nb, t, c.agent_attr], device),
            target_keep: masks::keep(&x.target_valid, nb, t, device),
            target_mask: masks::hptr_mask(&x.target_valid, nb, t, device),
            other_attr: from_host(other_attr, [nb, o, c.agent_attr], device),
            other_keep: masks::keep(&other_valid, nb, o, device),
            map_attr: from_host(x.map_attr.clone(), [nb, m, p, c.map_attr], device),
            map_keep: from_host(bool_f32(&x.map_valid), [nb, m, p, 1], device),
            tl_attr: from_host(x.tl_attr.clone(), [nb, t, l, c.tl_attr], device),
            tl_keep: from_host(bool_f32(&x.tl_valid), [nb, t, l, 1], device),
            local_attn_mask: masks::exact_local_mask(
                &local_valid,
                nb,
                n_local,
                c.local_window,
                device,
            ),
            local_mask: masks::hptr_mask(&local_valid, nb, n_local, device),
            valid_f: from_host(bool_f32(&valid), [nb, 1, 1], device),
            type_f: from_host(bool_f32(&x.target_type), [nb, 3], device),
            ctx_mask: masks::hptr_mask(&ctx_valid, nb, n_ctx, device),
            latent_mask: masks::hptr_mask(&latent_valid, nb, c.latents, device),
            context_valid: ctx_valid,
        })
    }
}

fn gather_last_step(v: &[f32], rows: usize, t: usize, f: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * f);
    for r in 0..rows {
        let base = (r * t + t - 1) * f;
        out.extend_from_slice(&v[base..base + f]);
    }
    out
}

fn bool_f32(v: &[bool]) -> Vec<f32> {
    v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect()
}
