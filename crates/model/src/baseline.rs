//! The RedMotion baseline (`TransformerMotionPredictor`, KIT-MRT/red-motion; spec 2A "Baseline"):
//! d = 192, no RED decoder. Local road-environment transformer → trajectory encoder (width 128,
//! output 192) → local fusion (trajectory tokens attend to the local tokens) → mean over the 11
//! fused trajectory tokens → LayerNorm + Linear head. It is the model of the paper's
//! pre-training comparison (PreTraM, Traj-MAE, GraphDINO; [`crate::pretrain_baselines`]).
//!
//! Reference parameter count (K = 6): 10,067,850 for H = 80, 9,998,370 for H = 50:
//! road env encoder 5,405,036 (embedding 44, 6→192 linear 1,344, 6 × 900,608), trajectory
//! encoder 1,215,448, fusion block 6 × 543,424 = 3,260,544, head 384 + 192·(K + 2·K·P) + K + 2·K·P.

use burn::module::{Module, Param};
use burn::tensor::{Device, Int, Tensor};
use serde::{Deserialize, Serialize};

use crate::config::ModelAConfig;
use crate::error::{ModelError, Result};
use crate::inputs::ModelAInputs;
use crate::masks::LocalMask;
use crate::model_a::{ABatch, LocalLayer};
use crate::nn::{Dropout, Embedding, LayerNorm, Linear, PostNormLayer, from_host};
use crate::pretrain_baselines::BaselineHeads;
use crate::weights::{Named, ParamVisitor, join};

/// Which comparison pre-training method the baseline carries heads for (spec section 3,
/// "Paper-table baselines"; reference `mode = "pre-training-…"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BaselinePretrain {
    /// No pre-training heads (fine-tuning / from scratch).
    #[default]
    None,
    /// PreTraM: trajectory-map (TMCL) + map-map (MCL) InfoNCE with two BatchNorm projectors.
    #[serde(rename = "pretram")]
    PreTraM,
    /// Traj-MAE: semantic masking of the env tokens, block-local decoder, MSE on embeddings.
    TrajMae,
    /// GraphDINO: EMA teacher encoder, centred sharpened teacher targets, cross-view loss.
    GraphDino,
}

impl BaselinePretrain {
    /// The paper's name of the method.
    pub fn method_name(self) -> &'static str {
        match self {
            BaselinePretrain::None => "none",
            BaselinePretrain::PreTraM => "PreTraM",
            BaselinePretrain::TrajMae => "Traj-MAE",
            BaselinePretrain::GraphDino => "GraphDINO",
        }
    }
}

/// Baseline hyper-parameters (reference `TransformerMotionPredictor` defaults in the presets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineConfig {
    /// Local-token width d (192).
    pub dim: usize,
    /// Block-local attention window (16).
    pub window: usize,
    /// Local transformer layers (6).
    pub env_layers: usize,
    /// Local transformer FFN width (2048).
    pub env_ffn: usize,
    /// Trajectory encoder width (128; its output linear maps to `dim`).
    pub traj_dim: usize,
    /// Trajectory encoder layers (6).
    pub traj_layers: usize,
    /// Trajectory encoder heads (8).
    pub traj_heads: usize,
    /// Trajectory encoder FFN width (512).
    pub traj_ffn: usize,
    /// History steps T (11).
    pub history: usize,
    /// Local fusion layers (6).
    pub fusion_layers: usize,
    /// Local fusion heads (8).
    pub fusion_heads: usize,
    /// Local fusion FFN width (1024).
    pub fusion_ffn: usize,
    /// Trajectory proposals K (6).
    pub proposals: usize,
    /// Prediction horizon H in 10 Hz steps (80).
    pub horizon: usize,
    /// Subsampling r: H/r points at steps r-1, 2r-1, ... (1).
    pub subsampling: usize,
    /// Position normalisation (50 m).
    pub max_dist: f32,
    /// Residual dropout of the training forwards (0.1); inference never drops.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Pre-training heads carried by the model.
    #[serde(default)]
    pub pretrain: BaselinePretrain,
    /// PreTraM projector hidden width (1024).
    #[serde(default = "default_projector_hidden")]
    pub projector_hidden: usize,
    /// PreTraM projector output width (512).
    #[serde(default = "default_z_dim")]
    pub z_dim: usize,
    /// PreTraM InfoNCE temperature of both TMCL and MCL (0.07).
    #[serde(default = "default_pretram_temperature")]
    pub pretram_temperature: f32,
    /// Traj-MAE masked fraction of the token positions (0.6).
    #[serde(default = "default_mae_mask_ratio")]
    pub mae_mask_ratio: f64,
    /// Traj-MAE decoder layers (3).
    #[serde(default = "default_mae_layers")]
    pub mae_layers: usize,
    /// Traj-MAE decoder FFN width (reference: 4·dim = 768).
    #[serde(default = "default_mae_ffn")]
    pub mae_ffn: usize,
    /// GraphDINO teacher EMA momentum (0.999).
    #[serde(default = "default_dino_momentum")]
    pub dino_momentum: f64,
    /// GraphDINO centre EMA momentum (0.9).
    #[serde(default = "default_dino_center_momentum")]
    pub dino_center_momentum: f64,
    /// GraphDINO teacher temperature (0.06).
    #[serde(default = "default_dino_teacher_temp")]
    pub dino_teacher_temp: f32,
    /// GraphDINO student temperature (0.9).
    #[serde(default = "default_dino_student_temp")]
    pub dino_student_temp: f32,
}

fn default_dropout() -> f64 {
    0.1
}
fn default_projector_hidden() -> usize {
    1024
}
fn default_z_dim() -> usize {
    512
}
fn default_pretram_temperature() -> f32 {
    0.07
}
fn default_mae_mask_ratio() -> f64 {
    0.6
}
fn default_mae_layers() -> usize {
    3
}
fn default_mae_ffn() -> usize {
    768
}
fn default_dino_momentum() -> f64 {
    0.999
}
fn default_dino_center_momentum() -> f64 {
    0.9
}
fn default_dino_teacher_temp() -> f32 {
    0.06
}
fn default_dino_student_temp() -> f32 {
    0.9
}

impl BaselineConfig {
    /// The future steps the head predicts (every `subsampling`-th).
    pub fn predicted_steps(&self) -> Vec<usize> {
        crate::config::every_rth_step(self.subsampling, self.horizon)
    }

    /// The paper's baseline (d 192, K 6, H 80, no subsampling, window 16), no pre-training heads.
    pub fn paper_baseline() -> Self {
        Self {
            dim: 192,
            window: 16,
            env_layers: 6,
            env_ffn: 2048,
            traj_dim: 128,
            traj_layers: 6,
            traj_heads: 8,
            traj_ffn: 512,
            history: 11,
            fusion_layers: 6,
            fusion_heads: 8,
            fusion_ffn: 1024,
            proposals: 6,
            horizon: 80,
            subsampling: 1,
            max_dist: 50.0,
            dropout: default_dropout(),
            pretrain: BaselinePretrain::None,
            projector_hidden: default_projector_hidden(),
            z_dim: default_z_dim(),
            pretram_temperature: default_pretram_temperature(),
            mae_mask_ratio: default_mae_mask_ratio(),
            mae_layers: default_mae_layers(),
            mae_ffn: default_mae_ffn(),
            dino_momentum: default_dino_momentum(),
            dino_center_momentum: default_dino_center_momentum(),
            dino_teacher_temp: default_dino_teacher_temp(),
            dino_student_temp: default_dino_student_temp(),
        }
    }

    /// A tiny configuration for tests and demos (same structure, small widths).
    pub fn small_baseline() -> Self {
        Self {
            dim: 24,
            window: 4,
            env_layers: 1,
            env_ffn: 48,
            traj_dim: 16,
            traj_layers: 1,
            traj_heads: 2,
            traj_ffn: 32,
            fusion_layers: 1,
            fusion_heads: 2,
            fusion_ffn: 32,
            proposals: 3,
            horizon: 10,
            projector_hidden: 32,
            z_dim: 16,
            mae_layers: 1,
            mae_ffn: 96,
            ..Self::paper_baseline()
        }
    }

    /// This configuration carrying the heads of `method`.
    pub fn with_pretrain(mut self, method: BaselinePretrain) -> Self {
        self.pretrain = method;
        self
    }

    /// Predicted points per proposal P = H / r.
    pub fn n_points(&self) -> usize {
        self.horizon / self.subsampling.max(1)
    }

    /// Check internal consistency.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(format!("baseline: {m}")));
        let sizes = [
            self.dim,
            self.window,
            self.env_ffn,
            self.traj_dim,
            self.traj_ffn,
            self.history,
            self.fusion_ffn,
            self.proposals,
            self.horizon,
        ];
        if sizes.contains(&0) {
            return bad("widths, window, history, proposals and horizon must be > 0");
        }
        if self.subsampling == 0 || !self.horizon.is_multiple_of(self.subsampling) {
            return bad("subsampling must divide the horizon");
        }
        if self.traj_heads == 0 || !self.traj_dim.is_multiple_of(self.traj_heads) {
            return bad("traj_heads must divide traj_dim");
        }
        if self.fusion_heads == 0 || !self.dim.is_multiple_of(self.fusion_heads) {
            return bad("fusion_heads must divide dim");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout must be in [0, 1)");
        }
        match self.pretrain {
            BaselinePretrain::None => {}
            BaselinePretrain::PreTraM => {
                if self.projector_hidden == 0 || self.z_dim == 0 {
                    return bad("projector_hidden and z_dim must be > 0");
                }
                if self.pretram_temperature <= 0.0 || !self.pretram_temperature.is_finite() {
                    return bad("pretram_temperature must be > 0");
                }
            }
            BaselinePretrain::TrajMae => {
                if !(0.0..1.0).contains(&self.mae_mask_ratio) {
                    return bad("mae_mask_ratio must be in [0, 1)");
                }
                if self.mae_layers == 0 || self.mae_ffn == 0 {
                    return bad("mae_layers and mae_ffn must be > 0");
                }
            }
            BaselinePretrain::GraphDino => {
                let unit = |m: f64| m > 0.0 && m < 1.0;
                if !unit(self.dino_momentum) || !unit(self.dino_center_momentum) {
                    return bad("dino momenta must be in (0, 1)");
                }
                if self.dino_teacher_temp <= 0.0 || self.dino_student_temp <= 0.0 {
                    return bad("dino temperatures must be > 0");
                }
            }
        }
        Ok(())
    }

    /// The model-A configuration whose [`ModelAInputs::to_batch`] builds this model's batch
    /// (same window, history and position scale; the RED bias it also builds is unused here).
    fn batch_config(&self) -> ModelAConfig {
        ModelAConfig {
            window: self.window,
            history: self.history,
            max_dist: self.max_dist,
            legacy_inverted_red_mask: false,
            ..ModelAConfig::paper_a()
        }
    }
}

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
    pub fn to_batch(&self, inputs: &ModelAInputs, device: &Device) -> Result<ABatch> {
        inputs.to_batch(&self.config.batch_config(), device)
    }

    /// Local road-environment tokens of view A or B.
    /// -> [B, N, D]; error when view B is asked for but the batch has none.
    pub(crate) fn env_tokens(
        &self,
        batch: &ABatch,
        view_b: bool,
        drop: Dropout,
    ) -> Result<Tensor<3>> {
        let (idx, pos) = view(batch, view_b)?;
        Ok(self
            .road_env_encoder
            .forward(idx, pos, &batch.local_mask, drop))
    }

    /// Trajectory encoder. -> [B, T, D]
    pub(crate) fn traj_tokens(&self, batch: &ABatch, drop: Dropout) -> Tensor<3> {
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
    pub fn forward(&self, batch: &ABatch) -> BaselineOutput {
        let b = batch.batch;
        let drop = Dropout::default();
        if b <= 1 || !crate::parallel::splittable(&batch.env_pos) {
            return self.forward_rows(batch, drop);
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
    pub fn forward_train(&self, batch: &ABatch) -> BaselineOutput {
        self.forward_rows(batch, Dropout::new(self.config.dropout))
    }

    fn forward_rows(&self, batch: &ABatch, drop: Dropout) -> BaselineOutput {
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
pub(crate) fn view(batch: &ABatch, view_b: bool) -> Result<(Tensor<2, Int>, Tensor<3>)> {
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
