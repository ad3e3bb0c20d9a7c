//! Self-supervised pre-training objectives of model A ("Road Barlow Twins", spec section 3):
//! mean-ag, learned-ag, env-traj and red-mae, chosen by [`ModelAConfig::projector`].
//!
//! Every objective sees the two views of the road environment (view A = the sample, view B =
//! the RBT augmentation: positions rotated and shifted, types, order and mask unchanged) and
//! the past trajectory; none uses the future.

use burn::tensor::{Distribution, Int, Tensor};

use crate::config::Projector;
use crate::error::{ModelError, Result};
use crate::heads::token_mean_var;
use crate::inputs::ATensors;
use crate::model_a::RedMotionA;
use crate::nn::Dropout;

/// The padding index of the token embedding: what red-mae writes at masked positions.
const PAD_TOKEN: i64 = 10;

/// What one pre-training forward computes.
#[derive(Debug, Clone)]
pub struct PretrainLoss {
    /// The loss to minimise. [1]
    pub loss: Tensor<1>,
    /// Named components for logging (each [1]).
    pub parts: Vec<(&'static str, Tensor<1>)>,
    /// Method-specific state handed to the model's `after_step` after the optimiser step
    /// (GraphDINO: the batch mean of the teacher outputs, [D], that the centre moves towards);
    /// `None` for the others.
    pub state: Option<Tensor<1>>,
}

/// Mean squared error over the valid positions and all channels.
/// a, b: [B, N, D], valid: [B, N] (1 = real) -> [1]
fn masked_mse(a: Tensor<3>, b: Tensor<3>, valid: Tensor<2>) -> Tensor<1> {
    let d = a.dims()[2];
    let w = valid.unsqueeze_dim::<3>(2);
    let sq = (a - b).square() * w.clone();
    // a batch without any real token gives 0, not NaN
    let count = w.sum().mul_scalar(d as f32).clamp_min(1.0);
    sq.sum() / count
}

/// Exactly `round(ratio · N)` randomly chosen positions per row (burn's seeded generator).
/// -> [B, N] true = masked
fn random_position_mask(
    b: usize,
    n: usize,
    ratio: f64,
    device: &burn::tensor::Device,
) -> Tensor<2, burn::tensor::Bool> {
    let k = ((ratio * n as f64).round() as usize).min(n);
    let noise = Tensor::<2>::random([b, n], Distribution::Uniform(0.0, 1.0), device);
    if k == 0 {
        return noise.lower_elem(-1.0);
    }
    // the k-th smallest value of each row is its threshold (ties have probability ~0)
    let thr = noise.clone().sort(1).slice([0..b, k - 1..k]);
    noise.lower_equal(thr.expand([b, n]))
}

impl RedMotionA {
    fn view_b(&self, batch: &ATensors) -> Result<(Tensor<2, Int>, Tensor<3>)> {
        let pos = batch.env_pos_b.clone().ok_or_else(|| ModelError::Input {
            name: "env_pos_b".into(),
            message: "pre-training needs the RBT view B (an augmentation of the positions)".into(),
        })?;
        let idx = batch
            .env_idx_b
            .clone()
            .unwrap_or_else(|| batch.env_idx.clone());
        Ok((idx, pos))
    }

    /// RED tokens of one view. idx: [B, N], pos: [B, N, 2] -> [B, R, D]
    fn red_of(
        &self,
        idx: Tensor<2, Int>,
        pos: Tensor<3>,
        batch: &ATensors,
        drop: Dropout,
    ) -> Tensor<3> {
        let (_, local) = self.encode_env_with(idx, pos, &batch.local_mask, drop);
        self.red_decode_with(local, batch.red_bias.clone(), drop)
    }

    /// The pre-training loss of the configured objective ([`ModelAConfig::projector`]) on a
    /// batch with its RBT view B; `training` enables dropout (the reference pre-trains in train
    /// mode). BatchNorm in the projectors always uses the batch statistics (as the reference's
    /// train mode); Barlow Twins divides by the batch size.
    pub fn pretrain_loss(&self, batch: &ATensors, training: bool) -> Result<PretrainLoss> {
        let c = self.config();
        let drop = if training {
            Dropout::new(c.dropout)
        } else {
            Dropout::default()
        };
        let n = batch.batch;
        let (idx_b, pos_b) = self.view_b(batch)?;
        let projector = || {
            self.pretrain
                .projection_head
                .as_ref()
                .ok_or_else(|| ModelError::Config("the model carries no projector".into()))
        };
        match c.projector {
            Projector::MeanVar | Projector::Learned => {
                let p = projector()?;
                let red_a = self.red_of(batch.env_idx.clone(), batch.env_pos.clone(), batch, drop);
                let red_b = self.red_of(idx_b, pos_b, batch, drop);
                let z_a = p.forward_train(self.reduction_features(red_a, c.projector)?);
                let z_b = p.forward_train(self.reduction_features(red_b, c.projector)?);
                let loss = crate::loss::barlow_twins(z_a, z_b, c.bt_lambda, n);
                Ok(PretrainLoss {
                    parts: vec![("barlow_twins", loss.clone())],
                    loss,
                    state: None,
                })
            }
            Projector::TrajEnv => {
                let p = projector()?;
                let traj = self.encode_traj_with(
                    batch.ego_idx.clone(),
                    batch.ego_pos.clone(),
                    batch.ego_time.clone(),
                    drop,
                );
                let red_b = self.red_of(idx_b, pos_b, batch, drop);
                let z_a = p.forward_train(token_mean_var(traj));
                let z_b = p.forward_train(token_mean_var(red_b));
                let loss = crate::loss::barlow_twins(z_a, z_b, c.bt_lambda, n);
                Ok(PretrainLoss {
                    parts: vec![("barlow_twins", loss.clone())],
                    loss,
                    state: None,
                })
            }
            Projector::RedMae => {
                let mae = self
                    .pretrain
                    .mae
                    .as_ref()
                    .ok_or_else(|| ModelError::Config("the model carries no red-mae decoder".into()))?;
                let idx_a = batch.env_idx.clone();
                let pos_a = batch.env_pos.clone();
                let [bsz, len] = idx_a.dims();
                let device = idx_a.device();
                // the targets: unmasked input embeddings of each view (not detached, as the reference)
                let emb_a = self.embed_tokens(idx_a.clone(), pos_a.clone());
                let emb_b = self.embed_tokens(idx_b.clone(), pos_b.clone());
                let recon = |idx: Tensor<2, Int>, pos: Tensor<3>| -> Result<Tensor<3>> {
                    let m = random_position_mask(bsz, len, c.mae_mask_ratio, &device);
                    let masked = idx.mask_fill(m, PAD_TOKEN);
                    let red = self.red_of(masked, pos, batch, drop);
                    mae.forward(red, len, &batch.local_mask, drop)
                };
                let rec_a = recon(idx_a, pos_a)?;
                let rec_b = recon(idx_b, pos_b)?;
                let ab = masked_mse(rec_a, emb_b, batch.env_valid.clone());
                let ba = masked_mse(rec_b, emb_a, batch.env_valid.clone());
                Ok(PretrainLoss {
                    loss: ab.clone() + ba.clone(),
                    parts: vec![("mse_a_to_b", ab), ("mse_b_to_a", ba)],
                    state: None,
                })
            }
            Projector::None => Err(ModelError::Config(
                "pre-training needs a pre-training head (projector mean-var, learned, traj-env or red-mae)"
                    .into(),
            )),
        }
    }

    /// Nothing to update after an optimiser step (the RBT objectives keep no extra state).
    pub fn after_step(self, _state: Option<Tensor<1>>) -> Self {
        self
    }
}
