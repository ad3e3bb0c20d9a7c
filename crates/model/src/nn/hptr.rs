//! HPTR's pre-norm cross-attention layer and MLP (model B).

use super::{Dropout, LayerNorm, Linear, PackedAttn};
use crate::masks::HptrMask;
use crate::weights::{Named, ParamVisitor, join};
use burn::module::Module;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// One HPTR `TransformerCrossAttention` layer in its pre-norm form.
#[derive(Module, Debug)]
pub(crate) struct HptrLayer {
    pub(crate) attn_src: Option<PackedAttn>,
    pub(crate) norm_src: Option<LayerNorm>,
    pub(crate) norm1: LayerNorm,
    pub(crate) norm_tgt: LayerNorm,
    pub(crate) attn: PackedAttn,
    pub(crate) linear1: Linear,
    pub(crate) linear2: Linear,
    pub(crate) norm2: LayerNorm,
}

impl HptrLayer {
    pub(crate) fn new(
        d: usize,
        heads: usize,
        inner: usize,
        decoder_self_attn: bool,
        device: &Device,
    ) -> Self {
        Self {
            attn_src: decoder_self_attn.then(|| PackedAttn::new(d, heads, true, device)),
            norm_src: decoder_self_attn.then(|| LayerNorm::new(d, 1e-5, device)),
            norm1: LayerNorm::new(d, 1e-5, device),
            norm_tgt: LayerNorm::new(d, 1e-5, device),
            attn: PackedAttn::new(d, heads, true, device),
            linear1: Linear::new(d, inner, true, device),
            linear2: Linear::new(inner, d, true, device),
            norm2: LayerNorm::new(d, 1e-5, device),
        }
    }

    /// src: [B, Ls, D], tgt: [B, Lt, D], tgt_mask over Lt, src_keep: [B, Ls, 1] (1 = valid row)
    /// -> [B, Ls, D]. `drop` acts on the attention weights, the attention outputs and both FFN
    /// stages (training only).
    pub(crate) fn forward(
        &self,
        mut src: Tensor<3>,
        tgt: Tensor<3>,
        tgt_mask: Option<&HptrMask>,
        src_keep: Option<&Tensor<3>>,
        drop: Dropout,
    ) -> Tensor<3> {
        if let (Some(a), Some(n)) = (&self.attn_src, &self.norm_src) {
            let s = n.forward(src.clone());
            src = src + drop.apply(a.forward_self(s, None, drop));
        }
        let q = self.norm1.forward(src.clone());
        let kv = self.norm_tgt.forward(tgt);
        let mut a = self
            .attn
            .forward(q, kv, tgt_mask.map(|m| m.bias.clone()), drop);
        if let Some(m) = tgt_mask {
            a = a * m.any.clone();
        }
        src = src + drop.apply(a);
        let h = drop.apply(relu(self.linear1.forward(self.norm2.forward(src.clone()))));
        let f = self.linear2.forward(h);
        src = src + drop.apply(f);
        if let Some(keep) = src_keep {
            src = src * keep.clone();
        }
        src
    }
}

impl Named for HptrLayer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        if let Some(a) = &mut self.attn_src {
            a.visit_named(&join(prefix, "attn_src"), v);
        }
        if let Some(n) = &mut self.norm_src {
            n.visit_named(&join(prefix, "norm_src"), v);
        }
        self.norm1.visit_named(&join(prefix, "norm1"), v);
        self.norm_tgt.visit_named(&join(prefix, "norm_tgt"), v);
        self.attn.visit_named(&join(prefix, "attn"), v);
        self.linear1.visit_named(&join(prefix, "linear1"), v);
        self.linear2.visit_named(&join(prefix, "linear2"), v);
        self.norm2.visit_named(&join(prefix, "norm2"), v);
    }
}

/// HPTR MLP (`fc_layers.{0,2,4,...}`): Linear-ReLU-...-Linear, then invalid rows zeroed, then
/// an optional final ReLU.
#[derive(Module, Debug)]
pub(crate) struct HptrMlp {
    pub(crate) layers: Vec<Linear>,
    pub(crate) end_relu: bool,
}

impl HptrMlp {
    pub(crate) fn new(dims: &[usize], end_relu: bool, device: &Device) -> Self {
        Self {
            layers: dims
                .windows(2)
                .map(|w| Linear::new(w[0], w[1], true, device))
                .collect(),
            end_relu,
        }
    }
    /// x: [..., in], keep: broadcastable [..., 1] (1 = valid) -> [..., out]
    pub(crate) fn forward<const D: usize>(
        &self,
        x: Tensor<D>,
        keep: Option<Tensor<D>>,
    ) -> Tensor<D> {
        let mut h = x;
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(h);
            if i + 1 < n {
                h = relu(h);
            }
        }
        if let Some(k) = keep {
            h = h * k;
        }
        if self.end_relu { relu(h) } else { h }
    }
}

impl Named for HptrMlp {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        for (i, l) in self.layers.iter_mut().enumerate() {
            l.visit_named(&join(prefix, &format!("fc_layers.{}", 2 * i)), v);
        }
    }
}
