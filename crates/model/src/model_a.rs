//! Variant A: `RedMotionCrossFusion` (KIT-MRT/red-motion, mlp-dec head, RBT pre-training heads).

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};

use crate::config::{ModelAConfig, Projector};
use crate::error::{ModelError, Result};
use crate::heads::{PretrainHeads, ProjectorHead, token_mean_var};
use crate::inputs::ATensors;
use crate::masks::LocalMask;
use crate::nn::{
    CrossTransformer, Dropout, Embedding, LayerNorm, Linear, LocalLayer, PostNormAttn, PostNormFfn,
    PostNormLayer,
};
use crate::weights::{Named, ParamVisitor, join};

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
                    .then(|| crate::heads::MaeDecoder::new(c, device)),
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
    pub fn forward(&self, batch: &ATensors) -> AOutput {
        let b = batch.batch;
        let drop = Dropout::default();
        if !crate::parallel::splittable(&batch.env_pos) {
            return self.forward_rows(batch, drop);
        }
        if b <= 1 {
            return crate::parallel::on_pool(|| self.forward_rows(batch, drop));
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
    pub fn forward_train(&self, batch: &ATensors) -> AOutput {
        self.forward_rows(batch, Dropout::new(self.config.dropout))
    }

    /// One pass over all rows of `batch`.
    fn forward_rows(&self, batch: &ATensors, drop: Dropout) -> AOutput {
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
    pub fn red_tokens_of_view(&self, batch: &ATensors, view_b: bool) -> Result<Tensor<3>> {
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
