//! The PyTorch layers every block uses: linear, layer norm, embedding (dropout: [`super::dropout`]).

use super::{constant, normal, uniform};
use crate::weights::{Layout, Named, ParamVisitor, join};
use burn::module::{Module, Param};
use burn::tensor::module as tmod;
use burn::tensor::{Device, Int, Tensor};

/// Linear layer, PyTorch `nn.Linear` semantics (weight kept as `[in, out]`).
#[derive(Module, Debug)]
pub(crate) struct Linear {
    pub(crate) w: Param<Tensor<2>>,
    pub(crate) b: Option<Param<Tensor<1>>>,
}

impl Linear {
    pub(crate) fn new(d_in: usize, d_out: usize, bias: bool, device: &Device) -> Self {
        let bound = 1.0 / (d_in as f64).sqrt();
        Self {
            w: uniform([d_in, d_out], bound, device),
            b: bias.then(|| uniform([d_out], bound, device)),
        }
    }
    /// x: [..., in] -> [..., out]
    pub(crate) fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        super::linear(x, self.w.val(), self.b.as_ref().map(|b| b.val()))
    }
}

impl Named for Linear {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.w, Layout::Transposed);
        if let Some(b) = &mut self.b {
            v.param(&join(prefix, "bias"), b, Layout::Plain);
        }
    }
}

/// LayerNorm over the last dimension.
#[derive(Module, Debug)]
pub(crate) struct LayerNorm {
    pub(crate) g: Param<Tensor<1>>,
    pub(crate) b: Param<Tensor<1>>,
    pub(crate) eps: f64,
}

impl LayerNorm {
    pub(crate) fn new(d: usize, eps: f64, device: &Device) -> Self {
        Self {
            g: constant([d], 1.0, device),
            b: constant([d], 0.0, device),
            eps,
        }
    }
    /// x: [..., D] -> [..., D]
    pub(crate) fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        if super::host_training_applies(&x) {
            return super::layer_norm_train(x, self.g.val(), self.b.val(), self.eps);
        }
        tmod::layer_norm(x, self.g.val(), Some(self.b.val()), self.eps)
    }
}

impl Named for LayerNorm {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.g, Layout::Plain);
        v.param(&join(prefix, "bias"), &mut self.b, Layout::Plain);
    }
}

/// Embedding table.
#[derive(Module, Debug)]
pub(crate) struct Embedding {
    pub(crate) w: Param<Tensor<2>>,
}

impl Embedding {
    pub(crate) fn new(n: usize, d: usize, device: &Device) -> Self {
        Self {
            w: normal([n, d], 1.0, device),
        }
    }
    /// idx: [B, L] -> [B, L, d]
    pub(crate) fn forward(&self, idx: Tensor<2, Int>) -> Tensor<3> {
        tmod::embedding(self.w.val(), idx)
    }
    /// The whole table: [n, d]
    pub(crate) fn table(&self) -> Tensor<2> {
        self.w.val()
    }
}

impl Named for Embedding {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.w, Layout::Plain);
    }
}
