//! The pre-training heads a model-A checkpoint carries (the Road Barlow Twins projectors, the
//! learned-ag reduction features, red-mae's reconstruction decoder) and the projector the
//! baseline's comparison methods share.

use burn::module::{Module, Param};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::config::ModelAConfig;
use crate::error::{ModelError, Result};
use crate::masks::LocalMask;
use crate::nn::{Dropout, Embedding, Linear, LocalLayer, constant, from_host};
use crate::weights::{Layout, Named, ParamVisitor, join};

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
    pub(crate) learn_reduction_feats: Linear,
    /// `projection_head` (absent for [`Projector::None`](crate::config::Projector::None) and [`Projector::RedMae`](crate::config::Projector::RedMae)).
    pub projection_head: Option<ProjectorHead>,
    /// red-mae reconstruction decoder (only for [`Projector::RedMae`](crate::config::Projector::RedMae)).
    pub(crate) mae: Option<MaeDecoder>,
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

/// red-mae's reconstruction decoder: learned seed embeddings appended to the RED tokens, then
/// block-local post-norm layers as in the local transformer (our key names:
/// `reconstruction_seed_embedding`, `reconstruction_decoder.layers.i`).
#[derive(Module, Debug)]
pub(crate) struct MaeDecoder {
    seeds: Embedding,
    layers: Vec<LocalLayer>,
}

impl MaeDecoder {
    pub(crate) fn new(c: &ModelAConfig, device: &burn::tensor::Device) -> Self {
        Self {
            seeds: Embedding::new(c.mae_tokens - c.red_tokens, c.dim, device),
            layers: (0..c.mae_layers)
                .map(|_| LocalLayer::new(c.dim, c.window, c.mae_ffn, device))
                .collect(),
        }
    }

    /// red: [B, R, D] -> reconstruction [B, N, D] of an N-token sequence (N = R + seeds used).
    pub(crate) fn forward(
        &self,
        red: Tensor<3>,
        n: usize,
        mask: &LocalMask<4>,
        drop: Dropout,
    ) -> Result<Tensor<3>> {
        let [b, r, d] = red.dims();
        let table = self.seeds.table();
        let available = table.dims()[0];
        if n <= r || n - r > available {
            return Err(ModelError::Input {
                name: "env_idxs_src_tokens".into(),
                message: format!(
                    "red-mae reconstructs {} to {} tokens, the batch has {n}",
                    r + 1,
                    r + available
                ),
            });
        }
        let seeds = table
            .slice([0..n - r, 0..d])
            .unsqueeze_dim::<3>(0)
            .expand([b, n - r, d]);
        let mut x = Tensor::cat(vec![red, seeds], 1);
        for l in &self.layers {
            x = l.forward(x, mask, drop);
        }
        Ok(x)
    }
}

impl Named for MaeDecoder {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.seeds
            .visit_named(&join(prefix, "reconstruction_seed_embedding"), v);
        for (i, l) in self.layers.iter_mut().enumerate() {
            l.visit_named(
                &join(prefix, &format!("reconstruction_decoder.layers.{i}")),
                v,
            );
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
