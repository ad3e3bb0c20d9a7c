//! Local attention: model A's block-local attention and model B's rotary `LocalMHA`.

use super::{
    BlockLocalSpec, Dropout, Kernel, LayerNorm, Linear, LocalMhaSpec, from_host, heads,
    host_training_applies, kernel_for, merge,
};
use crate::masks::LocalMask;
use crate::weights::{Named, ParamVisitor, join};
use burn::module::Module;
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

/// Drop the padding tokens [`pad_tokens`] added. x: [B, N', D] -> [B, n, D]
fn unpad(x: Tensor<3>, n: usize) -> Tensor<3> {
    let [b, padded, d] = x.dims();
    if padded == n {
        x
    } else {
        x.slice([0..b, 0..n, 0..d])
    }
}

/// Bring `x` into windows and concatenate each window with its two neighbours, filling the
/// out-of-range neighbours with `pad` (local-attention's `look_around`).
/// x: [B, W, S, C] -> [B, W, 3S, C]
pub(crate) fn look_around(x: Tensor<4>, pad: f32) -> Tensor<4> {
    let [b, w, s, c] = x.dims();
    let device = x.device();
    let fill = Tensor::<4>::full([b, 1, s, c], pad, &device);
    let padded = Tensor::cat(vec![fill.clone(), x, fill], 1);
    Tensor::cat(
        vec![
            padded.clone().slice([0..b, 0..w, 0..s, 0..c]),
            padded.clone().slice([0..b, 1..w + 1, 0..s, 0..c]),
            padded.slice([0..b, 2..w + 2, 0..s, 0..c]),
        ],
        2,
    )
}

/// Zero-pad the token axis to a multiple of `window`. x: [B, N, D] -> [B, ceil(N/w)*w, D]
pub(crate) fn pad_tokens(x: Tensor<3>, window: usize) -> Tensor<3> {
    let [b, n, d] = x.dims();
    let padded = n.div_ceil(window) * window;
    if padded == n {
        return x;
    }
    let z = Tensor::<3>::zeros([b, padded - n, d], &x.device());
    Tensor::cat(vec![x, z], 1)
}

/// Model A's block-local attention (local-attention 1.8.6 used directly): one head of width
/// D, windows of `window`, each query attends to its own and both neighbouring windows.
#[derive(Module, Debug)]
pub(crate) struct BlockLocalAttn {
    pub(crate) to_q: Linear,
    pub(crate) to_k: Linear,
    pub(crate) to_v: Linear,
    pub(crate) window: usize,
}

impl BlockLocalAttn {
    pub(crate) fn new(d: usize, window: usize, device: &Device) -> Self {
        Self {
            to_q: Linear::new(d, d, true, device),
            to_k: Linear::new(d, d, true, device),
            to_v: Linear::new(d, d, true, device),
            window,
        }
    }

    /// x: [B, N, D], mask: [B, W, 1, 3*window] (W = ceil(N/window)) -> [B, N, D]
    pub(crate) fn forward(&self, x: Tensor<3>, mask: &LocalMask<4>) -> Tensor<3> {
        let [b, n, d] = x.dims();
        let s = self.window;
        let xp = pad_tokens(x, s);
        let np = xp.dims()[1];
        let w = np / s;
        if host_training_applies(&xp) {
            let out = super::attention_grad::block_local_attention(
                self.to_q.forward(xp.clone()),
                self.to_k.forward(xp.clone()),
                self.to_v.forward(xp),
                mask.bias.clone(),
                BlockLocalSpec {
                    window: s,
                    pad: -1.0,
                },
            );
            return unpad(out, n);
        }
        if kernel_for(&xp, Dropout::default(), false) == Kernel::Host {
            let out = crate::host_attention::block_local_attention(
                self.to_q.forward(xp.clone()),
                self.to_k.forward(xp.clone()),
                self.to_v.forward(xp),
                mask.bias.clone(),
                s,
                -1.0,
            );
            return unpad(out, n);
        }
        let q = self.to_q.forward(xp.clone()).reshape([b, w, s, d]);
        let k = look_around(self.to_k.forward(xp.clone()).reshape([b, w, s, d]), -1.0);
        let v = look_around(self.to_v.forward(xp).reshape([b, w, s, d]), -1.0);
        let scale = 1.0 / (d as f32).sqrt();
        let sim =
            q.mul_scalar(scale).matmul(k.swap_dims(2, 3)) * mask.keep.clone() + mask.bias.clone();
        let out = softmax(sim, 3).matmul(v).reshape([b, np, d]);
        unpad(out, n)
    }
}

impl Named for BlockLocalAttn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.to_q.visit_named(&join(prefix, "to_q"), v);
        self.to_k.visit_named(&join(prefix, "to_k"), v);
        self.to_v.visit_named(&join(prefix, "to_v"), v);
    }
}

/// `rotate_half`: x = [x1 | x2] -> [-x2 | x1] on the last axis.
pub(crate) fn rotate_half<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let halves = x.chunk(2, D - 1);
    let (x1, x2) = (halves[0].clone(), halves[1].clone());
    Tensor::cat(vec![x2.neg(), x1], D - 1)
}

/// Model B's `LocalMHA` (local-attention 1.9.0): pre-LayerNorm, packed bias-free qkv, `heads`
/// heads, exact window ±`window`, rotary embedding with window-local positions (keys 0..3w-1,
/// queries 2w..3w-1, the library's offset), bias-free output projection.
#[derive(Module, Debug)]
pub(crate) struct LocalMha {
    pub(crate) norm: LayerNorm,
    pub(crate) to_qkv: Linear,
    pub(crate) to_out: Linear,
    #[module(skip)]
    pub(crate) inv_freq: Vec<f32>,
    pub(crate) heads: usize,
    pub(crate) window: usize,
}

impl LocalMha {
    pub(crate) fn new(d: usize, heads: usize, window: usize, device: &Device) -> Self {
        let dh = d / heads;
        let inv_freq = (0..dh / 2)
            .map(|i| 10000f32.powf(-(2.0 * i as f32) / dh as f32))
            .collect();
        Self {
            norm: LayerNorm::new(d, 1e-5, device),
            to_qkv: Linear::new(d, 3 * d, false, device),
            to_out: Linear::new(d, d, false, device),
            inv_freq,
            heads,
            window,
        }
    }

    /// (cos, sin) tables for positions 0..3w: [3w, dh] each.
    fn rope_tables(&self, device: &Device) -> (Tensor<4>, Tensor<4>) {
        let inv = &self.inv_freq;
        let half = inv.len();
        let n = 3 * self.window;
        let mut cos = Vec::with_capacity(n * 2 * half);
        let mut sin = Vec::with_capacity(n * 2 * half);
        for t in 0..n {
            for _ in 0..2 {
                for f in inv.iter() {
                    let a = t as f32 * f;
                    cos.push(a.cos());
                    sin.push(a.sin());
                }
            }
        }
        (
            from_host(cos, [1, 1, n, 2 * half], device),
            from_host(sin, [1, 1, n, 2 * half], device),
        )
    }

    /// x: [B, N, D], mask: [B, 1, W, window, 3*window] -> [B, N, D] (the residual is added by the caller)
    pub(crate) fn forward(&self, x: Tensor<3>, mask: &LocalMask<5>) -> Tensor<3> {
        let [b, n, d] = x.dims();
        let h = self.heads;
        let dh = d / h;
        let s = self.window;
        let device = x.device();
        let xp = pad_tokens(self.norm.forward(x), s);
        let np = xp.dims()[1];
        let w = np / s;
        if host_training_applies(&xp) {
            let spec = LocalMhaSpec {
                heads: h,
                window: s,
                pad: -1.0,
                inv_freq: self.inv_freq.as_slice().into(),
            };
            let qkv = self.to_qkv.forward(xp);
            let out = super::attention_grad::local_mha_attention(qkv, mask.bias.clone(), spec);
            let out = unpad(out, n);
            return self.to_out.forward(out);
        }
        if kernel_for(&xp, Dropout::default(), false) == Kernel::Host {
            let out = crate::host_attention::local_mha_attention(
                self.to_qkv.forward(xp),
                mask.bias.clone(),
                h,
                s,
                &self.inv_freq,
                -1.0,
            );
            let out = unpad(out, n);
            return self.to_out.forward(out);
        }
        let qkv = self.to_qkv.forward(xp).chunk(3, 2);
        let split = |t: Tensor<3>| heads(t, h).reshape([b * h, w, s, dh]);
        let q = split(qkv[0].clone()).mul_scalar(1.0 / (dh as f32).sqrt());
        let k = look_around(split(qkv[1].clone()), -1.0);
        let v = look_around(split(qkv[2].clone()), -1.0);
        let (cos, sin) = self.rope_tables(&device);
        let k = k.clone() * cos.clone() + rotate_half(k) * sin.clone();
        let cq = cos.slice([0..1, 0..1, 2 * s..3 * s, 0..dh]);
        let sq = sin.slice([0..1, 0..1, 2 * s..3 * s, 0..dh]);
        let q = q.clone() * cq + rotate_half(q) * sq;
        let sim = q.matmul(k.swap_dims(2, 3)).reshape([b, h, w, s, 3 * s]) * mask.keep.clone()
            + mask.bias.clone();
        let attn = softmax(sim, 4).reshape([b * h, w, s, 3 * s]);
        let out = attn.matmul(v).reshape([b, h, np, dh]);
        let out = merge(out);
        let out = unpad(out, n);
        self.to_out.forward(out)
    }
}

impl Named for LocalMha {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.norm.visit_named(&join(prefix, "norm"), v);
        self.to_qkv.visit_named(&join(prefix, "to_qkv"), v);
        self.to_out.visit_named(&join(prefix, "to_out"), v);
        let n = self.inv_freq.len();
        v.buffer(
            &join(prefix, "attn_fn.rel_pos.inv_freq"),
            &[n],
            &mut self.inv_freq,
        );
    }
}
