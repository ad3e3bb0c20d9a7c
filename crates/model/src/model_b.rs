//! Variant B: future-motion `RedMotion` (tra-dec, HPTR pre-norm blocks and decoder).

use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor};

use crate::config::ModelBConfig;
use crate::error::Result;
use crate::inputs::BTensors;
use crate::nn::{
    CrossTransformer, Dropout, GegluFfn, HptrLayer, HptrMlp, LocalMha, from_host, normal,
};
use crate::weights::{Layout, Named, ParamVisitor, join};

/// One local encoder block: `x += LocalMHA(x); x += GEGLU(x)`.
#[derive(Module, Debug)]
pub(crate) struct LocalBlock {
    attn: LocalMha,
    ffn: GegluFfn,
}

impl Named for LocalBlock {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.attn.visit_named(&join(prefix, "0"), v);
        self.ffn.visit_named(&join(prefix, "1"), v);
    }
}

/// Model B, tra-dec `RedMotion`.
#[derive(Module, Debug)]
pub struct RedMotionB {
    fc_target: HptrMlp,
    fc_other: HptrMlp,
    fc_map: HptrMlp,
    fc_tl: HptrMlp,
    pe_target: Param<Tensor<3>>,
    pe_other: Param<Tensor<4>>,
    pe_map: Param<Tensor<4>>,
    pe_tl: Param<Tensor<4>>,
    trajectory_encoder: Vec<HptrLayer>,
    local_encoder: Vec<LocalBlock>,
    red_anchors: Param<Tensor<3>>,
    red_decoder: Vec<HptrLayer>,
    cross: CrossTransformer,
    local_global_token: Param<Tensor<1>>,
    global_local_token: Param<Tensor<1>>,
    latent_query: Param<Tensor<3>>,
    tf_latent_cross: HptrLayer,
    tf_latent_self: Vec<HptrLayer>,
    anchors: Param<Tensor<3>>,
    tf_anchor: Vec<HptrLayer>,
    mlp_pred: HptrMlp,
    mlp_conf: HptrMlp,
    #[module(skip)]
    config: ModelBConfig,
}

impl Named for RedMotionB {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        let e = join(prefix, "intra_class_encoder");
        let p = |s: &str| join(&e, s);
        self.fc_target.visit_named(&p("fc_target"), v);
        self.fc_other.visit_named(&p("fc_other"), v);
        self.fc_map.visit_named(&p("fc_map"), v);
        self.fc_tl.visit_named(&p("fc_tl"), v);
        v.param(&p("pe_target"), &mut self.pe_target, Layout::Plain);
        v.param(&p("pe_other"), &mut self.pe_other, Layout::Plain);
        v.param(&p("pe_map"), &mut self.pe_map, Layout::Plain);
        v.param(&p("pe_tl"), &mut self.pe_tl, Layout::Plain);
        for (i, l) in self.trajectory_encoder.iter_mut().enumerate() {
            l.visit_named(&p(&format!("trajectory_encoder.{i}.layers.0")), v);
        }
        for (i, b) in self.local_encoder.iter_mut().enumerate() {
            b.visit_named(&p(&format!("local_encoder.blocks.{i}")), v);
        }
        v.param(
            &p("red_decoder.learned_embs.anchors"),
            &mut self.red_anchors,
            Layout::Plain,
        );
        for (i, l) in self.red_decoder.iter_mut().enumerate() {
            l.visit_named(&p(&format!("red_decoder.decoder.layers.{i}")), v);
        }
        self.cross.visit_named(&p("cross_fusion_block"), v);
        v.param(
            &p("local_global_fusion_token"),
            &mut self.local_global_token,
            Layout::Plain,
        );
        v.param(
            &p("global_local_fusion_token"),
            &mut self.global_local_token,
            Layout::Plain,
        );
        let dd = join(prefix, "decoder._decoders.0");
        let q = |s: &str| join(&dd, s);
        v.param(
            &q("latent_query.anchors"),
            &mut self.latent_query,
            Layout::Plain,
        );
        self.tf_latent_cross
            .visit_named(&q("tf_latent_cross.layers.0"), v);
        for (i, l) in self.tf_latent_self.iter_mut().enumerate() {
            l.visit_named(&q(&format!("tf_latent_self.layers.{i}")), v);
        }
        v.param(&q("anchors.anchors"), &mut self.anchors, Layout::Plain);
        for (i, l) in self.tf_anchor.iter_mut().enumerate() {
            l.visit_named(&q(&format!("tf_anchor.layers.{i}")), v);
        }
        self.mlp_pred
            .visit_named(&q("mlp_head.mlp_pred._decoders.0"), v);
        self.mlp_conf
            .visit_named(&q("mlp_head.mlp_conf._decoders.0"), v);
    }
}

crate::weights::impl_weight_io!(RedMotionB, ModelBConfig);

/// Model B outputs.
#[derive(Debug, Clone)]
pub struct BOutput {
    /// [S, 8] host copy of `valid`.
    pub valid: Vec<bool>,
    /// [1, S, 8, K] confidence logits (0 for invalid targets).
    pub conf_logits: Tensor<4>,
    /// [1, S, 8, K, H, 5] (mu_x, mu_y, a, b, c).
    pub pred: Tensor<6>,
    /// Intermediates, fixture names without `inter.`; rows are `scene * 8 + target`.
    pub inter: BIntermediates,
}

/// Model B intermediates.
#[derive(Debug, Clone)]
pub struct BIntermediates {
    /// [nb, T, D] fc_target output (before + pe_target).
    pub fc_target: Tensor<3>,
    /// [nb, O, D] fc_other output (before + pe_other).
    pub fc_other: Tensor<3>,
    /// [nb, M, P, D] fc_map output (before + pe_map).
    pub fc_map: Tensor<4>,
    /// [nb, T, L, D] fc_tl output (before + pe_tl).
    pub fc_tl: Tensor<4>,
    /// [nb, T, D] trajectory encoder output.
    pub traj_tokens: Tensor<3>,
    /// [nb, M·P + O, D] local encoder output.
    pub local_tokens: Tensor<3>,
    /// [nb, R, D] RED tokens.
    pub red_tokens: Tensor<3>,
    /// [nb, 1+T, D] CrossTransformer small branch.
    pub cross_fusion_small: Tensor<3>,
    /// [nb, D] updated global-local token.
    pub cross_fusion_large_cls: Tensor<2>,
    /// [nb, C, D] decoder context.
    pub context_tokens: Tensor<3>,
    /// [nb, Q, D] latents after the cross block.
    pub latents_after_cross: Tensor<3>,
    /// [nb, Q, D] latents after the self-attention blocks.
    pub latents: Tensor<3>,
    /// [nb, K, D] anchor decoder output.
    pub anchor_tokens: Tensor<3>,
}

impl BOutput {
    /// Concatenate the outputs of consecutive row chunks and give them the shape of `x`.
    fn cat(parts: Vec<BOutput>, x: &BTensors) -> BOutput {
        macro_rules! cat {
            ($($f:ident).+) => {
                Tensor::cat(parts.iter().map(|p| p.$($f).+.clone()).collect(), 0)
            };
        }
        let flat4 = |p: &BOutput| {
            let [_, s, t, k] = p.conf_logits.dims();
            p.conf_logits.clone().reshape([s * t, k])
        };
        let flat6 = |p: &BOutput| {
            let [_, s, t, k, h, f] = p.pred.dims();
            p.pred.clone().reshape([s * t, k, h, f])
        };
        let conf: Tensor<2> = Tensor::cat(parts.iter().map(flat4).collect(), 0);
        let pred: Tensor<4> = Tensor::cat(parts.iter().map(flat6).collect(), 0);
        let [_, k] = conf.dims();
        let [_, _, h, f] = pred.dims();
        BOutput {
            valid: x.valid.clone(),
            conf_logits: conf.reshape([1, x.scenes, x.n_target, k]),
            pred: pred.reshape([1, x.scenes, x.n_target, k, h, f]),
            inter: BIntermediates {
                fc_target: cat!(inter.fc_target),
                fc_other: cat!(inter.fc_other),
                fc_map: cat!(inter.fc_map),
                fc_tl: cat!(inter.fc_tl),
                traj_tokens: cat!(inter.traj_tokens),
                local_tokens: cat!(inter.local_tokens),
                red_tokens: cat!(inter.red_tokens),
                cross_fusion_small: cat!(inter.cross_fusion_small),
                cross_fusion_large_cls: cat!(inter.cross_fusion_large_cls),
                context_tokens: cat!(inter.context_tokens),
                latents_after_cross: cat!(inter.latents_after_cross),
                latents: cat!(inter.latents),
                anchor_tokens: cat!(inter.anchor_tokens),
            },
        }
    }
}

/// Dropout of one model-B forward (all zero in inference).
#[derive(Clone, Copy, Debug, Default)]
struct BDropout {
    /// HPTR blocks and CrossTransformer.
    tf: Dropout,
    /// After the GEGLU gating.
    geglu: Dropout,
}

/// Linear-interpolation upsampling matrix (PyTorch `interpolate(mode="linear",
/// align_corners=False)`), [n_in, n_out].
fn upsample_matrix(n_in: usize, r: usize) -> Vec<f32> {
    let n_out = n_in * r;
    let mut mtx = vec![0.0f32; n_in * n_out];
    for i in 0..n_out {
        let src = ((i as f32 + 0.5) / r as f32 - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(n_in - 1);
        let i1 = (i0 + 1).min(n_in - 1);
        let lam = src - i0 as f32;
        mtx[i0 * n_out + i] += 1.0 - lam;
        mtx[i1 * n_out + i] += lam;
    }
    mtx
}

impl RedMotionB {
    /// A randomly initialised model.
    pub fn new(c: &ModelBConfig, device: &Device) -> Result<Self> {
        c.validate()?;
        let d = c.hidden;
        let mlp = |i: usize| HptrMlp::new(&[i, d, d, d], true, device);
        let layer = |self_attn: bool| HptrLayer::new(d, c.tf_heads, 4 * d, self_attn, device);
        let xavier = |n_types: usize, n: usize| {
            let std = (2.0 / ((n * d + n_types * d) as f64)).sqrt() * 5.0;
            normal([n_types, n, d], std, device)
        };
        Ok(Self {
            fc_target: mlp(c.agent_attr),
            fc_other: mlp(c.agent_attr),
            fc_map: mlp(c.map_attr),
            fc_tl: mlp(c.tl_attr),
            pe_target: Param::from_tensor(Tensor::zeros([1, c.history, d], device)),
            pe_other: Param::from_tensor(Tensor::zeros([1, 1, c.history, d], device)),
            pe_map: Param::from_tensor(Tensor::zeros([1, 1, c.pl_nodes, d], device)),
            pe_tl: Param::from_tensor(Tensor::zeros([1, c.history, 1, d], device)),
            trajectory_encoder: (0..c.traj_blocks).map(|_| layer(false)).collect(),
            local_encoder: (0..c.local_blocks)
                .map(|_| LocalBlock {
                    attn: LocalMha::new(d, c.local_heads, c.local_window, device),
                    ffn: GegluFfn::new(d, c.geglu_inner, device),
                })
                .collect(),
            red_anchors: xavier(1, c.red_tokens),
            red_decoder: (0..c.red_layers).map(|_| layer(true)).collect(),
            cross: CrossTransformer::new(d, c.cross_depth, c.cross_heads, false, device),
            local_global_token: normal([d], 1.0, device),
            global_local_token: normal([d], 1.0, device),
            latent_query: xavier(1, c.latents),
            tf_latent_cross: layer(false),
            tf_latent_self: (0..c.latent_self_layers).map(|_| layer(false)).collect(),
            anchors: xavier(3, c.proposals),
            tf_anchor: (0..c.anchor_layers).map(|_| layer(true)).collect(),
            mlp_pred: HptrMlp::new(&[d, 2 * d, 2 * d, c.n_pred_steps() * 5], false, device),
            mlp_conf: HptrMlp::new(&[d, 2 * d, 2 * d, 1], false, device),
            config: c.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelBConfig {
        &self.config
    }

    /// Full forward (inference mode: no dropout).
    ///
    /// Outside autodiff the target rows are split into chunks that run in parallel on the rayon
    /// pool (every target row is independent); the result is the same as one pass.
    pub fn forward(&self, x: &BTensors) -> BOutput {
        let nb = x.scenes * x.n_target;
        let drop = BDropout::default();
        if !crate::parallel::splittable(&x.target_attr) {
            return self.forward_rows(x, drop);
        }
        if nb <= 1 {
            return crate::parallel::on_pool(|| self.forward_rows(x, drop));
        }
        let parts =
            crate::parallel::map_row_chunks(nb, |s, e| self.forward_rows(&x.rows(s, e), drop));
        BOutput::cat(parts, x)
    }

    /// Training forward: as [`Self::forward`] with the reference's dropout —
    /// [`ModelBConfig::dropout`] in every HPTR block (attention weights, attention outputs, both
    /// FFN stages) and the CrossTransformer, [`ModelBConfig::geglu_dropout`] after the GEGLU
    /// gating (LocalMHA has none, as in the reference). Random masks come from burn's seeded
    /// generator ([`burn::tensor::Device::seed`]). With both rates 0 it equals [`Self::forward`].
    /// Runs as one pass (no row-chunk parallelism), on any device.
    pub fn forward_train(&self, x: &BTensors) -> BOutput {
        let drop = BDropout {
            tf: Dropout::new(self.config.dropout),
            geglu: Dropout::new(self.config.geglu_dropout),
        };
        self.forward_rows(x, drop)
    }

    /// One pass over all rows of `x`.
    fn forward_rows(&self, x: &BTensors, drop: BDropout) -> BOutput {
        let c = &self.config;
        let d = c.hidden;
        let nb = x.scenes * x.n_target;
        let (t, m, p, l) = (c.history, x.n_map, c.pl_nodes, x.n_tl);

        let fc_tl = self
            .fc_tl
            .forward(x.tl_attr.clone(), Some(x.tl_keep.clone()));
        let tl_emb = (fc_tl.clone() + self.pe_tl.val()).reshape([nb, t * l, d]);
        let fc_map = self
            .fc_map
            .forward(x.map_attr.clone(), Some(x.map_keep.clone()));
        let map_emb = (fc_map.clone() + self.pe_map.val()).reshape([nb, m * p, d]);
        let fc_other = self
            .fc_other
            .forward(x.other_attr.clone(), Some(x.other_keep.clone()));
        let pe_other = self
            .pe_other
            .val()
            .slice([0..1, 0..1, t - 1..t, 0..d])
            .reshape([1, 1, d]);
        let other_emb = fc_other.clone() + pe_other;
        let fc_target = self
            .fc_target
            .forward(x.target_attr.clone(), Some(x.target_keep.clone()));
        let mut target = fc_target.clone() + self.pe_target.val();

        for blk in &self.trajectory_encoder {
            target = blk.forward(
                target.clone(),
                target,
                Some(&x.target_mask),
                Some(&x.target_keep),
                drop.tf,
            );
        }

        let mut local = Tensor::cat(vec![map_emb, other_emb], 1);
        for blk in &self.local_encoder {
            local = local.clone() + blk.attn.forward(local.clone(), &x.local_attn_mask);
            local = local.clone() + blk.ffn.forward(local, drop.geglu);
        }

        let r = c.red_tokens;
        let mut red = self.red_anchors.val().expand([nb, r, d]) * x.valid_f.clone();
        for layer in &self.red_decoder {
            red = layer.forward(red, local.clone(), Some(&x.local_mask), None, drop.tf);
        }

        let lg = self
            .local_global_token
            .val()
            .reshape([1, 1, d])
            .expand([nb, 1, d]);
        let gl = self
            .global_local_token
            .val()
            .reshape([1, 1, d])
            .expand([nb, 1, d]);
        let small = Tensor::cat(vec![lg, target.clone()], 1);
        let large = Tensor::cat(vec![gl, red.clone()], 1);
        let (small, large) = self.cross.forward(small, large, drop.tf);
        let large_cls = large.slice([0..nb, 0..1, 0..d]);

        let context = Tensor::cat(
            vec![
                small.clone(),
                large_cls.clone(),
                tl_emb,
                local.clone(),
                red.clone(),
            ],
            1,
        );

        let q = c.latents;
        let lq = self.latent_query.val().expand([nb, q, d]) * x.valid_f.clone();
        let lat_cross =
            self.tf_latent_cross
                .forward(lq, context.clone(), Some(&x.ctx_mask), None, drop.tf);
        let mut lat = lat_cross.clone();
        for layer in &self.tf_latent_self {
            lat = layer.forward(lat, lat_cross.clone(), None, None, drop.tf);
        }

        let k = c.proposals;
        let anchors = self.anchors.val().reshape([3, k * d]);
        let mut a = x.type_f.clone().matmul(anchors).reshape([nb, k, d]) * x.valid_f.clone();
        for layer in &self.tf_anchor {
            a = layer.forward(a, lat.clone(), Some(&x.latent_mask), None, drop.tf);
        }

        let n_pred = c.n_pred_steps();
        let keep = x.valid_f.clone();
        let pred = self
            .mlp_pred
            .forward(a.clone(), Some(keep.clone()))
            .reshape([nb, k, n_pred, 5]);
        let pred = if c.subsampling > 1 {
            let device = pred.device();
            let up = from_host(
                upsample_matrix(n_pred, c.subsampling),
                [n_pred, c.horizon],
                &device,
            );
            let pt = pred
                .swap_dims(2, 3)
                .reshape([nb * k * 5, n_pred])
                .matmul(up);
            pt.reshape([nb, k, 5, c.horizon]).swap_dims(2, 3)
        } else {
            pred
        };
        let conf = self
            .mlp_conf
            .forward(a.clone(), Some(keep))
            .reshape([1, x.scenes, x.n_target, k]);
        let pred = pred.reshape([1, x.scenes, x.n_target, k, c.horizon, 5]);
        BOutput {
            valid: x.valid.clone(),
            conf_logits: conf,
            pred,
            inter: BIntermediates {
                fc_target,
                fc_other,
                fc_map,
                fc_tl,
                traj_tokens: target,
                local_tokens: local,
                red_tokens: red,
                cross_fusion_small: small,
                cross_fusion_large_cls: large_cls.reshape([nb, d]),
                context_tokens: context,
                latents_after_cross: lat_cross,
                latents: lat,
                anchor_tokens: a,
            },
        }
    }
}
