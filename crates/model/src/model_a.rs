//! Variant A: `RedMotionCrossFusion` (KIT-MRT/red-motion, mlp-dec head, RBT pre-training heads).

use burn::module::{Module, Param};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Int, Tensor};

use crate::config::{ModelAConfig, Projector};
use crate::error::{ModelError, Result};
use crate::inputs::ModelAInputs;
use crate::masks::{self, LocalMask};
use crate::nn::{
    BlockLocalAttn, CrossTransformer, Dropout, Embedding, LayerNorm, Linear, PostNormAttn,
    PostNormFfn, PostNormLayer, constant, from_host, int_from_host,
};
use crate::weights::{Layout, Named, ParamVisitor, join};

/// One post-norm block-local transformer layer (`road_env_encoder.encoder.layers.i`).
#[derive(Module, Debug)]
pub(crate) struct LocalLayer {
    attention: BlockLocalAttn,
    attention_norm: LayerNorm,
    feed_forward: PostNormFfn,
}

impl LocalLayer {
    /// One layer of width `d`, window `window`, FFN width `ffn`.
    pub(crate) fn new(d: usize, window: usize, ffn: usize, device: &Device) -> Self {
        Self {
            attention: BlockLocalAttn::new(d, window, device),
            attention_norm: LayerNorm::new(d, 1e-5, device),
            feed_forward: PostNormFfn::new(d, ffn, device),
        }
    }

    /// x: [B, N, D], mask: [B, W, 1, 3w] -> [B, N, D]; `drop` on both sublayer outputs.
    pub(crate) fn forward(&self, x: Tensor<3>, mask: &LocalMask<4>, drop: Dropout) -> Tensor<3> {
        let a = self.attention.forward(x.clone(), mask);
        let x = self.attention_norm.forward(x + drop.apply(a));
        self.feed_forward.forward(x, drop)
    }
}

impl Named for LocalLayer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.attention
            .visit_named(&join(prefix, "attention.sublayer"), v);
        self.attention_norm
            .visit_named(&join(prefix, "attention.norm"), v);
        self.feed_forward
            .visit_named(&join(prefix, "feed_forward"), v);
    }
}

/// One parallel-decoder layer (`global_env_decoder.layers.i`).
#[derive(Module, Debug)]
pub(crate) struct RedDecoderLayer {
    self_attn: PostNormAttn,
    cross_attn: PostNormAttn,
    feed_forward: PostNormFfn,
}

impl Named for RedDecoderLayer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.self_attn.visit_named(&join(prefix, "self_attn"), v);
        self.cross_attn.visit_named(&join(prefix, "cross_attn"), v);
        self.feed_forward
            .visit_named(&join(prefix, "feed_forward"), v);
    }
}

/// Barlow-Twins projector: Linear -> BatchNorm1d -> ReLU -> Linear (`projection_head.{0,1,3}`).
#[derive(Module, Debug)]
pub struct ProjectorHead {
    l1: Linear,
    bn_g: Param<Tensor<1>>,
    bn_b: Param<Tensor<1>>,
    #[module(skip)]
    running_mean: Vec<f32>,
    #[module(skip)]
    running_var: Vec<f32>,
    #[module(skip)]
    num_batches_tracked: i64,
    l2: Linear,
}

impl ProjectorHead {
    /// Linear(d_in, hidden) -> BatchNorm1d(hidden) -> ReLU -> Linear(hidden, z).
    pub(crate) fn new(d_in: usize, hidden: usize, z: usize, device: &Device) -> Self {
        Self {
            l1: Linear::new(d_in, hidden, true, device),
            bn_g: constant([hidden], 1.0, device),
            bn_b: constant([hidden], 0.0, device),
            running_mean: vec![0.0; hidden],
            running_var: vec![1.0; hidden],
            num_batches_tracked: 0,
            l2: Linear::new(hidden, z, true, device),
        }
    }

    /// Train-mode forward (BatchNorm with batch statistics, biased variance, eps 1e-5).
    /// y: [N, d_in] -> z: [N, z]
    pub fn forward_train(&self, y: Tensor<2>) -> Tensor<2> {
        let h = self.l1.forward(y);
        let (var, mean) = h.clone().var_mean_bias(0);
        let hn = (h - mean) / var.add_scalar(1e-5).sqrt();
        let hn = hn * self.bn_g.val().unsqueeze_dim(0) + self.bn_b.val().unsqueeze_dim(0);
        self.l2.forward(relu(hn))
    }

    /// Replace the first linear layer's weight (file layout `[hidden, d_in]`), e.g. to build the
    /// fixtures' learned-ag projector from the stored mean-var one.
    pub fn with_first_weight(
        mut self,
        torch_weight: &[f32],
        hidden: usize,
        d_in: usize,
        device: &Device,
    ) -> Self {
        let mut t = vec![0.0f32; hidden * d_in];
        for r in 0..hidden {
            for c in 0..d_in {
                t[c * hidden + r] = torch_weight[r * d_in + c];
            }
        }
        self.l1.w = Param::from_tensor(from_host(t, [d_in, hidden], device));
        self
    }

    /// First linear layer weight in file layout `[hidden, d_in]`.
    pub fn first_weight(&self) -> (Vec<f32>, usize, usize) {
        let [d_in, hidden] = self.l1.w.dims();
        let v: Vec<f32> = crate::to_vec(self.l1.w.val());
        let mut t = vec![0.0f32; v.len()];
        for c in 0..d_in {
            for r in 0..hidden {
                t[r * d_in + c] = v[c * hidden + r];
            }
        }
        (t, hidden, d_in)
    }
}

impl Named for ProjectorHead {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.l1.visit_named(&join(prefix, "0"), v);
        v.param(&join(prefix, "1.weight"), &mut self.bn_g, Layout::Plain);
        v.param(&join(prefix, "1.bias"), &mut self.bn_b, Layout::Plain);
        let n = self.running_mean.len();
        v.buffer(
            &join(prefix, "1.running_mean"),
            &[n],
            &mut self.running_mean,
        );
        v.buffer(&join(prefix, "1.running_var"), &[n], &mut self.running_var);
        v.int_scalar(
            &join(prefix, "1.num_batches_tracked"),
            &mut self.num_batches_tracked,
        );
        self.l2.visit_named(&join(prefix, "3"), v);
    }
}

/// The pre-training heads every model-A checkpoint carries.
#[derive(Module, Debug)]
pub struct PretrainHeads {
    /// `learn_reduction_feats`: Linear(D -> 16) per RED token (learned-ag).
    learn_reduction_feats: Linear,
    /// `projection_head` (absent for [`Projector::None`] and [`Projector::RedMae`]).
    pub projection_head: Option<ProjectorHead>,
    /// red-mae reconstruction decoder (only for [`Projector::RedMae`]).
    pub(crate) mae: Option<crate::pretrain::MaeDecoder>,
}

impl Named for PretrainHeads {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.learn_reduction_feats
            .visit_named(&join(prefix, "learn_reduction_feats"), v);
        if let Some(p) = &mut self.projection_head {
            p.visit_named(&join(prefix, "projection_head"), v);
        }
        if let Some(m) = &mut self.mae {
            m.visit_named(prefix, v);
        }
    }
}

/// Model A, `RedMotionCrossFusion`.
#[derive(Module, Debug)]
pub struct RedMotionA {
    env_embedding: Embedding,
    env_to_dim: Linear,
    env_layers: Vec<LocalLayer>,
    red_semantic: Embedding,
    red_pos: Embedding,
    decoder_layers: Vec<RedDecoderLayer>,
    decoder_linear: Linear,
    traj_embedding: Embedding,
    traj_to_dim: Linear,
    traj_layers: Vec<PostNormLayer>,
    traj_linear: Linear,
    fusion_layers: Vec<PostNormLayer>,
    fusion_tokens: Embedding,
    cross: CrossTransformer,
    head_norm: LayerNorm,
    head: Linear,
    /// Pre-training heads (no part in the fine-tuning forward).
    pub pretrain: PretrainHeads,
    #[module(skip)]
    config: ModelAConfig,
}

impl Named for RedMotionA {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        let p = |s: &str| join(prefix, s);
        self.env_embedding
            .visit_named(&p("road_env_encoder.encoder_semantic_embedding"), v);
        self.env_to_dim
            .visit_named(&p("road_env_encoder.to_dim_model"), v);
        for (i, l) in self.env_layers.iter_mut().enumerate() {
            l.visit_named(&p(&format!("road_env_encoder.encoder.layers.{i}")), v);
        }
        self.red_semantic
            .visit_named(&p("decoder_semantic_embedding"), v);
        self.red_pos.visit_named(&p("decoder_pos_embedding"), v);
        for (i, l) in self.decoder_layers.iter_mut().enumerate() {
            l.visit_named(&p(&format!("global_env_decoder.layers.{i}")), v);
        }
        self.decoder_linear
            .visit_named(&p("global_env_decoder.linear"), v);
        self.traj_embedding
            .visit_named(&p("ego_trajectory_encoder.semantic_embedding"), v);
        self.traj_to_dim
            .visit_named(&p("ego_trajectory_encoder.to_dim_model"), v);
        for (i, l) in self.traj_layers.iter_mut().enumerate() {
            l.visit_named(&p(&format!("ego_trajectory_encoder.layers.{i}")), v);
        }
        self.traj_linear
            .visit_named(&p("ego_trajectory_encoder.linear"), v);
        for (i, l) in self.fusion_layers.iter_mut().enumerate() {
            l.visit_named(&p(&format!("local_fusion_block.layers.{i}")), v);
        }
        self.fusion_tokens.visit_named(&p("fusion_embeddings"), v);
        self.cross.visit_named(&p("cross_fusion_block"), v);
        self.head_norm.visit_named(&p("motion_head.0"), v);
        self.head.visit_named(&p("motion_head.1"), v);
        self.pretrain.visit_named(prefix, v);
    }
}

crate::weights::impl_weight_io!(RedMotionA, ModelAConfig);

/// Model A inputs as device tensors (built once by [`ModelAInputs::to_batch`]).
#[derive(Debug, Clone)]
pub struct ABatch {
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

/// Model A forward outputs.
#[derive(Debug, Clone)]
pub struct AOutput {
    /// [B, K] confidence logits.
    pub conf_logits: Tensor<2>,
    /// [B, K, P, 2] trajectories (P = predicted points).
    pub traj: Tensor<4>,
    /// Selected intermediates (same names as the fixtures, without `inter.`).
    pub inter: AIntermediates,
}

/// Model A intermediates.
#[derive(Debug, Clone)]
pub struct AIntermediates {
    /// [B, N, D] token embeddings (local transformer input).
    pub token_embeddings: Tensor<3>,
    /// [B, N, D] local transformer output.
    pub local_tokens: Tensor<3>,
    /// [B, R, D] RED tokens.
    pub red_tokens: Tensor<3>,
    /// [B, T, D] trajectory encoder output.
    pub traj_tokens: Tensor<3>,
    /// [B, T, D] local fusion output.
    pub fused_traj_tokens: Tensor<3>,
    /// [B, 1+T, D] CrossTransformer small branch.
    pub cross_fusion_small: Tensor<3>,
    /// [B, D] CrossTransformer large cls.
    pub cross_fusion_large_cls: Tensor<2>,
    /// [B, D] pooled.
    pub pooled: Tensor<2>,
    /// [B, K + K·P·2] head output.
    pub head_out: Tensor<2>,
}

impl ABatch {
    /// Rows `start..end` of the batch (all tensors narrowed along dim 0, no copy).
    pub fn rows(&self, start: usize, end: usize) -> ABatch {
        let len = end - start;
        ABatch {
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

impl AOutput {
    /// Concatenate per-row outputs along the batch axis.
    fn cat(parts: Vec<AOutput>) -> AOutput {
        macro_rules! cat {
            ($($f:ident).+) => {
                Tensor::cat(parts.iter().map(|p| p.$($f).+.clone()).collect(), 0)
            };
        }
        AOutput {
            conf_logits: cat!(conf_logits),
            traj: cat!(traj),
            inter: AIntermediates {
                token_embeddings: cat!(inter.token_embeddings),
                local_tokens: cat!(inter.local_tokens),
                red_tokens: cat!(inter.red_tokens),
                traj_tokens: cat!(inter.traj_tokens),
                fused_traj_tokens: cat!(inter.fused_traj_tokens),
                cross_fusion_small: cat!(inter.cross_fusion_small),
                cross_fusion_large_cls: cat!(inter.cross_fusion_large_cls),
                pooled: cat!(inter.pooled),
                head_out: cat!(inter.head_out),
            },
        }
    }
}

impl ModelAInputs {
    /// The one conversion of plain arrays into device tensors.
    pub fn to_batch(&self, config: &ModelAConfig, device: &Device) -> Result<ABatch> {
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
        Ok(ABatch {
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

impl RedMotionA {
    /// A randomly initialised model.
    pub fn new(config: &ModelAConfig, device: &Device) -> Result<Self> {
        config.validate()?;
        let d = config.dim;
        let c = config;
        let layer = |heads, ffn| PostNormLayer::new(d, heads, ffn, device);
        let proj_in = match c.projector {
            Projector::None | Projector::RedMae => 0,
            Projector::MeanVar => 2 * c.red_tokens,
            Projector::Learned => c.learned_feats * c.red_tokens,
            Projector::TrajEnv => 2 * d,
        };
        Ok(Self {
            env_embedding: Embedding::new(11, 4, device),
            env_to_dim: Linear::new(6, d, true, device),
            env_layers: (0..c.env_layers)
                .map(|_| LocalLayer::new(d, c.window, c.env_ffn, device))
                .collect(),
            red_semantic: Embedding::new(c.red_tokens, d - c.red_pos_dim, device),
            red_pos: Embedding::new(c.red_tokens, c.red_pos_dim, device),
            decoder_layers: (0..c.decoder_layers)
                .map(|_| RedDecoderLayer {
                    self_attn: PostNormAttn::new(d, c.decoder_heads, device),
                    cross_attn: PostNormAttn::new(d, c.decoder_heads, device),
                    feed_forward: PostNormFfn::new(d, c.decoder_ffn, device),
                })
                .collect(),
            decoder_linear: Linear::new(d, d, true, device),
            traj_embedding: Embedding::new(6, 4, device),
            traj_to_dim: Linear::new(7, d, true, device),
            traj_layers: (0..c.traj_layers)
                .map(|_| layer(c.traj_heads, c.traj_ffn))
                .collect(),
            traj_linear: Linear::new(d, d, true, device),
            fusion_layers: (0..c.fusion_layers)
                .map(|_| layer(c.fusion_heads, c.fusion_ffn))
                .collect(),
            fusion_tokens: Embedding::new(2, d, device),
            cross: CrossTransformer::new(d, c.cross_depth, c.cross_heads, true, device),
            head_norm: LayerNorm::new(d, 1e-6, device),
            head: Linear::new(
                d,
                c.proposals + c.proposals * 2 * c.n_points(),
                true,
                device,
            ),
            pretrain: PretrainHeads {
                learn_reduction_feats: Linear::new(d, c.learned_feats, true, device),
                projection_head: (proj_in > 0)
                    .then(|| ProjectorHead::new(proj_in, c.projector_hidden, c.z_dim, device)),
                mae: (c.projector == Projector::RedMae)
                    .then(|| crate::pretrain::MaeDecoder::new(c, device)),
            },
            config: config.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelAConfig {
        &self.config
    }

    /// Parameters without the pre-training projector or reconstruction decoder
    /// (`learn_reduction_feats` included, as in the reference count 9,181,338 for K = 6, H = 80).
    pub fn num_params_core(&self) -> usize {
        self.num_params()
            - self
                .pretrain
                .projection_head
                .as_ref()
                .map_or(0, |p| p.num_params())
            - self.pretrain.mae.as_ref().map_or(0, |m| m.num_params())
    }

    /// Visit the parameters of the local transformer (token embedding, input linear and the
    /// block-local layers), e.g. to inspect their gradients.
    pub fn visit_local_encoder<V: burn::module::ModuleVisitor>(&self, v: &mut V) {
        self.env_embedding.visit(v);
        self.env_to_dim.visit(v);
        for l in &self.env_layers {
            l.visit(v);
        }
    }

    /// Local transformer ("road env encoder").
    /// idx: [B, N], pos: [B, N, 2] (normalised), mask: [B, W, 1, 3w] -> (embeddings, tokens) [B, N, D]
    pub fn encode_env(
        &self,
        idx: Tensor<2, Int>,
        pos: Tensor<3>,
        mask: &LocalMask<4>,
    ) -> (Tensor<3>, Tensor<3>) {
        self.encode_env_with(idx, pos, mask, Dropout::default())
    }

    pub(crate) fn encode_env_with(
        &self,
        idx: Tensor<2, Int>,
        pos: Tensor<3>,
        mask: &LocalMask<4>,
        drop: Dropout,
    ) -> (Tensor<3>, Tensor<3>) {
        let x0 = self.embed_tokens(idx, pos);
        let mut x = x0.clone();
        for l in &self.env_layers {
            x = l.forward(x, mask, drop);
        }
        (x0, x)
    }

    /// Input embeddings of the environment tokens (the 6 -> D linear of type embedding and
    /// position). idx: [B, N], pos: [B, N, 2] -> [B, N, D]
    pub(crate) fn embed_tokens(&self, idx: Tensor<2, Int>, pos: Tensor<3>) -> Tensor<3> {
        // padding_idx = last row: used in the forward, never receives a gradient.
        let w = self.env_embedding.table();
        let [rows, cols] = w.dims();
        let table = Tensor::cat(
            vec![
                w.clone().slice([0..rows - 1, 0..cols]),
                w.slice([rows - 1..rows, 0..cols]).detach(),
            ],
            0,
        );
        let e = burn::tensor::module::embedding(table, idx);
        self.env_to_dim.forward(Tensor::cat(vec![e, pos], 2))
    }

    /// Parallel (RED) decoder. local: [B, N, D], key bias [B, 1, 1, N] -> RED tokens [B, R, D]
    pub fn red_decode(&self, local: Tensor<3>, red_bias: Tensor<4>) -> Tensor<3> {
        self.red_decode_with(local, red_bias, Dropout::default())
    }

    pub(crate) fn red_decode_with(
        &self,
        local: Tensor<3>,
        red_bias: Tensor<4>,
        drop: Dropout,
    ) -> Tensor<3> {
        let b = local.dims()[0];
        let legacy = self.config.legacy_inverted_red_mask;
        let q = Tensor::cat(vec![self.red_semantic.table(), self.red_pos.table()], 1);
        let [r, d] = q.dims();
        let mut t = q.unsqueeze_dim::<3>(0).expand([b, r, d]);
        for l in &self.decoder_layers {
            t = l.self_attn.forward_self(t, drop);
            // the legacy inverted mask keeps PyTorch 1.13's NaN for samples without padding
            t = l
                .cross_attn
                .forward_with(t, local.clone(), Some(red_bias.clone()), legacy, drop);
            t = l.feed_forward.forward(t, drop);
        }
        self.decoder_linear.forward(t)
    }

    /// Trajectory encoder. -> [B, T, D]
    pub fn encode_traj(&self, idx: Tensor<2, Int>, pos: Tensor<3>, time: Tensor<3>) -> Tensor<3> {
        self.encode_traj_with(idx, pos, time, Dropout::default())
    }

    pub(crate) fn encode_traj_with(
        &self,
        idx: Tensor<2, Int>,
        pos: Tensor<3>,
        time: Tensor<3>,
        drop: Dropout,
    ) -> Tensor<3> {
        let e = self.traj_embedding.forward(idx);
        let mut x = self.traj_to_dim.forward(Tensor::cat(vec![e, pos, time], 2));
        for l in &self.traj_layers {
            x = l.forward_self(x, drop);
        }
        self.traj_linear.forward(x)
    }

    /// Full fine-tuning forward (inference mode: no dropout).
    ///
    /// Outside autodiff the batch is split into row chunks that run in parallel on the rayon
    /// pool (every sample is independent), which keeps both the elementwise ops (single-threaded
    /// in burn's CPU backend) and the per-op buffers small; the result is the same as one pass.
    pub fn forward(&self, batch: &ABatch) -> AOutput {
        let b = batch.batch;
        let drop = Dropout::default();
        if !crate::parallel::splittable(&batch.env_pos) || b <= 1 {
            return self.forward_rows(batch, drop);
        }
        let parts =
            crate::parallel::map_row_chunks(b, |s, e| self.forward_rows(&batch.rows(s, e), drop));
        AOutput::cat(parts)
    }

    /// Training forward: as [`Self::forward`] with the reference's dropout
    /// ([`ModelAConfig::dropout`]) after every attention / feed-forward sublayer and in the
    /// CrossTransformer (attention weights and output projection). Random masks come from
    /// burn's seeded generator ([`burn::tensor::Device::seed`]). With `dropout = 0` it equals
    /// [`Self::forward`]. Runs as one pass (no row-chunk parallelism), on any device.
    pub fn forward_train(&self, batch: &ABatch) -> AOutput {
        self.forward_rows(batch, Dropout::new(self.config.dropout))
    }

    /// One pass over all rows of `batch`.
    fn forward_rows(&self, batch: &ABatch, drop: Dropout) -> AOutput {
        let c = &self.config;
        let (token_embeddings, local) = self.encode_env_with(
            batch.env_idx.clone(),
            batch.env_pos.clone(),
            &batch.local_mask,
            drop,
        );
        let red = self.red_decode_with(local.clone(), batch.red_bias.clone(), drop);
        let traj = self.encode_traj_with(
            batch.ego_idx.clone(),
            batch.ego_pos.clone(),
            batch.ego_time.clone(),
            drop,
        );
        let mut fused = traj.clone();
        for l in &self.fusion_layers {
            fused = l.forward(fused, local.clone(), drop);
        }
        let b = batch.batch;
        let d = c.dim;
        let tok = self.fusion_tokens.table();
        let tok0 = tok
            .clone()
            .slice([0..1, 0..d])
            .unsqueeze_dim::<3>(0)
            .expand([b, 1, d]);
        let tok1 = tok
            .slice([1..2, 0..d])
            .unsqueeze_dim::<3>(0)
            .expand([b, 1, d]);
        let small = Tensor::cat(vec![tok0, fused.clone()], 1);
        let large = Tensor::cat(vec![tok1, red.clone()], 1);
        let (small, large) = self.cross.forward(small, large, drop);
        let large_cls = large.slice([0..b, 0..1, 0..d]);
        let pooled = Tensor::cat(vec![small.clone(), large_cls.clone()], 1)
            .mean_dim(1)
            .reshape([b, d]);
        let head_out = self.head.forward(self.head_norm.forward(pooled.clone()));
        let k = c.proposals;
        let p = c.n_points();
        let width = k + k * p * 2;
        let conf_logits = head_out.clone().slice([0..b, 0..k]);
        let traj_out = head_out
            .clone()
            .slice([0..b, k..width])
            .reshape([b, k, p, 2]);
        AOutput {
            conf_logits,
            traj: traj_out,
            inter: AIntermediates {
                token_embeddings,
                local_tokens: local,
                red_tokens: red,
                traj_tokens: traj,
                fused_traj_tokens: fused,
                cross_fusion_small: small,
                cross_fusion_large_cls: large_cls.reshape([b, d]),
                pooled,
                head_out,
            },
        }
    }

    /// RED tokens of the pre-training view B (or view A when `view_b` is false). -> [B, R, D]
    pub fn red_tokens_of_view(&self, batch: &ABatch, view_b: bool) -> Result<Tensor<3>> {
        let (idx, pos) = if view_b {
            match (&batch.env_idx_b, &batch.env_pos_b) {
                (Some(i), Some(p)) => (i.clone(), p.clone()),
                _ => {
                    return Err(ModelError::Input {
                        name: "env_idxs_src_tokens_b".into(),
                        message: "view B is required for pre-training".into(),
                    });
                }
            }
        } else {
            (batch.env_idx.clone(), batch.env_pos.clone())
        };
        let (_, local) = self.encode_env(idx, pos, &batch.local_mask);
        Ok(self.red_decode(local, batch.red_bias.clone()))
    }

    /// Projector input `y` of one view. red: [B, R, D] -> mean-var [B, 2R] or learned [B, 16R]
    pub fn reduction_features(&self, red: Tensor<3>, kind: Projector) -> Result<Tensor<2>> {
        let [b, r, _] = red.dims();
        match kind {
            Projector::MeanVar => {
                let mean = red.clone().mean_dim(2).reshape([b, r]);
                let var = red.var(2).reshape([b, r]);
                Ok(Tensor::cat(vec![mean, var], 1))
            }
            Projector::Learned => {
                let f = self.pretrain.learn_reduction_feats.forward(red);
                let w = f.dims()[2];
                Ok(f.reshape([b, r * w]))
            }
            Projector::TrajEnv => Ok(token_mean_var(red)),
            Projector::None | Projector::RedMae => {
                Err(ModelError::Config("no projector configured".into()))
            }
        }
    }
}

/// Concatenated mean and unbiased variance over the token axis.
/// x: [B, T, D] -> [B, 2D]
pub(crate) fn token_mean_var(x: Tensor<3>) -> Tensor<2> {
    let [b, _, d] = x.dims();
    let mean = x.clone().mean_dim(1).reshape([b, d]);
    let var = x.var(1).reshape([b, d]);
    Tensor::cat(vec![mean, var], 1)
}
