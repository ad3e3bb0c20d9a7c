//! Multi-head attention, and the one place that picks its implementation: our f32 CPU
//! kernels ([`crate::host_attention`]; for training on the CPU, the packed attention's
//! differentiable op [`super::attention_grad`]), burn's fused kernel, or the decomposed
//! matmul/softmax form (autodiff elsewhere, dropout at inference, PyTorch's NaN).

use super::{Dropout, Linear, constant, host_training_applies, uniform};
use crate::host_attention::train::PackedHeads;
use crate::weights::{Layout, Named, ParamVisitor, join};
use burn::module::{Module, Param};
use burn::tensor::activation::softmax;
use burn::tensor::module as tmod;
use burn::tensor::ops::AttentionModuleOptions;
use burn::tensor::{Device, Tensor};

/// Split heads. x: [B, L, H*dh] -> [B, H, L, dh]
pub(crate) fn heads(x: Tensor<3>, h: usize) -> Tensor<4> {
    let [b, l, d] = x.dims();
    x.reshape([b, l, h, d / h]).swap_dims(1, 2)
}

/// Merge heads. x: [B, H, L, dh] -> [B, L, H*dh]
pub(crate) fn merge(x: Tensor<4>) -> Tensor<3> {
    let [b, h, l, dh] = x.dims();
    x.swap_dims(1, 2).reshape([b, l, h * dh])
}

/// Scaled dot-product attention with an optional additive bias, decomposed into
/// matmul/softmax (exact PyTorch semantics, including NaN for rows whose keys are all `-inf`);
/// `drop` acts on the attention weights (training only).
/// q: [B, H, Lq, dh], k/v: [B, H, Lk, dh], bias: broadcastable to [B, H, Lq, Lk] -> [B, H, Lq, dh]
pub(crate) fn sdpa_decomposed(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    bias: Option<Tensor<4>>,
    drop: Dropout,
) -> Tensor<4> {
    let dh = q.dims()[3];
    let scale = 1.0 / (dh as f32).sqrt();
    let mut s = q.mul_scalar(scale).matmul(k.swap_dims(2, 3));
    if let Some(b) = bias {
        s = s + b;
    }
    drop.apply(softmax(s, 3)).matmul(v)
}

/// Which implementation runs an attention-like op.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kernel {
    /// Our f32 CPU kernels ([`crate::host_attention`], [`crate::host_math`]).
    Host,
    /// burn's fused attention (GPUs, reduced precision).
    Fused,
    /// burn's generic matmul/softmax ops: autodiff, dropout, and PyTorch's NaN for rows whose
    /// keys are all blocked. The reference the other two are tested against.
    Decomposed,
}

/// The one dispatch rule of every attention, local attention and GEGLU in the crate: the
/// decomposed form under autodiff, with active dropout or when the caller needs `exact_nan`;
/// else our host kernels for f32 on the CPU; else burn's fused kernel.
pub(crate) fn kernel_for<const D: usize>(x: &Tensor<D>, drop: Dropout, exact_nan: bool) -> Kernel {
    if x.is_autodiff() || drop.active() || exact_nan {
        Kernel::Decomposed
    } else if crate::host_attention::applies(x) {
        Kernel::Host
    } else {
        Kernel::Fused
    }
}

/// Scaled dot-product attention by [`kernel_for`]. The fused and host kernels give 0 for rows
/// without any finite logit instead of NaN; callers that must reproduce PyTorch's NaN use
/// [`sdpa_decomposed`].
/// q: [B, H, Lq, dh], k/v: [B, H, Lk, dh], bias: broadcastable to [B, H, Lq, Lk] -> [B, H, Lq, dh]
/// `drop` acts on the attention weights (training only; forces the decomposed form).
pub(crate) fn sdpa(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    bias: Option<Tensor<4>>,
    drop: Dropout,
) -> Tensor<4> {
    match kernel_for(&q, drop, false) {
        Kernel::Decomposed => sdpa_decomposed(q, k, v, bias, drop),
        Kernel::Host => crate::host_attention::attention(q, k, v, bias),
        Kernel::Fused => tmod::attention(q, k, v, None, bias, AttentionModuleOptions::default()),
    }
}

/// Packed-projection multi-head attention: PyTorch `nn.MultiheadAttention` (keys `in_proj_weight`,
/// `in_proj_bias`, `out_proj.weight`, `out_proj.bias`) or HPTR `AttentionRPE` (keys
/// `in_proj_weight`, `in_proj_bias`, `out_proj_weight`, `out_proj_bias`).
#[derive(Module, Debug)]
pub(crate) struct PackedAttn {
    pub(crate) in_w: Param<Tensor<2>>,
    pub(crate) in_b: Param<Tensor<1>>,
    pub(crate) out: Linear,
    pub(crate) heads: usize,
    pub(crate) hptr_names: bool,
}

impl PackedAttn {
    pub(crate) fn new(d: usize, heads: usize, hptr_names: bool, device: &Device) -> Self {
        let bound = (6.0 / (4.0 * d as f64)).sqrt();
        Self {
            in_w: uniform([d, 3 * d], bound, device),
            in_b: constant([3 * d], 0.0, device),
            out: Linear {
                w: uniform([d, d], (3.0 / d as f64).sqrt(), device),
                b: Some(constant([d], 0.0, device)),
            },
            heads,
            hptr_names,
        }
    }

    fn proj(&self, x: Tensor<3>, from: usize, to: usize) -> Tensor<3> {
        let d = self.in_w.dims()[0];
        let w = self.in_w.val().slice([0..d, from..to]);
        let b = self.in_b.val().narrow(0, from, to - from);
        super::linear(x, w, Some(b))
    }

    /// Self-attention with one packed projection; `drop` on the attention weights.
    /// x: [B, L, D] -> [B, L, D]
    pub(crate) fn forward_self(
        &self,
        x: Tensor<3>,
        bias: Option<Tensor<4>>,
        drop: Dropout,
    ) -> Tensor<3> {
        let qkv = super::linear(x, self.in_w.val(), Some(self.in_b.val()));
        let h = self.heads;
        let d = self.in_w.dims()[0];
        if host_training_applies(&qkv) {
            let at = PackedHeads::self_attention(d, h);
            let o = super::attention_grad::packed_attention(qkv, None, at, bias, drop);
            return self.out.forward(o);
        }
        if kernel_for(&qkv, drop, false) == Kernel::Host {
            let o =
                crate::host_attention::packed_attention(qkv, None, [0, d, 2 * d], h, d / h, bias);
            return self.out.forward(o);
        }
        let qkv = qkv.chunk(3, 2);
        let o = sdpa(
            heads(qkv[0].clone(), h),
            heads(qkv[1].clone(), h),
            heads(qkv[2].clone(), h),
            bias,
            drop,
        );
        self.out.forward(merge(o))
    }

    /// Attention of queries `xq` over keys/values `xkv`; `bias` broadcastable to [B, H, Lq, Lk];
    /// `drop` on the attention weights.
    /// xq: [B, Lq, D], xkv: [B, Lk, D] -> [B, Lq, D]
    pub(crate) fn forward(
        &self,
        xq: Tensor<3>,
        xkv: Tensor<3>,
        bias: Option<Tensor<4>>,
        drop: Dropout,
    ) -> Tensor<3> {
        self.forward_with(xq, xkv, bias, false, drop)
    }

    /// As [`Self::forward`]; `exact_nan` keeps PyTorch's NaN for fully blocked rows.
    pub(crate) fn forward_with(
        &self,
        xq: Tensor<3>,
        xkv: Tensor<3>,
        bias: Option<Tensor<4>>,
        exact_nan: bool,
        drop: Dropout,
    ) -> Tensor<3> {
        let d = self.in_w.dims()[0];
        let q = self.proj(xq, 0, d);
        let kv = self.proj(xkv, d, 3 * d);
        if !exact_nan && host_training_applies(&q) {
            let at = PackedHeads::cross_attention(d, self.heads);
            let o = super::attention_grad::packed_attention(q, Some(kv), at, bias, drop);
            return self.out.forward(o);
        }
        let kernel = kernel_for(&q, drop, exact_nan);
        if kernel == Kernel::Host {
            let (h, cols) = (self.heads, [0, 0, d]);
            let o = crate::host_attention::packed_attention(q, Some(kv), cols, h, d / h, bias);
            return self.out.forward(o);
        }
        let kv = kv.chunk(2, 2);
        let f = if kernel == Kernel::Decomposed {
            sdpa_decomposed
        } else {
            sdpa
        };
        let o = f(
            heads(q, self.heads),
            heads(kv[0].clone(), self.heads),
            heads(kv[1].clone(), self.heads),
            bias,
            drop,
        );
        self.out.forward(merge(o))
    }
}

impl Named for PackedAttn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(
            &join(prefix, "in_proj_weight"),
            &mut self.in_w,
            Layout::Transposed,
        );
        v.param(&join(prefix, "in_proj_bias"), &mut self.in_b, Layout::Plain);
        if self.hptr_names {
            v.param(
                &join(prefix, "out_proj_weight"),
                &mut self.out.w,
                Layout::Transposed,
            );
            if let Some(b) = &mut self.out.b {
                v.param(&join(prefix, "out_proj_bias"), b, Layout::Plain);
            }
        } else {
            self.out.visit_named(&join(prefix, "out_proj"), v);
        }
    }
}
