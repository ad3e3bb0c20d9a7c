//! The paper's comparison pre-training methods on the baseline model (spec section 3,
//! "Paper-table baselines"; reference `TransformerMotionPredictor` modes
//! `pre-training-pretram`, `pre-training-traj-mae`, `pre-training-graph-dino`):
//!
//! - **PreTraM**: masked mean of the local tokens and plain mean of the trajectory tokens →
//!   projectors Linear(D → 1024) → BatchNorm1d (batch statistics) → ReLU → Linear(1024 → 512);
//!   loss = InfoNCE(env_A, traj) ("TMCL") + InfoNCE(env_A, env_B) ("MCL"), τ = 0.07.
//! - **Traj-MAE**: 60 % of the token positions get the pad type (positions kept), the encoder
//!   runs on the masked tokens, a 3-layer block-local decoder (FFN 4·D) reconstructs, MSE against
//!   the unmasked input embeddings at every real token (targets not detached).
//! - **GraphDINO**: EMA teacher (a copy of the env encoder, momentum 0.999), teacher logits =
//!   token mean of its outputs minus the centre over τ_t = 0.06, student over τ_s = 0.9,
//!   symmetric cross-view cross-entropy; the centre follows the teacher logits' batch mean with
//!   momentum 0.9. [`BaselineModel::after_step`] applies both moving averages.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Distribution, Int, Tensor, TensorData};

use crate::baseline::{BaselineModel, BaselinePretrain, run_layers, view};
use crate::error::{ModelError, Result};
use crate::inputs::ATensors;
use crate::nn::{Dropout, from_host};
use crate::pretrain::PretrainLoss;

/// The pad token type that Traj-MAE writes into masked positions.
const PAD_TYPE: i64 = 10;

/// Mean over the real tokens; a row without any real token gives 0 (the reference divides by
/// zero there). x: [B, N, D], mask: [B, N] -> [B, D]
fn masked_mean(x: Tensor<3>, mask: Tensor<2>) -> Tensor<2> {
    let [b, n, d] = x.dims();
    let count = mask.clone().sum_dim(1).clamp_min(1.0); // [B, 1]
    (x * mask.reshape([b, n, 1])).sum_dim(1).reshape([b, d]) / count
}

/// InfoNCE over the 2N samples [z_i; z_j] (SimCLR form): cosine similarities over τ, self
/// pairs excluded, the positive of row r is row (r + N) mod 2N; mean over the 2N rows.
/// z_i, z_j: [N, Z] -> [1]
pub fn info_nce(z_i: Tensor<2>, z_j: Tensor<2>, temperature: f32) -> Tensor<1> {
    let n = z_i.dims()[0];
    let m = 2 * n;
    let device = z_i.device();
    let z = Tensor::cat(vec![z_i, z_j], 0);
    // torch cosine_similarity: x·y / sqrt(max(‖x‖²‖y‖², eps²)), eps = 1e-8
    let sq = z.clone().square().sum_dim(1); // [2N, 1]
    let denom = sq.clone().matmul(sq.transpose()).clamp_min(1e-16).sqrt();
    let sim = z.clone().matmul(z.transpose()) / denom;
    let mut eye = vec![false; m * m];
    let mut pos = vec![0.0f32; m * m];
    for r in 0..m {
        eye[r * m + r] = true;
        pos[r * m + (r + n) % m] = 1.0;
    }
    let eye: Tensor<2, Bool> = Tensor::from_data(TensorData::new(eye, [m, m]), &device);
    let pos: Tensor<2> = from_host(pos, [m, m], &device);
    let s = sim.mask_fill(eye, -9e15).div_scalar(temperature);
    let top = s.clone().max_dim(1).detach();
    let lse = (s.clone() - top.clone()).exp().sum_dim(1).log() + top;
    let positive = (s * pos).sum_dim(1);
    (lse - positive).reshape([m]).mean()
}

/// GraphDINO cross-entropy between sharpened, centred teacher logits (no gradient) and the
/// student's: −Σ p_t · log(p_s + 1e-20), mean over rows.
/// teacher, student: [B, D], centre: [1, D] -> [1]
pub fn dino_loss(
    teacher: Tensor<2>,
    student: Tensor<2>,
    centre: Tensor<2>,
    teacher_temp: f32,
    student_temp: f32,
) -> Tensor<1> {
    let b = teacher.dims()[0];
    let p_t = softmax((teacher.detach() - centre).div_scalar(teacher_temp), 1);
    let log_p_s = softmax(student.div_scalar(student_temp), 1)
        .add_scalar(1e-20)
        .log();
    (p_t * log_p_s).sum_dim(1).reshape([b]).mean().neg()
}

/// Traj-MAE semantic masking: in every row, floor(ratio · N) positions chosen uniformly at
/// random (burn's seeded generator on `idx`'s device; padding positions can be chosen) get the
/// pad type 10. idx: [B, N] -> [B, N]
pub fn semantic_mask(idx: Tensor<2, Int>, ratio: f64) -> Tensor<2, Int> {
    let [b, n] = idx.dims();
    let k = (ratio * n as f64) as i64;
    let u = Tensor::<2>::random([b, n], Distribution::Uniform(0.0, 1.0), &idx.device());
    // rank of each position in a random permutation: the first k ranks are masked
    let rank = u.argsort(1).argsort(1);
    idx.mask_fill(rank.lower_elem(k), PAD_TYPE)
}

/// Student → teacher EMA: reads the student's parameters in visit order.
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        let t = p.val().detach();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

/// Writes teacher ← m · teacher + (1 − m) · student, parameter by parameter (ids kept).
struct Ema {
    student: std::vec::IntoIter<Tensor<1>>,
    momentum: f64,
}

impl ModuleMapper for Ema {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        // teacher and student share one type, so the two walks pair up exactly
        let Some(s) = self.student.next() else {
            return p;
        };
        let m = self.momentum;
        p.map(|t| {
            let dims = t.dims();
            t.detach().mul_scalar(m) + s.reshape(dims).mul_scalar(1.0 - m)
        })
    }
}

impl BaselineModel {
    /// The pre-training loss of [`BaselineConfig::pretrain`] on one batch. `training` turns on
    /// the reference's dropout (Lightning train mode, the teacher included); the BatchNorm
    /// projectors always use batch statistics and Traj-MAE always masks.
    ///
    /// Parts: PreTraM `tmcl`, `mcl`; Traj-MAE `mse`; GraphDINO `dino_ab` (teacher view A vs
    /// student view B), `dino_ba`. PreTraM and GraphDINO need view B (`env_pos_b`), an error
    /// otherwise. GraphDINO returns the new centre input [D] as `state` for [`Self::after_step`].
    pub fn pretrain_loss(&self, batch: &ATensors, training: bool) -> Result<PretrainLoss> {
        let drop = if training {
            Dropout::new(self.config.dropout)
        } else {
            Dropout::default()
        };
        match self.config.pretrain {
            BaselinePretrain::None => Err(ModelError::Config(
                "baseline: no pre-training method configured (pretrain = \"none\")".into(),
            )),
            BaselinePretrain::PreTraM => self.pretram(batch, drop),
            BaselinePretrain::TrajMae => self.traj_mae(batch, drop),
            BaselinePretrain::GraphDino => self.graph_dino(batch, drop),
        }
    }

    /// PreTraM. -> loss = tmcl + mcl
    fn pretram(&self, batch: &ATensors, drop: Dropout) -> Result<PretrainLoss> {
        let (Some(env_p), Some(traj_p)) = (&self.heads.env_projector, &self.heads.traj_projector)
        else {
            return Err(ModelError::Config("PreTraM projectors missing".into()));
        };
        let mask = batch.env_valid.clone();
        let env_a = self.env_tokens(batch, false, drop)?;
        let env_b = self.env_tokens(batch, true, drop)?;
        let traj_y = self.traj_tokens(batch, drop).mean_dim(1);
        let [b, _, d] = env_a.dims();
        let z_a = env_p.forward_train(masked_mean(env_a, mask.clone()));
        let z_b = env_p.forward_train(masked_mean(env_b, mask));
        let z_t = traj_p.forward_train(traj_y.reshape([b, d]));
        let tau = self.config.pretram_temperature;
        let tmcl = info_nce(z_a.clone(), z_t, tau);
        let mcl = info_nce(z_a, z_b, tau);
        Ok(PretrainLoss {
            loss: tmcl.clone() + mcl.clone(),
            parts: vec![("tmcl", tmcl), ("mcl", mcl)],
            state: None,
        })
    }

    /// Traj-MAE on view A. -> loss = mse
    fn traj_mae(&self, batch: &ATensors, drop: Dropout) -> Result<PretrainLoss> {
        let enc = &self.road_env_encoder;
        let (idx, pos) = view(batch, false)?;
        let target = enc.embed(idx.clone(), pos.clone());
        let masked = enc.embed(semantic_mask(idx, self.config.mae_mask_ratio), pos);
        let local = run_layers(&enc.layers, masked, &batch.local_mask, drop);
        let recon = run_layers(&self.heads.traj_mae_decoder, local, &batch.local_mask, drop);
        let [b, n, d] = target.dims();
        let mask = batch.env_valid.clone();
        let count = mask.clone().sum().clamp_min(1.0).mul_scalar(d as f32);
        let sq = (target - recon).square() * mask.reshape([b, n, 1]);
        let mse = sq.sum() / count;
        Ok(PretrainLoss {
            loss: mse.clone(),
            parts: vec![("mse", mse)],
            state: None,
        })
    }

    /// GraphDINO. -> loss = (dino_ab + dino_ba) / 2, state = new centre input [D]
    fn graph_dino(&self, batch: &ATensors, drop: Dropout) -> Result<PretrainLoss> {
        let Some(teacher) = &self.heads.teacher else {
            return Err(ModelError::Config("GraphDINO teacher missing".into()));
        };
        let c = &self.config;
        // logits: mean over all N token positions, padding included (as the reference). The
        // reference divides positions in place, so its teacher (called after the student on
        // the same tensors) saw positions / 50²; here both encoders see them / 50 once.
        let logits = |x: Tensor<3>| {
            let [b, _, d] = x.dims();
            x.mean_dim(1).reshape([b, d])
        };
        let s_a = logits(self.env_tokens(batch, false, drop)?);
        let s_b = logits(self.env_tokens(batch, true, drop)?);
        let (idx_a, pos_a) = view(batch, false)?;
        let (idx_b, pos_b) = view(batch, true)?;
        let mask = &batch.local_mask;
        let t_a = logits(teacher.forward(idx_a, pos_a, mask, drop).detach());
        let t_b = logits(teacher.forward(idx_b, pos_b, mask, drop).detach());
        let d = c.dim;
        let centre: Tensor<2> =
            from_host(self.heads.teacher_centers.clone(), [1, d], &s_a.device());
        let new_centre = Tensor::cat(vec![t_a.clone(), t_b.clone()], 0)
            .mean_dim(0)
            .reshape([d]);
        let (tt, ts) = (c.dino_teacher_temp, c.dino_student_temp);
        let ab = dino_loss(t_a, s_b, centre.clone(), tt, ts);
        let ba = dino_loss(t_b, s_a, centre, tt, ts);
        Ok(PretrainLoss {
            loss: (ab.clone() + ba.clone()).div_scalar(2.0),
            parts: vec![("dino_ab", ab), ("dino_ba", ba)],
            state: Some(new_centre.detach()),
        })
    }

    /// Per-step state update; the identity except for GraphDINO, where the teacher becomes
    /// m · teacher + (1 − m) · student (m = [`BaselineConfig::dino_momentum`]) and the centre
    /// c · centre + (1 − c) · `state` (c = [`BaselineConfig::dino_center_momentum`]; `state` is
    /// [`PretrainLoss::state`] of the step, [D]; `None` reuses the stored `previous_centers`).
    ///
    /// Only the teacher and the centre change, never a parameter with a gradient, so this may
    /// run before the optimiser step (the reference's order: Lightning's `training_step` runs
    /// the EMA before backward and step) or after it (the student one step further on).
    pub fn after_step(mut self, state: Option<Tensor<1>>) -> Self {
        let Some(teacher) = self.heads.teacher.take() else {
            return self;
        };
        let mut student = Collect(Vec::new());
        self.road_env_encoder.visit(&mut student);
        let mut ema = Ema {
            student: student.0.into_iter(),
            momentum: self.config.dino_momentum,
        };
        self.heads.teacher = Some(teacher.map(&mut ema));
        if let Some(s) = state {
            let v = crate::to_vec(s.detach());
            if v.len() == self.heads.previous_centers.len() {
                self.heads.previous_centers = v;
            }
        }
        let m = self.config.dino_center_momentum as f32;
        let heads = &mut self.heads;
        for (c, p) in heads
            .teacher_centers
            .iter_mut()
            .zip(&heads.previous_centers)
        {
            *c = *c * m + (1.0 - m) * p;
        }
        self
    }

    /// GraphDINO `teacher_centers` [D] (`None` for the other methods).
    pub fn dino_centre(&self) -> Option<&[f32]> {
        self.heads
            .teacher
            .is_some()
            .then_some(self.heads.teacher_centers.as_slice())
    }
}
