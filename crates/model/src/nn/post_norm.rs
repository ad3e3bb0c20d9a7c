//! Model A's post-norm transformer layers (`nn.TransformerEncoderLayer` semantics).

use super::{BlockLocalAttn, Dropout, Ffn, LayerNorm, PackedAttn, by_row_chunks};
use crate::masks::LocalMask;
use crate::weights::{Named, ParamVisitor, join};
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Model A post-norm sublayer around torch MHA: `y = LN(q + MHA(q, kv))` (keys `sublayer.*`, `norm.*`).
#[derive(Module, Debug)]
pub(crate) struct PostNormAttn {
    pub(crate) sublayer: PackedAttn,
    pub(crate) norm: LayerNorm,
}

impl PostNormAttn {
    pub(crate) fn new(d: usize, heads: usize, device: &Device) -> Self {
        Self {
            sublayer: PackedAttn::new(d, heads, false, device),
            norm: LayerNorm::new(d, 1e-5, device),
        }
    }
    /// `drop` acts on the attention output before the residual (training only).
    /// q: [B, Lq, D], kv: [B, Lk, D], bias broadcastable to [B, H, Lq, Lk] -> [B, Lq, D]
    pub(crate) fn forward(
        &self,
        q: Tensor<3>,
        kv: Tensor<3>,
        bias: Option<Tensor<4>>,
        drop: Dropout,
    ) -> Tensor<3> {
        self.forward_with(q, kv, bias, false, drop)
    }

    /// As [`Self::forward`]; `exact_nan` keeps PyTorch's NaN for fully blocked rows.
    pub(crate) fn forward_with(
        &self,
        q: Tensor<3>,
        kv: Tensor<3>,
        bias: Option<Tensor<4>>,
        exact_nan: bool,
        drop: Dropout,
    ) -> Tensor<3> {
        // torch MHA's own attention dropout is 0 in the reference
        let a = self
            .sublayer
            .forward_with(q.clone(), kv, bias, exact_nan, Dropout::default());
        self.norm.forward(q + drop.apply(a))
    }

    /// Self-attention variant. x: [B, L, D] -> [B, L, D]
    pub(crate) fn forward_self(&self, x: Tensor<3>, drop: Dropout) -> Tensor<3> {
        let a = self
            .sublayer
            .forward_self(x.clone(), None, Dropout::default());
        self.norm.forward(x + drop.apply(a))
    }
}

impl Named for PostNormAttn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.sublayer.visit_named(&join(prefix, "sublayer"), v);
        self.norm.visit_named(&join(prefix, "norm"), v);
    }
}

/// Model A post-norm feed-forward sublayer: `y = LN(x + FFN(x))`.
#[derive(Module, Debug)]
pub(crate) struct PostNormFfn {
    pub(crate) sublayer: Ffn,
    pub(crate) norm: LayerNorm,
}

impl PostNormFfn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            sublayer: Ffn::new(d, inner, device),
            norm: LayerNorm::new(d, 1e-5, device),
        }
    }
    /// x: [B, L, D] -> [B, L, D]; `drop` acts on the sublayer output (training only).
    pub(crate) fn forward(&self, x: Tensor<3>, drop: Dropout) -> Tensor<3> {
        let f = by_row_chunks(x.clone(), |r| self.sublayer.forward(r));
        self.norm.forward(x + drop.apply(f))
    }
}

impl Named for PostNormFfn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.sublayer.visit_named(&join(prefix, "sublayer"), v);
        self.norm.visit_named(&join(prefix, "norm"), v);
    }
}

/// Model A attention + FFN post-norm layer (`TransformerEncoderLayer`: keys `attn.*`,
/// `feed_forward.*`). Used by the trajectory encoder (self-attention) and the local fusion
/// block (cross-attention).
#[derive(Module, Debug)]
pub(crate) struct PostNormLayer {
    pub(crate) attn: PostNormAttn,
    pub(crate) feed_forward: PostNormFfn,
}

impl PostNormLayer {
    pub(crate) fn new(d: usize, heads: usize, inner: usize, device: &Device) -> Self {
        Self {
            attn: PostNormAttn::new(d, heads, device),
            feed_forward: PostNormFfn::new(d, inner, device),
        }
    }
    /// q: [B, Lq, D], kv: [B, Lk, D] -> [B, Lq, D]; `drop` on both sublayer outputs.
    pub(crate) fn forward(&self, q: Tensor<3>, kv: Tensor<3>, drop: Dropout) -> Tensor<3> {
        self.feed_forward
            .forward(self.attn.forward(q, kv, None, drop), drop)
    }

    /// Self-attention variant. x: [B, L, D] -> [B, L, D]
    pub(crate) fn forward_self(&self, x: Tensor<3>, drop: Dropout) -> Tensor<3> {
        self.feed_forward
            .forward(self.attn.forward_self(x, drop), drop)
    }
}

impl Named for PostNormLayer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.attn.visit_named(&join(prefix, "attn"), v);
        self.feed_forward
            .visit_named(&join(prefix, "feed_forward"), v);
    }
}

/// One post-norm block-local transformer layer (`road_env_encoder.encoder.layers.i`).
#[derive(Module, Debug)]
pub(crate) struct LocalLayer {
    attention: BlockLocalAttn,
    attention_norm: LayerNorm,
    feed_forward: PostNormFfn,
}

impl LocalLayer {
    /// One layer of width `d`, window `window`, FFN width `ffn`.
    pub(crate) fn new(d: usize, window: usize, ffn: usize, device: &Device) -> Self {
        Self {
            attention: BlockLocalAttn::new(d, window, device),
            attention_norm: LayerNorm::new(d, 1e-5, device),
            feed_forward: PostNormFfn::new(d, ffn, device),
        }
    }

    /// x: [B, N, D], mask: [B, W, 1, 3w] -> [B, N, D]; `drop` on both sublayer outputs.
    pub(crate) fn forward(&self, x: Tensor<3>, mask: &LocalMask<4>, drop: Dropout) -> Tensor<3> {
        let a = self.attention.forward(x.clone(), mask);
        let x = self.attention_norm.forward(x + drop.apply(a));
        self.feed_forward.forward(x, drop)
    }
}

impl Named for LocalLayer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.attention
            .visit_named(&join(prefix, "attention.sublayer"), v);
        self.attention_norm
            .visit_named(&join(prefix, "attention.norm"), v);
        self.feed_forward
            .visit_named(&join(prefix, "feed_forward"), v);
    }
}
