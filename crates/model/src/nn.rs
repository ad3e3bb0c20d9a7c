//! Building blocks shared by both variants, each written once.
//!
//! Shapes use `B` = batch rows, `L`/`N` = tokens, `D` = model width (128), `H` = heads,
//! `W` = number of attention windows. All attention masks are precomputed additive biases
//! (0 = attend, [`crate::masks::LOCAL_MASK_VALUE`] = blocked in local attention (finite in every
//! float dtype; the reference fills `-f32::MAX`), `-inf` = blocked the way
//! PyTorch / HPTR fill), built on the host from plain boolean masks by [`crate::masks`].

use burn::module::{Module, Param};
use burn::tensor::activation::{gelu, relu, softmax};
use burn::tensor::module as tmod;
use burn::tensor::ops::AttentionModuleOptions;
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};

use crate::masks::LocalMask;
use crate::weights::{Layout, Named, ParamVisitor, join};

pub(crate) fn uniform<const D: usize>(
    shape: [usize; D],
    bound: f64,
    device: &Device,
) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::random(
        shape,
        Distribution::Uniform(-bound, bound),
        device,
    ))
}

pub(crate) fn normal<const D: usize>(
    shape: [usize; D],
    std: f64,
    device: &Device,
) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::random(
        shape,
        Distribution::Normal(0.0, std),
        device,
    ))
}

pub(crate) fn constant<const D: usize>(
    shape: [usize; D],
    value: f32,
    device: &Device,
) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::full(shape, value, device))
}

/// A float tensor from host values.
pub(crate) fn host<const D: usize>(
    values: Vec<f32>,
    shape: [usize; D],
    device: &Device,
) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// An int tensor from host values.
pub(crate) fn host_int<const D: usize>(
    values: Vec<i64>,
    shape: [usize; D],
    device: &Device,
) -> Tensor<D, Int> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Linear layer, PyTorch `nn.Linear` semantics (weight kept as `[in, out]`).
#[derive(Module, Debug)]
pub(crate) struct Lin {
    pub(crate) w: Param<Tensor<2>>,
    pub(crate) b: Option<Param<Tensor<1>>>,
}

impl Lin {
    pub(crate) fn new(d_in: usize, d_out: usize, bias: bool, device: &Device) -> Self {
        let bound = 1.0 / (d_in as f64).sqrt();
        Self {
            w: uniform([d_in, d_out], bound, device),
            b: bias.then(|| uniform([d_out], bound, device)),
        }
    }
    /// x: [..., in] -> [..., out]
    pub(crate) fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        tmod::linear(x, self.w.val(), self.b.as_ref().map(|b| b.val()))
    }
}

impl Named for Lin {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.w, Layout::Transposed);
        if let Some(b) = &mut self.b {
            v.param(&join(prefix, "bias"), b, Layout::Plain);
        }
    }
}

/// LayerNorm over the last dimension.
#[derive(Module, Debug)]
pub(crate) struct Norm {
    pub(crate) g: Param<Tensor<1>>,
    pub(crate) b: Param<Tensor<1>>,
    pub(crate) eps: f64,
}

impl Norm {
    pub(crate) fn new(d: usize, eps: f64, device: &Device) -> Self {
        Self {
            g: constant([d], 1.0, device),
            b: constant([d], 0.0, device),
            eps,
        }
    }
    /// x: [..., D] -> [..., D]
    pub(crate) fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        tmod::layer_norm(x, self.g.val(), Some(self.b.val()), self.eps)
    }
}

impl Named for Norm {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.g, Layout::Plain);
        v.param(&join(prefix, "bias"), &mut self.b, Layout::Plain);
    }
}

/// Embedding table.
#[derive(Module, Debug)]
pub(crate) struct Emb {
    pub(crate) w: Param<Tensor<2>>,
}

impl Emb {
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

impl Named for Emb {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        v.param(&join(prefix, "weight"), &mut self.w, Layout::Plain);
    }
}

/// Dropout of one forward pass: rate 0 (the inference default) is the identity.
///
/// Active only in the training forwards (`forward_train`), never in inference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Dropout {
    p: f64,
}

impl Dropout {
    /// Dropout with drop probability `p` (clamped to [0, 1]).
    pub(crate) fn new(p: f64) -> Self {
        Self {
            p: p.clamp(0.0, 1.0),
        }
    }

    /// Whether this dropout changes anything.
    pub(crate) fn active(self) -> bool {
        self.p > 0.0
    }

    /// Zero each element with probability p and scale the kept ones by 1/(1-p).
    /// x: any shape -> same shape
    pub(crate) fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        if !self.active() {
            return x;
        }
        if self.p >= 1.0 {
            return x.zeros_like();
        }
        let keep = 1.0 - self.p;
        let m = x.random_like(Distribution::Bernoulli(keep));
        x * m.div_scalar(keep)
    }
}

/// Split heads. x: [B, L, H*dh] -> [B, H, L, dh]
fn heads(x: Tensor<3>, h: usize) -> Tensor<4> {
    let [b, l, d] = x.dims();
    x.reshape([b, l, h, d / h]).swap_dims(1, 2)
}

/// Merge heads. x: [B, H, L, dh] -> [B, L, H*dh]
fn merge(x: Tensor<4>) -> Tensor<3> {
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

/// Scaled dot-product attention: outside autodiff our CPU kernel for f32 on the CPU
/// ([`crate::host_attention`]) or burn's fused kernel (GPUs, reduced precision), the decomposed
/// form under autodiff. Rows without any finite logit give 0 (fused) instead of NaN, so callers
/// that must reproduce PyTorch's NaN use [`sdpa_decomposed`].
/// q: [B, H, Lq, dh], k/v: [B, H, Lk, dh], bias: broadcastable to [B, H, Lq, Lk] -> [B, H, Lq, dh]
/// `drop` acts on the attention weights (training only; forces the decomposed form).
pub(crate) fn sdpa(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    bias: Option<Tensor<4>>,
    drop: Dropout,
) -> Tensor<4> {
    if q.is_autodiff() || drop.active() {
        return sdpa_decomposed(q, k, v, bias, drop);
    }
    if crate::host_attention::applies(&q) {
        return crate::host_attention::attention(q, k, v, bias);
    }
    tmod::attention(q, k, v, None, bias, AttentionModuleOptions::default())
}

/// Packed-projection multi-head attention: PyTorch `nn.MultiheadAttention` (keys `in_proj_weight`,
/// `in_proj_bias`, `out_proj.weight`, `out_proj.bias`) or HPTR `AttentionRPE` (keys
/// `in_proj_weight`, `in_proj_bias`, `out_proj_weight`, `out_proj_bias`).
#[derive(Module, Debug)]
pub(crate) struct PackedAttn {
    pub(crate) in_w: Param<Tensor<2>>,
    pub(crate) in_b: Param<Tensor<1>>,
    pub(crate) out: Lin,
    pub(crate) heads: usize,
    pub(crate) hptr_names: bool,
}

impl PackedAttn {
    pub(crate) fn new(d: usize, heads: usize, hptr_names: bool, device: &Device) -> Self {
        let bound = (6.0 / (4.0 * d as f64)).sqrt();
        Self {
            in_w: uniform([d, 3 * d], bound, device),
            in_b: constant([3 * d], 0.0, device),
            out: Lin {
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
        tmod::linear(x, w, Some(b))
    }

    /// Self-attention with one packed projection; `drop` on the attention weights.
    /// x: [B, L, D] -> [B, L, D]
    pub(crate) fn forward_self(
        &self,
        x: Tensor<3>,
        bias: Option<Tensor<4>>,
        drop: Dropout,
    ) -> Tensor<3> {
        let qkv = tmod::linear(x, self.in_w.val(), Some(self.in_b.val()));
        let h = self.heads;
        if crate::host_attention::applies(&qkv) && !drop.active() {
            let d = self.in_w.dims()[0];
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
        if crate::host_attention::applies(&q) && !exact_nan && !drop.active() {
            let (h, cols) = (self.heads, [0, 0, d]);
            let o = crate::host_attention::packed_attention(q, Some(kv), cols, h, d / h, bias);
            return self.out.forward(o);
        }
        let kv = kv.chunk(2, 2);
        let f = if exact_nan { sdpa_decomposed } else { sdpa };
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
    pub(crate) to_q: Lin,
    pub(crate) to_k: Lin,
    pub(crate) to_v: Lin,
    pub(crate) window: usize,
}

impl BlockLocalAttn {
    pub(crate) fn new(d: usize, window: usize, device: &Device) -> Self {
        Self {
            to_q: Lin::new(d, d, true, device),
            to_k: Lin::new(d, d, true, device),
            to_v: Lin::new(d, d, true, device),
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
        if crate::host_attention::applies(&xp) {
            let out = crate::host_attention::block_local_attention(
                self.to_q.forward(xp.clone()),
                self.to_k.forward(xp.clone()),
                self.to_v.forward(xp),
                mask.bias.clone(),
                s,
                -1.0,
            );
            return if np == n {
                out
            } else {
                out.slice([0..b, 0..n, 0..d])
            };
        }
        let q = self.to_q.forward(xp.clone()).reshape([b, w, s, d]);
        let k = look_around(self.to_k.forward(xp.clone()).reshape([b, w, s, d]), -1.0);
        let v = look_around(self.to_v.forward(xp).reshape([b, w, s, d]), -1.0);
        let scale = 1.0 / (d as f32).sqrt();
        let sim =
            q.mul_scalar(scale).matmul(k.swap_dims(2, 3)) * mask.keep.clone() + mask.bias.clone();
        let out = softmax(sim, 3).matmul(v).reshape([b, np, d]);
        if np == n {
            out
        } else {
            out.slice([0..b, 0..n, 0..d])
        }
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
fn rotate_half<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let halves = x.chunk(2, D - 1);
    let (x1, x2) = (halves[0].clone(), halves[1].clone());
    Tensor::cat(vec![x2.neg(), x1], D - 1)
}

/// Model B's `LocalMHA` (local-attention 1.9.0): pre-LayerNorm, packed bias-free qkv, `heads`
/// heads, exact window ±`window`, rotary embedding with window-local positions (keys 0..3w-1,
/// queries 2w..3w-1, the library's offset), bias-free output projection.
#[derive(Module, Debug)]
pub(crate) struct LocalMha {
    pub(crate) norm: Norm,
    pub(crate) to_qkv: Lin,
    pub(crate) to_out: Lin,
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
            norm: Norm::new(d, 1e-5, device),
            to_qkv: Lin::new(d, 3 * d, false, device),
            to_out: Lin::new(d, d, false, device),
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
            host(cos, [1, 1, n, 2 * half], device),
            host(sin, [1, 1, n, 2 * half], device),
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
        if crate::host_attention::applies(&xp) {
            let out = crate::host_attention::local_mha_attention(
                self.to_qkv.forward(xp),
                mask.bias.clone(),
                h,
                s,
                &self.inv_freq,
                -1.0,
            );
            let out = if np == n {
                out
            } else {
                out.slice([0..b, 0..n, 0..d])
            };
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
        let out = if np == n {
            out
        } else {
            out.slice([0..b, 0..n, 0..d])
        };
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

/// GEGLU feed-forward: LN -> Linear(D -> 2F, no bias) -> x * GELU(gate) -> Linear(F -> D, no bias).
/// Reference keys `0` (norm), `1` (first linear), `4` (second linear).
#[derive(Module, Debug)]
pub(crate) struct GegluFfn {
    pub(crate) norm: Norm,
    pub(crate) l1: Lin,
    pub(crate) l2: Lin,
}

impl GegluFfn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            norm: Norm::new(d, 1e-5, device),
            l1: Lin::new(d, 2 * inner, false, device),
            l2: Lin::new(inner, d, false, device),
        }
    }
    /// x: [B, N, D] -> [B, N, D] (the residual is added by the caller). `drop` acts after the
    /// gating (training only).
    pub(crate) fn forward(&self, x: Tensor<3>, drop: Dropout) -> Tensor<3> {
        let x = self.norm.forward(x);
        // The two halves of the first projection as separate (strided) weight views, so both
        // products come out contiguous and GELU / the gating product run in place.
        let w = self.l1.w.val();
        let [d, two_f] = w.dims();
        let f = two_f / 2;
        let wx = w.clone().slice([0..d, 0..f]);
        let wg = w.slice([0..d, f..two_f]);
        by_row_chunks(x, |x| {
            let a = tmod::linear(x.clone(), wx.clone(), None);
            let g = tmod::linear(x, wg.clone(), None);
            let gated = if crate::host_attention::applies(&a) && !drop.active() {
                let (dims, device) = (a.dims(), a.device());
                let mut av = crate::to_vec(a);
                crate::host_math::geglu_in_place(&mut av, &crate::to_vec(g));
                Tensor::<2>::from_data(TensorData::new(av, dims), &device)
            } else {
                drop.apply(a * gelu(g))
            };
            self.l2.forward(gated)
        })
    }
}

impl Named for GegluFfn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.norm.visit_named(&join(prefix, "0"), v);
        self.l1.visit_named(&join(prefix, "1"), v);
        self.l2.visit_named(&join(prefix, "4"), v);
    }
}

/// vit-pytorch CrossTransformer attention of one cls token over `[LN(cls); patches]`.
#[derive(Module, Debug)]
pub(crate) struct CrossAttn {
    pub(crate) norm: Norm,
    pub(crate) to_q: Lin,
    pub(crate) to_kv: Lin,
    pub(crate) to_out: Lin,
    pub(crate) heads: usize,
}

impl CrossAttn {
    pub(crate) fn new(d: usize, heads: usize, device: &Device) -> Self {
        Self {
            norm: Norm::new(d, 1e-5, device),
            to_q: Lin::new(d, d, false, device),
            to_kv: Lin::new(d, 2 * d, false, device),
            to_out: Lin::new(d, d, true, device),
            heads,
        }
    }
    /// `drop` acts on the attention weights and on the output projection (training only).
    /// cls: [B, 1, D], patches: [B, P, D] -> updated cls [B, 1, D] (residual included)
    pub(crate) fn forward(&self, cls: Tensor<3>, patches: Tensor<3>, drop: Dropout) -> Tensor<3> {
        let n = self.norm.forward(cls.clone());
        let ctx = Tensor::cat(vec![n.clone(), patches], 1);
        let q = self.to_q.forward(n);
        let kv = self.to_kv.forward(ctx).chunk(2, 2);
        let o = sdpa(
            heads(q, self.heads),
            heads(kv[0].clone(), self.heads),
            heads(kv[1].clone(), self.heads),
            None,
            drop,
        );
        drop.apply(self.to_out.forward(merge(o))) + cls
    }
}

/// vit-pytorch `CrossTransformer` (both variants). `prenorm_wrapper` selects the 1.2.0 key
/// layout (`fn.norm` + `fn.fn.to_q`, model A) or the 1.6.5 one (`fn.norm` + `fn.to_q`, model B).
#[derive(Module, Debug)]
pub(crate) struct CrossTransformer {
    pub(crate) sm: Vec<CrossAttn>,
    pub(crate) lg: Vec<CrossAttn>,
    pub(crate) prenorm_wrapper: bool,
}

impl CrossTransformer {
    pub(crate) fn new(
        d: usize,
        depth: usize,
        heads: usize,
        prenorm_wrapper: bool,
        device: &Device,
    ) -> Self {
        Self {
            sm: (0..depth)
                .map(|_| CrossAttn::new(d, heads, device))
                .collect(),
            lg: (0..depth)
                .map(|_| CrossAttn::new(d, heads, device))
                .collect(),
            prenorm_wrapper,
        }
    }
    /// small: [B, 1+S, D], large: [B, 1+L, D] -> (small', large') with only the cls tokens updated
    pub(crate) fn forward(
        &self,
        small: Tensor<3>,
        large: Tensor<3>,
        drop: Dropout,
    ) -> (Tensor<3>, Tensor<3>) {
        let [b, ns, d] = small.dims();
        let nl = large.dims()[1];
        let mut s_cls = small.clone().slice([0..b, 0..1, 0..d]);
        let s_patch = small.slice([0..b, 1..ns, 0..d]);
        let mut l_cls = large.clone().slice([0..b, 0..1, 0..d]);
        let l_patch = large.slice([0..b, 1..nl, 0..d]);
        for (sm, lg) in self.sm.iter().zip(&self.lg) {
            s_cls = sm.forward(s_cls, l_patch.clone(), drop);
            l_cls = lg.forward(l_cls, s_patch.clone(), drop);
        }
        (
            Tensor::cat(vec![s_cls, s_patch], 1),
            Tensor::cat(vec![l_cls, l_patch], 1),
        )
    }
}

impl Named for CrossTransformer {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        let wrap = self.prenorm_wrapper;
        for (i, (sm, lg)) in self.sm.iter_mut().zip(self.lg.iter_mut()).enumerate() {
            for (j, a) in [(0, sm), (1, lg)] {
                let base = join(prefix, &format!("layers.{i}.{j}.fn"));
                a.norm.visit_named(&join(&base, "norm"), v);
                let inner = if wrap {
                    join(&base, "fn")
                } else {
                    base.clone()
                };
                a.to_q.visit_named(&join(&inner, "to_q"), v);
                a.to_kv.visit_named(&join(&inner, "to_kv"), v);
                a.to_out.visit_named(&join(&inner, "to_out.0"), v);
            }
        }
    }
}

/// Two-layer feed-forward with ReLU (`Sequential(Linear, ReLU, Linear)`, keys `0`, `2`).
#[derive(Module, Debug)]
pub(crate) struct Ffn {
    pub(crate) l1: Lin,
    pub(crate) l2: Lin,
}

impl Ffn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            l1: Lin::new(d, inner, true, device),
            l2: Lin::new(inner, d, true, device),
        }
    }
    /// x: [..., D] -> [..., D]
    pub(crate) fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.l2.forward(relu(self.l1.forward(x)))
    }
}

impl Named for Ffn {
    fn visit_named<V: ParamVisitor>(&mut self, prefix: &str, v: &mut V) {
        self.l1.visit_named(&join(prefix, "0"), v);
        self.l2.visit_named(&join(prefix, "2"), v);
    }
}

/// Model A post-norm sublayer around torch MHA: `y = LN(q + MHA(q, kv))` (keys `sublayer.*`, `norm.*`).
#[derive(Module, Debug)]
pub(crate) struct PostNormAttn {
    pub(crate) sublayer: PackedAttn,
    pub(crate) norm: Norm,
}

impl PostNormAttn {
    pub(crate) fn new(d: usize, heads: usize, device: &Device) -> Self {
        Self {
            sublayer: PackedAttn::new(d, heads, false, device),
            norm: Norm::new(d, 1e-5, device),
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

/// Rows per chunk of the row-chunked feed-forward layers: the wide hidden activations of one
/// chunk stay in cache instead of streaming a `[rows, hidden]` buffer through memory.
const FFN_CHUNK_ROWS: usize = 256;

/// Apply a row-wise function to `x` in chunks of [`FFN_CHUNK_ROWS`] rows; outside autodiff the
/// chunks run in parallel on the rayon pool (the CPU backend runs elementwise ops on the calling
/// thread, so this is what uses every core when the batch has a single sample).
/// x: [B, N, D] -> [B, N, D'] (f maps [r, D] -> [r, D'])
pub(crate) fn by_row_chunks(x: Tensor<3>, f: impl Fn(Tensor<2>) -> Tensor<2> + Sync) -> Tensor<3> {
    use rayon::prelude::*;
    let [b, n, d] = x.dims();
    let rows = b * n;
    let flat = x.reshape([rows, d]);
    let out = if rows <= FFN_CHUNK_ROWS {
        f(flat)
    } else {
        let chunks: Vec<Tensor<2>> = (0..rows)
            .step_by(FFN_CHUNK_ROWS)
            .map(|s| flat.clone().narrow(0, s, FFN_CHUNK_ROWS.min(rows - s)))
            .collect();
        let parts = if crate::parallel::splittable(&flat) {
            chunks.into_par_iter().map(&f).collect()
        } else {
            chunks.into_iter().map(&f).collect()
        };
        Tensor::cat(parts, 0)
    };
    let d_out = out.dims()[1];
    out.reshape([b, n, d_out])
}

/// Model A post-norm feed-forward sublayer: `y = LN(x + FFN(x))`.
#[derive(Module, Debug)]
pub(crate) struct PostNormFfn {
    pub(crate) sublayer: Ffn,
    pub(crate) norm: Norm,
}

impl PostNormFfn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            sublayer: Ffn::new(d, inner, device),
            norm: Norm::new(d, 1e-5, device),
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

/// Key mask for HPTR attention: additive bias (`-inf` at invalid keys, none at all for rows
/// without a valid key) and a per-row factor that zeroes those rows' outputs.
#[derive(Clone, Debug)]
pub(crate) struct HptrMask {
    /// [B, 1, 1, Lk]
    pub(crate) bias: Tensor<4>,
    /// [B, 1, 1]: 1 when the row has at least one valid key, else 0.
    pub(crate) any: Tensor<3>,
}

/// One HPTR `TransformerCrossAttention` layer in its pre-norm form.
#[derive(Module, Debug)]
pub(crate) struct HptrLayer {
    pub(crate) attn_src: Option<PackedAttn>,
    pub(crate) norm_src: Option<Norm>,
    pub(crate) norm1: Norm,
    pub(crate) norm_tgt: Norm,
    pub(crate) attn: PackedAttn,
    pub(crate) linear1: Lin,
    pub(crate) linear2: Lin,
    pub(crate) norm2: Norm,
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
            norm_src: decoder_self_attn.then(|| Norm::new(d, 1e-5, device)),
            norm1: Norm::new(d, 1e-5, device),
            norm_tgt: Norm::new(d, 1e-5, device),
            attn: PackedAttn::new(d, heads, true, device),
            linear1: Lin::new(d, inner, true, device),
            linear2: Lin::new(inner, d, true, device),
            norm2: Norm::new(d, 1e-5, device),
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
    pub(crate) layers: Vec<Lin>,
    pub(crate) end_relu: bool,
}

impl HptrMlp {
    pub(crate) fn new(dims: &[usize], end_relu: bool, device: &Device) -> Self {
        Self {
            layers: dims
                .windows(2)
                .map(|w| Lin::new(w[0], w[1], true, device))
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
