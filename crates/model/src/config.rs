//! serde/TOML configurations with presets.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Which pre-training projector model A carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Projector {
    /// None (a pure fine-tuning model).
    None,
    /// mean-ag: per-RED-token channel mean and unbiased variance (2·n_red inputs).
    MeanVar,
    /// learned-ag: `learn_reduction_feats` per RED token, flattened (16·n_red inputs).
    Learned,
    /// env-traj: one shared projector on (mean, variance) over the tokens of the trajectory
    /// encoder output (view A) and of the RED tokens of view B (2·dim inputs).
    TrajEnv,
    /// red-mae: no projector; a reconstruction decoder (seed embeddings + block-local layers)
    /// rebuilds the input embeddings of the other view from a masked view.
    RedMae,
}

impl Projector {
    /// The paper's name of the pre-training objective this head belongs to.
    pub fn method_name(self) -> &'static str {
        match self {
            Projector::None => "none",
            Projector::MeanVar => "mean-ag",
            Projector::Learned => "learned-ag",
            Projector::TrajEnv => "env-traj",
            Projector::RedMae => "red-mae",
        }
    }
}

/// Model A (`RedMotionCrossFusion`, mlp-dec) hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelAConfig {
    /// Model width d (128).
    pub dim: usize,
    /// Block-local attention window (16).
    pub window: usize,
    /// Local transformer layers (6).
    pub env_layers: usize,
    /// Local transformer FFN width (2048).
    pub env_ffn: usize,
    /// Parallel (RED) decoder layers (6).
    pub decoder_layers: usize,
    /// Parallel decoder heads (8).
    pub decoder_heads: usize,
    /// Parallel decoder FFN width (512).
    pub decoder_ffn: usize,
    /// Number of RED tokens (100).
    pub red_tokens: usize,
    /// Learned positional part of each RED query (10 channels).
    pub red_pos_dim: usize,
    /// Trajectory encoder layers (6).
    pub traj_layers: usize,
    /// Trajectory encoder heads (8).
    pub traj_heads: usize,
    /// Trajectory encoder FFN width (512).
    pub traj_ffn: usize,
    /// History steps (11).
    pub history: usize,
    /// Local fusion layers (6).
    pub fusion_layers: usize,
    /// Local fusion heads (8).
    pub fusion_heads: usize,
    /// Local fusion FFN width (1024).
    pub fusion_ffn: usize,
    /// CrossTransformer depth (6).
    pub cross_depth: usize,
    /// CrossTransformer heads (8).
    pub cross_heads: usize,
    /// Trajectory proposals K (6). More than the 6 the challenge takes (the paper's appendix:
    /// 8 or 16) are reduced to 6 at prediction time, see `nms_dist_m`.
    pub proposals: usize,
    /// MTR-style NMS on the end points when reducing K > 6 proposals to 6
    /// (`metrics::nms::mtr_nms`; the reference's `mtr_nms_thresh`, 2.5 m); 0 keeps the 6 most
    /// confident (top-k). Unused with K <= 6.
    #[serde(default = "default_nms_dist_m")]
    pub nms_dist_m: f64,
    /// Prediction horizon H in 10 Hz steps (80).
    pub horizon: usize,
    /// Subsampling r: H/r points at steps r-1, 2r-1, ... (1).
    pub subsampling: usize,
    /// Predict only steps 29, 49, 79 (false).
    pub pred_3_points: bool,
    /// Position normalisation (50 m).
    pub max_dist: f32,
    /// Pre-training projector carried by the checkpoint.
    pub projector: Projector,
    /// Projector hidden width (4096).
    pub projector_hidden: usize,
    /// Projector output width (512).
    pub z_dim: usize,
    /// Width of `learn_reduction_feats` (16).
    pub learned_feats: usize,
    /// Reproduce the reference's inverted RED cross-attention mask (RED tokens attend only to
    /// padding; NaN for a sample without padding). Default off.
    #[serde(default)]
    pub legacy_inverted_red_mask: bool,
    /// Dropout rate of the training forward ([`crate::RedMotionA::forward_train`]) after every
    /// attention / feed-forward sublayer and in the CrossTransformer (reference: 0.1). Inference
    /// ([`crate::RedMotionA::forward`]) never drops.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Barlow Twins off-diagonal weight λ (5e-3).
    #[serde(default = "default_bt_lambda")]
    pub bt_lambda: f32,
    /// red-mae: fraction of the token positions masked in each view (0.6).
    #[serde(default = "default_mae_mask_ratio")]
    pub mae_mask_ratio: f64,
    /// red-mae: reconstruction sequence length = RED tokens + seed embeddings (1200).
    #[serde(default = "default_mae_tokens")]
    pub mae_tokens: usize,
    /// red-mae: block-local reconstruction layers (3).
    #[serde(default = "default_mae_layers")]
    pub mae_layers: usize,
    /// red-mae: reconstruction FFN width (512).
    #[serde(default = "default_mae_ffn")]
    pub mae_ffn: usize,
}

fn default_dropout() -> f64 {
    0.1
}

fn default_bt_lambda() -> f32 {
    5e-3
}

fn default_mae_mask_ratio() -> f64 {
    0.6
}

fn default_mae_tokens() -> usize {
    1200
}

fn default_mae_layers() -> usize {
    3
}

fn default_mae_ffn() -> usize {
    512
}

fn default_geglu_dropout() -> f64 {
    0.2
}

/// The reference's MTR NMS distance (m).
fn default_nms_dist_m() -> f64 {
    2.5
}

/// The future steps (0-based; step 0 is 0.1 s after the current one) a head predicts with
/// subsampling `r` over `horizon` steps: `r-1, 2r-1, …`, `horizon / r` of them.
pub fn every_rth_step(r: usize, horizon: usize) -> Vec<usize> {
    let r = r.max(1);
    (r - 1..horizon).step_by(r).collect()
}

impl ModelAConfig {
    /// The future steps the head predicts: 29, 49, 79 with `pred_3_points`, else every
    /// `subsampling`-th step.
    pub fn predicted_steps(&self) -> Vec<usize> {
        if self.pred_3_points {
            vec![29, 49, 79]
        } else {
            every_rth_step(self.subsampling, self.horizon)
        }
    }

    /// The paper / checkpoint configuration (K = 6, H = 80, mean-var projector).
    pub fn paper_a() -> Self {
        Self {
            dim: 128,
            window: 16,
            env_layers: 6,
            env_ffn: 2048,
            decoder_layers: 6,
            decoder_heads: 8,
            decoder_ffn: 512,
            red_tokens: 100,
            red_pos_dim: 10,
            traj_layers: 6,
            traj_heads: 8,
            traj_ffn: 512,
            history: 11,
            fusion_layers: 6,
            fusion_heads: 8,
            fusion_ffn: 1024,
            cross_depth: 6,
            cross_heads: 8,
            proposals: 6,
            nms_dist_m: default_nms_dist_m(),
            horizon: 80,
            subsampling: 1,
            pred_3_points: false,
            max_dist: 50.0,
            projector: Projector::MeanVar,
            projector_hidden: 4096,
            z_dim: 512,
            learned_feats: 16,
            legacy_inverted_red_mask: false,
            dropout: default_dropout(),
            bt_lambda: default_bt_lambda(),
            mae_mask_ratio: default_mae_mask_ratio(),
            mae_tokens: default_mae_tokens(),
            mae_layers: default_mae_layers(),
            mae_ffn: default_mae_ffn(),
        }
    }

    /// The paper configuration carrying the pre-training head of `method` (mean-ag,
    /// learned-ag, env-traj, red-mae; spec section 3 gives the projector widths).
    pub fn paper_a_pretrain(projector: Projector) -> Self {
        let mut c = Self::paper_a();
        c.projector = projector;
        if projector == Projector::TrajEnv {
            c.projector_hidden = 1024;
        }
        c
    }

    /// A tiny configuration for fast tests.
    pub fn small_a() -> Self {
        Self {
            dim: 32,
            window: 4,
            env_layers: 1,
            env_ffn: 64,
            decoder_layers: 1,
            decoder_heads: 2,
            decoder_ffn: 64,
            red_tokens: 8,
            red_pos_dim: 4,
            traj_layers: 1,
            traj_heads: 2,
            traj_ffn: 64,
            history: 11,
            fusion_layers: 1,
            fusion_heads: 2,
            fusion_ffn: 64,
            cross_depth: 1,
            cross_heads: 2,
            proposals: 3,
            nms_dist_m: default_nms_dist_m(),
            horizon: 10,
            subsampling: 1,
            pred_3_points: false,
            max_dist: 50.0,
            projector: Projector::MeanVar,
            projector_hidden: 32,
            z_dim: 16,
            learned_feats: 4,
            legacy_inverted_red_mask: false,
            dropout: default_dropout(),
            bt_lambda: default_bt_lambda(),
            mae_mask_ratio: default_mae_mask_ratio(),
            mae_tokens: 64,
            mae_layers: 1,
            mae_ffn: 64,
        }
    }

    /// Predicted points per proposal.
    pub fn n_points(&self) -> usize {
        if self.pred_3_points {
            3
        } else {
            self.horizon / self.subsampling.max(1)
        }
    }

    /// Check internal consistency.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(m.to_string()));
        if self.dim == 0 || self.window == 0 || self.proposals == 0 || self.horizon == 0 {
            return bad("dim, window, proposals and horizon must be > 0");
        }
        if !(self.nms_dist_m.is_finite() && self.nms_dist_m >= 0.0) {
            return bad("nms_dist_m must be a finite distance >= 0 (0: top-k)");
        }
        if self.subsampling == 0 || !self.horizon.is_multiple_of(self.subsampling) {
            return bad("subsampling must divide the horizon");
        }
        if self.red_pos_dim >= self.dim {
            return bad("red_pos_dim must be smaller than dim");
        }
        for (name, h) in [
            ("decoder_heads", self.decoder_heads),
            ("traj_heads", self.traj_heads),
            ("fusion_heads", self.fusion_heads),
            ("cross_heads", self.cross_heads),
        ] {
            if h == 0 || !self.dim.is_multiple_of(h) {
                return Err(ModelError::Config(format!("{name} must divide dim")));
            }
        }
        if self.pred_3_points && self.horizon < 80 {
            return bad("pred_3_points needs horizon 80");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout must be in [0, 1)");
        }
        if self.projector == Projector::RedMae {
            if self.mae_tokens <= self.red_tokens {
                return bad("mae_tokens must exceed red_tokens");
            }
            if !(0.0..1.0).contains(&self.mae_mask_ratio) {
                return bad("mae_mask_ratio must be in [0, 1)");
            }
        }
        Ok(())
    }
}

/// Model B (future-motion `RedMotion`, tra-dec) hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelBConfig {
    /// Hidden width (128).
    pub hidden: usize,
    /// Agent attribute width (26).
    pub agent_attr: usize,
    /// Map node attribute width (38).
    pub map_attr: usize,
    /// Traffic-light attribute width (23).
    pub tl_attr: usize,
    /// History steps (11).
    pub history: usize,
    /// Nodes per polyline (20).
    pub pl_nodes: usize,
    /// HPTR heads (4).
    pub tf_heads: usize,
    /// Trajectory-encoder blocks (3).
    pub traj_blocks: usize,
    /// Local encoder blocks (3).
    pub local_blocks: usize,
    /// LocalMHA heads (8).
    pub local_heads: usize,
    /// LocalMHA window (16).
    pub local_window: usize,
    /// GEGLU inner width (341).
    pub geglu_inner: usize,
    /// RED tokens (100).
    pub red_tokens: usize,
    /// RED decoder layers (3).
    pub red_layers: usize,
    /// CrossTransformer depth (3).
    pub cross_depth: usize,
    /// CrossTransformer heads (8).
    pub cross_heads: usize,
    /// Latent queries (192).
    pub latents: usize,
    /// Latent self-attention layers (6).
    pub latent_self_layers: usize,
    /// Anchor decoder layers (8).
    pub anchor_layers: usize,
    /// Proposals K (6). More than 6 are reduced to 6 at prediction time (before MPA), see
    /// `nms_dist_m`.
    pub proposals: usize,
    /// MTR-style NMS distance for reducing K > 6 proposals to 6 (2.5 m; 0: top-k).
    #[serde(default = "default_nms_dist_m")]
    pub nms_dist_m: f64,
    /// Future steps predicted (80).
    pub horizon: usize,
    /// Prediction subsampling r (predict horizon/r steps, linearly upsampled) (1).
    pub subsampling: usize,
    /// Dropout rate of the training forward ([`crate::RedMotionB::forward_train`]) in the HPTR
    /// blocks and the CrossTransformer (reference: 0.1). Inference never drops.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Dropout rate after the GEGLU gating in the training forward (reference: 0.2).
    #[serde(default = "default_geglu_dropout")]
    pub geglu_dropout: f64,
}

impl ModelBConfig {
    /// `ac_red_motion.yaml` (tra-dec) as the fixtures use it.
    pub fn tra_dec_b() -> Self {
        Self {
            hidden: 128,
            agent_attr: 26,
            map_attr: 38,
            tl_attr: 23,
            history: 11,
            pl_nodes: 20,
            tf_heads: 4,
            traj_blocks: 3,
            local_blocks: 3,
            local_heads: 8,
            local_window: 16,
            geglu_inner: 341,
            red_tokens: 100,
            red_layers: 3,
            cross_depth: 3,
            cross_heads: 8,
            latents: 192,
            latent_self_layers: 6,
            anchor_layers: 8,
            proposals: 6,
            nms_dist_m: default_nms_dist_m(),
            horizon: 80,
            subsampling: 1,
            dropout: default_dropout(),
            geglu_dropout: default_geglu_dropout(),
        }
    }

    /// A tiny configuration for fast tests.
    pub fn small_b() -> Self {
        Self {
            hidden: 32,
            agent_attr: 26,
            map_attr: 38,
            tl_attr: 23,
            history: 11,
            pl_nodes: 20,
            tf_heads: 2,
            traj_blocks: 1,
            local_blocks: 1,
            local_heads: 4,
            local_window: 4,
            geglu_inner: 40,
            red_tokens: 8,
            red_layers: 1,
            cross_depth: 1,
            cross_heads: 2,
            latents: 8,
            latent_self_layers: 1,
            anchor_layers: 1,
            proposals: 3,
            nms_dist_m: default_nms_dist_m(),
            horizon: 10,
            subsampling: 1,
            dropout: default_dropout(),
            geglu_dropout: default_geglu_dropout(),
        }
    }

    /// Steps the head predicts before upsampling.
    pub fn n_pred_steps(&self) -> usize {
        self.horizon / self.subsampling.max(1)
    }

    /// The future steps the head predicts (every `subsampling`-th).
    pub fn predicted_steps(&self) -> Vec<usize> {
        every_rth_step(self.subsampling, self.horizon)
    }

    /// Check internal consistency.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(m.to_string()));
        if self.hidden == 0 || self.proposals == 0 || self.horizon == 0 || self.local_window == 0 {
            return bad("hidden, proposals, horizon and local_window must be > 0");
        }
        if !(self.nms_dist_m.is_finite() && self.nms_dist_m >= 0.0) {
            return bad("nms_dist_m must be a finite distance >= 0 (0: top-k)");
        }
        if self.subsampling == 0 || !self.horizon.is_multiple_of(self.subsampling) {
            return bad("subsampling must divide the horizon");
        }
        for (name, h) in [
            ("tf_heads", self.tf_heads),
            ("local_heads", self.local_heads),
            ("cross_heads", self.cross_heads),
        ] {
            if h == 0 || !self.hidden.is_multiple_of(h) {
                return Err(ModelError::Config(format!("{name} must divide hidden")));
            }
        }
        if !(self.hidden / self.local_heads).is_multiple_of(2) {
            return bad("LocalMHA head width must be even (rotary)");
        }
        let width = self.hidden / self.local_heads;
        if width > crate::host_attention::MAX_LOCAL_HEAD_WIDTH {
            return Err(ModelError::Config(format!(
                "LocalMHA head width hidden / local_heads = {width} exceeds {} (use more local_heads)",
                crate::host_attention::MAX_LOCAL_HEAD_WIDTH
            )));
        }
        if !(0.0..1.0).contains(&self.dropout) || !(0.0..1.0).contains(&self.geglu_dropout) {
            return bad("dropout and geglu_dropout must be in [0, 1)");
        }
        Ok(())
    }
}

/// A network's configuration, as a TOML document `variant = "a" | "b" | "baseline"` plus the
/// fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "variant", rename_all = "lowercase")]
pub enum ModelConfig {
    /// Model A.
    A(ModelAConfig),
    /// Model B.
    B(ModelBConfig),
    /// The RedMotion baseline (no RED decoder; the paper's comparison model of Table 1).
    Baseline(BaselineConfig),
}

impl ModelConfig {
    /// A named preset: `paper-a`, `tra-dec-b`, `small-a`, `small-b`, `paper-baseline`,
    /// `small-baseline`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper-a" => Ok(Self::A(ModelAConfig::paper_a())),
            "small-a" => Ok(Self::A(ModelAConfig::small_a())),
            "tra-dec-b" => Ok(Self::B(ModelBConfig::tra_dec_b())),
            "small-b" => Ok(Self::B(ModelBConfig::small_b())),
            "paper-baseline" => Ok(Self::Baseline(BaselineConfig::paper_baseline())),
            "small-baseline" => Ok(Self::Baseline(BaselineConfig::small_baseline())),
            other => Err(ModelError::Config(format!(
                "unknown preset `{other}` (paper-a, tra-dec-b, small-a, small-b, paper-baseline, small-baseline)"
            ))),
        }
    }

    /// Parse TOML.
    pub fn from_toml(text: &str) -> Result<Self> {
        let c: Self = toml::from_str(text).map_err(|e| ModelError::Config(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Check the configuration of whichever network it is.
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::A(a) => a.validate(),
            Self::B(b) => b.validate(),
            Self::Baseline(c) => c.validate(),
        }
    }

    /// Serialise to TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| ModelError::Config(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A LocalMHA head wider than the host kernel's scratch row is a config error, not a panic
    /// at the first forward.
    #[test]
    fn too_wide_local_heads_are_refused_by_validate() {
        let mut c = ModelBConfig::tra_dec_b();
        assert!(c.validate().is_ok());
        c.hidden = 1024;
        c.local_heads = 2;
        c.tf_heads = 2;
        c.cross_heads = 2;
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("LocalMHA head width") && e.contains("512"),
            "{e}"
        );
    }
}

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
    #[serde(default = "default_baseline_projector_hidden")]
    pub projector_hidden: usize,
    /// PreTraM projector output width (512).
    #[serde(default = "default_baseline_z_dim")]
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
    #[serde(default = "default_baseline_mae_ffn")]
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

fn default_baseline_projector_hidden() -> usize {
    1024
}
fn default_baseline_z_dim() -> usize {
    512
}
fn default_pretram_temperature() -> f32 {
    0.07
}
fn default_baseline_mae_ffn() -> usize {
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
            projector_hidden: default_baseline_projector_hidden(),
            z_dim: default_baseline_z_dim(),
            pretram_temperature: default_pretram_temperature(),
            mae_mask_ratio: default_mae_mask_ratio(),
            mae_layers: default_mae_layers(),
            mae_ffn: default_baseline_mae_ffn(),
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
    pub(crate) fn batch_config(&self) -> ModelAConfig {
        ModelAConfig {
            window: self.window,
            history: self.history,
            max_dist: self.max_dist,
            legacy_inverted_red_mask: false,
            ..ModelAConfig::paper_a()
        }
    }
}
