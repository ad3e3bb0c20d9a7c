//! The RedMotion baseline (`TransformerMotionPredictor`, KIT-MRT/red-motion; spec 2A "Baseline"):
//! d = 192, no RED decoder. Local road-environment transformer → trajectory encoder (width 128,
//! output 192) → local fusion (trajectory tokens attend to the local tokens) → mean over the 11
//! fused trajectory tokens → LayerNorm + Linear head. It is the model of the paper's
//! pre-training comparison (PreTraM, Traj-MAE, GraphDINO; [`crate::pretrain_baselines`]).
//!
//! Reference parameter count (K = 6): 10,067,850 for H = 80, 9,998,370 for H = 50:
//! road env encoder 5,405,036 (embedding 44, 6→192 linear 1,344, 6 × 900,608), trajectory
//! encoder 1,215,448, fusion block 6 × 543,424 = 3,260,544, head 384 + 192·(K + 2·K·P) + K + 2·K·P.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Device, Int, Tensor};

pub use crate::config::{BaselineConfig, BaselinePretrain};
use crate::error::{ModelError, Result};
use crate::heads::ProjectorHead;
use crate::inputs::ATensors;
use crate::inputs::ModelAInputs;
use crate::masks::LocalMask;
use crate::nn::{Dropout, Embedding, LayerNorm, Linear, LocalLayer, PostNormLayer, from_host};
use crate::weights::{Named, ParamVisitor, join};

/// A stack of post-norm block-local layers (reference `LocalTransformerEncoder`, keys
/// `layers.i`): per layer x = LN(x + Drop(LocalAttn(x))), x = LN(x + Drop(FFN(x))).
/// x: [B, N, D], mask: [B, W, 1, 3w] -> [B, N, D]
pub(crate) fn run_layers(
    layers: &[LocalLayer],
    mut x: Tensor<3>,
    mask: &LocalMask<4>,
    drop: Dropout,
) -> Tensor<3> {
    for l in layers {
        x = l.forward(x, mask, drop);
    }
    x
}

/// Visit a layer stack under `prefix.layers.i`.
pub(crate) fn visit_layers<V: ParamVisitor>(layers: &mut [LocalLayer], prefix: &str, v: &mut V) {
    for (i, l) in layers.iter_mut().enumerate() {
        l.visit_named(&join(prefix, &format!("layers.{i}")), v);
    }
}

/// The road-environment encoder (`LocalRoadEnvEncoder`): Embedding(11, 4, pad 10) ⊕ pos →
/// Linear(6 → D) → block-local layers. Also the GraphDINO teacher's architecture.
#[derive(Module, Debug)]
pub(crate) struct EnvEncoder {
    embedding: Embedding,
    to_dim: Linear,
    pub(crate) layers: Vec<LocalLayer>,
}

impl EnvEncoder {
    fn new(c: &BaselineConfig, device: &Device) -> Self {
        // 11 token types, the last (10) is the pad type; nn.Embedding(padding_idx = -1) starts
        // with a zero pad row
        let (types, width) = (11, 4);
        let mut embedding = Embedding::new(types, width, device);
        let mut w = crate::to_vec(embedding.w.val());
        w[(types - 1) * width..].iter_mut().for_each(|x| *x = 0.0);
        embedding.w = Param::from_tensor(from_host(w, [types, width], device));
        Self {
            embedding,
            to_dim: Linear::new(6, c.dim, true, device),
            layers: (0..c.env_layers)
                .map(|_| LocalLayer::new(c.dim, c.window, c.env_ffn, device))
                .collect(),
        }
    }

    /// Input embeddings (the local transformer's input; the Traj-MAE target).
    /// idx: [B, N], pos: [B, N, 2] (normalised) -> [B, N, D]
    pub(crate) fn embed(&self, idx: Tensor<2, Int>, pos: Tensor<3>) -> Tensor<3> {
        // the pad row (index 10) takes part in the forward but never receives a gradient
        let w = self.embedding.table();
        let [rows, cols] = w.dims();
        let table = Tensor::cat(
            vec![
                w.clone().slice([0..rows - 1, 0..cols]),
                w.slice([rows - 1..rows, 0..cols]).detach(),
            ],
            0,
        );
        let e = burn::tensor::module::embedding(table, idx);
        self.to_dim.forward(Tensor::cat(vec![e, pos], 2))
    }

    /// Embed and encode. idx: [B, N], pos: [B, N, 2], mask: [B, W, 1, 3w] -> [B, N, D]
    pub(crate) fn forward(
        &self,
        idx: Tensor<2, Int>,
        pos: Tensor<3>,
        mask: &LocalMask<4>,
        drop: Dropout,
    ) -> Tensor<3> {
        run_layers(&self.layers, self.embed(idx, pos), mask, drop)
    }
}

impl Named for EnvEncoder {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.embedding
            .visit_named(&join(prefix, "encoder_semantic_embedding"), v);
        self.to_dim.visit_named(&join(prefix, "to_dim_model"), v);
        visit_layers(&mut self.layers, &join(prefix, "encoder"), v);
    }
}

/// Baseline forward outputs.
#[derive(Debug, Clone)]
pub struct BaselineOutput {
    /// [B, K] confidence logits.
    pub conf_logits: Tensor<2>,
    /// [B, K, P, 2] trajectories in the target frame (metres), P = H / r.
    pub traj: Tensor<4>,
}

/// The RedMotion baseline (`TransformerMotionPredictor`).
#[derive(Module, Debug)]
pub struct BaselineModel {
    pub(crate) road_env_encoder: EnvEncoder,
    traj_embedding: Embedding,
    traj_to_dim: Linear,
    traj_layers: Vec<PostNormLayer>,
    traj_linear: Linear,
    fusion_layers: Vec<PostNormLayer>,
    head_norm: LayerNorm,
    head: Linear,
    /// Heads of [`BaselineConfig::pretrain`] (no part in the motion forward).
    pub(crate) heads: BaselineHeads,
    #[module(skip)]
    pub(crate) config: BaselineConfig,
}

impl Named for BaselineModel {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        let p = |s: &str| join(prefix, s);
        self.road_env_encoder.visit_named(&p("road_env_encoder"), v);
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
            l.visit_named(&p(&format!("fusion_block.layers.{i}")), v);
        }
        self.head_norm.visit_named(&p("motion_head.0"), v);
        self.head.visit_named(&p("motion_head.1"), v);
        self.heads.visit_named(prefix, v);
    }
}

crate::weights::impl_weight_io!(BaselineModel, BaselineConfig);

impl BaselineModel {
    /// A randomly initialised model (seed the device first for determinism). The GraphDINO
    /// teacher starts as a copy of the encoder, as the reference's `copy_graph_dino_teacher`.
    pub fn new(config: &BaselineConfig, device: &Device) -> Result<Self> {
        config.validate()?;
        let c = config;
        let road_env_encoder = EnvEncoder::new(c, device);
        let heads = BaselineHeads::new(c, &road_env_encoder, device);
        Ok(Self {
            road_env_encoder,
            traj_embedding: Embedding::new(6, 4, device),
            traj_to_dim: Linear::new(7, c.traj_dim, true, device),
            traj_layers: (0..c.traj_layers)
                .map(|_| PostNormLayer::new(c.traj_dim, c.traj_heads, c.traj_ffn, device))
                .collect(),
            traj_linear: Linear::new(c.traj_dim, c.dim, true, device),
            fusion_layers: (0..c.fusion_layers)
                .map(|_| PostNormLayer::new(c.dim, c.fusion_heads, c.fusion_ffn, device))
                .collect(),
            head_norm: LayerNorm::new(c.dim, 1e-6, device),
            head: Linear::new(
                c.dim,
                c.proposals + c.proposals * 2 * c.n_points(),
                true,
                device,
            ),
            heads,
            config: config.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &BaselineConfig {
        &self.config
    }

    /// Parameters of the motion model alone (without the pre-training heads and the GraphDINO
    /// teacher): 10,067,850 for the paper configuration.
    pub fn num_params_core(&self) -> usize {
        self.num_params() - self.heads.num_params()
    }

    /// Device tensors from the model-A input arrays (the baseline reads the same inputs).
    pub fn to_batch(&self, inputs: &ModelAInputs, device: &Device) -> Result<ATensors> {
        inputs.to_batch(&self.config.batch_config(), device)
    }

    /// Local road-environment tokens of view A or B.
    /// -> [B, N, D]; error when view B is asked for but the batch has none.
    pub(crate) fn env_tokens(
        &self,
        batch: &ATensors,
        view_b: bool,
        drop: Dropout,
    ) -> Result<Tensor<3>> {
        let (idx, pos) = view(batch, view_b)?;
        Ok(self
            .road_env_encoder
            .forward(idx, pos, &batch.local_mask, drop))
    }

    /// Trajectory encoder. -> [B, T, D]
    pub(crate) fn traj_tokens(&self, batch: &ATensors, drop: Dropout) -> Tensor<3> {
        let e = self.traj_embedding.forward(batch.ego_idx.clone());
        let x = Tensor::cat(vec![e, batch.ego_pos.clone(), batch.ego_time.clone()], 2);
        let mut x = self.traj_to_dim.forward(x);
        for l in &self.traj_layers {
            x = l.forward_self(x, drop);
        }
        self.traj_linear.forward(x)
    }

    /// Inference forward (no dropout). Outside autodiff the rows run as parallel chunks (every
    /// sample is independent; same result as one pass).
    /// batch: B rows of N env tokens, T history steps -> conf [B, K], traj [B, K, P, 2]
    pub fn forward(&self, batch: &ATensors) -> BaselineOutput {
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
        BaselineOutput {
            conf_logits: Tensor::cat(parts.iter().map(|p| p.conf_logits.clone()).collect(), 0),
            traj: Tensor::cat(parts.into_iter().map(|p| p.traj).collect(), 0),
        }
    }

    /// Training forward: as [`Self::forward`] with the reference's residual dropout
    /// ([`BaselineConfig::dropout`]) after every attention and feed-forward sublayer; random
    /// masks come from burn's seeded generator. One pass, on any device.
    /// -> conf [B, K], traj [B, K, P, 2]
    pub fn forward_train(&self, batch: &ATensors) -> BaselineOutput {
        self.forward_rows(batch, Dropout::new(self.config.dropout))
    }

    fn forward_rows(&self, batch: &ATensors, drop: Dropout) -> BaselineOutput {
        let c = &self.config;
        let local = self.road_env_encoder.forward(
            batch.env_idx.clone(),
            batch.env_pos.clone(),
            &batch.local_mask,
            drop,
        );
        // the fusion attends to all N local tokens, padding included (no key mask, as the reference)
        let mut fused = self.traj_tokens(batch, drop);
        for l in &self.fusion_layers {
            fused = l.forward(fused, local.clone(), drop);
        }
        let b = batch.batch;
        let pooled = fused.mean_dim(1).reshape([b, c.dim]);
        let out = self.head.forward(self.head_norm.forward(pooled));
        let (k, p) = (c.proposals, c.n_points());
        BaselineOutput {
            conf_logits: out.clone().slice([0..b, 0..k]),
            traj: out.slice([0..b, k..k + k * p * 2]).reshape([b, k, p, 2]),
        }
    }
}

/// Token types and positions of view A or B. -> ([B, N], [B, N, 2])
pub(crate) fn view(batch: &ATensors, view_b: bool) -> Result<(Tensor<2, Int>, Tensor<3>)> {
    if !view_b {
        return Ok((batch.env_idx.clone(), batch.env_pos.clone()));
    }
    match (&batch.env_idx_b, &batch.env_pos_b) {
        (Some(i), Some(p)) => Ok((i.clone(), p.clone())),
        _ => Err(ModelError::Input {
            name: "env_pos_src_tokens_b".into(),
            message: "view B (env_idxs_src_tokens_b, env_pos_src_tokens_b) is required for this \
                      pre-training method"
                .into(),
        }),
    }
}

/// The pre-training heads of one method (empty for [`BaselinePretrain::None`]).
#[derive(Module, Debug)]
pub(crate) struct BaselineHeads {
    /// PreTraM `env_projector`.
    pub(crate) env_projector: Option<ProjectorHead>,
    /// PreTraM `traj_projector`.
    pub(crate) traj_projector: Option<ProjectorHead>,
    /// Traj-MAE `traj_mae_decoder.layers` (empty unless Traj-MAE).
    pub(crate) traj_mae_decoder: Vec<LocalLayer>,
    /// GraphDINO `graph_dino_env_teacher`: never receives gradients (outputs detached).
    pub(crate) teacher: Option<EnvEncoder>,
    /// GraphDINO `teacher_centers` [1, D] (empty unless GraphDINO).
    #[module(skip)]
    pub(crate) teacher_centers: Vec<f32>,
    /// GraphDINO `previous_centers` [1, D]: the teacher-logit mean of the last loss.
    #[module(skip)]
    pub(crate) previous_centers: Vec<f32>,
}

/// Gives every float parameter a fresh id and no gradient tracking (a detached deep copy).
struct FreshCopy;

impl ModuleMapper for FreshCopy {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        Param::from_tensor(p.val().detach()).set_require_grad(false)
    }
}

impl BaselineHeads {
    pub(crate) fn new(c: &BaselineConfig, encoder: &EnvEncoder, device: &Device) -> Self {
        let proj = || ProjectorHead::new(c.dim, c.projector_hidden, c.z_dim, device);
        let (pretram, mae, dino) = (
            c.pretrain == BaselinePretrain::PreTraM,
            c.pretrain == BaselinePretrain::TrajMae,
            c.pretrain == BaselinePretrain::GraphDino,
        );
        let centres = if dino { vec![0.0; c.dim] } else { Vec::new() };
        Self {
            env_projector: pretram.then(proj),
            traj_projector: pretram.then(proj),
            traj_mae_decoder: if mae {
                (0..c.mae_layers)
                    .map(|_| LocalLayer::new(c.dim, c.window, c.mae_ffn, device))
                    .collect()
            } else {
                Vec::new()
            },
            // separate parameter ids, so that an optimiser never mixes teacher and student
            teacher: dino.then(|| encoder.clone().map(&mut FreshCopy)),
            teacher_centers: centres.clone(),
            previous_centers: centres,
        }
    }
}

impl Named for BaselineHeads {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        if let Some(p) = &mut self.env_projector {
            p.visit_named(&join(prefix, "env_projector"), v);
        }
        if let Some(p) = &mut self.traj_projector {
            p.visit_named(&join(prefix, "traj_projector"), v);
        }
        visit_layers(
            &mut self.traj_mae_decoder,
            &join(prefix, "traj_mae_decoder"),
            v,
        );
        if let Some(t) = &mut self.teacher {
            t.visit_named(&join(prefix, "graph_dino_env_teacher"), v);
            let d = self.teacher_centers.len();
            let tc = join(prefix, "teacher_centers");
            v.buffer(&tc, &[1, d], &mut self.teacher_centers);
            let pc = join(prefix, "previous_centers");
            v.buffer(&pc, &[1, d], &mut self.previous_centers);
        }
    }
}
