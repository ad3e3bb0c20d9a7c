//! Attention as one differentiable op on the CPU (burn backend extensions with written-out
//! backward passes; the kernels are [`crate::host_attention::train`]): the packed multi-head
//! attention of [`super::PackedAttn`], model A's block-local attention
//! ([`super::BlockLocalAttn`]) and model B's rotary `LocalMHA` ([`super::LocalMha`]).
//!
//! Used for f32 autodiff tensors on the CPU ([`host_training_applies`]); other devices, and
//! the reference in tests ([`with_generic_autodiff`]), keep burn's decomposed ops.

use crate::dropout_mask::DropMask;
use crate::host_attention::Bias;
use crate::host_attention::train::{self, PackedHeads, PackedShapes};
use crate::nn::Dropout;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::{DType, Tensor, TensorData};
use std::cell::Cell;
use std::sync::{Arc, OnceLock};

thread_local! {
    static GENERIC: Cell<bool> = const { Cell::new(false) };
    /// Backward passes of this module's nodes run on this thread (tests check that the op,
    /// not the decomposed form, ran).
    #[cfg(test)]
    static BACKWARDS: Cell<usize> = const { Cell::new(0) };
}

/// Counts one backward pass of a training op on this thread (tests check that the op, not
/// the decomposed form, ran).
pub(super) fn count_backward() {
    #[cfg(test)]
    BACKWARDS.with(|n| n.set(n.get() + 1));
}

/// Backward passes of the training ops run on this thread so far.
#[cfg(test)]
pub(super) fn backwards() -> usize {
    BACKWARDS.with(Cell::get)
}

/// Runs `f` with burn's generic autodiff ops instead of this crate's training kernels on the
/// calling thread (the reference the kernels are tested against; model code picks its kernels
/// on the thread that calls `forward`).
pub fn with_generic_autodiff<R>(f: impl FnOnce() -> R) -> R {
    /// Restores the previous setting, also when `f` panics.
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            GENERIC.with(|g| g.set(self.0));
        }
    }
    let _restore = Restore(GENERIC.with(|g| g.replace(true)));
    f()
}

/// `REDMOTION_GENERIC_AUTODIFF=1` in the environment: burn's generic ops everywhere (read
/// once per process).
fn generic_from_env() -> bool {
    static FROM_ENV: OnceLock<bool> = OnceLock::new();
    *FROM_ENV.get_or_init(|| {
        std::env::var("REDMOTION_GENERIC_AUTODIFF").is_ok_and(|v| !v.is_empty() && v != "0")
    })
}

/// `true` when the training kernels run `x`: an f32 autodiff tensor on the CPU, outside
/// [`with_generic_autodiff`] and without `REDMOTION_GENERIC_AUTODIFF=1`.
pub(crate) fn host_training_applies<const D: usize>(x: &Tensor<D>) -> bool {
    x.is_autodiff()
        && x.dtype() == DType::F32
        && x.device() == crate::cpu()
        && !GENERIC.with(Cell::get)
        && !generic_from_env()
}

/// Everything but the tensors: where the heads are, whether kv is q, the dropout of the
/// attention weights.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PackedSpec {
    pub(crate) heads: PackedHeads,
    pub(crate) same: bool,
    pub(crate) drop: Option<DropMask>,
}

/// The op: forward (output and the softmax weights) and backward (q and kv gradients).
#[backend_extension(Flex, Autodiff)]
pub(crate) trait PackedAttentionBackend: Backend {
    /// q: [B, Lq, Cq], kv: [B, Lk, Ckv], bias: [bb, bh, bq, Lk] (broadcast) ->
    /// (out [B, Lq, H·dh], weights [B·H, Lq, Lk])
    fn packed_attention_with_weights(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);

    /// (dq [B, Lq, Cq], dkv [B, Lk, Ckv]; with `spec.same` both are in dq and dkv is dq).
    fn packed_attention_backward(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

/// Contiguous f32 values of a CPU tensor (a view when it already is contiguous).
pub(super) fn contiguous(t: FloatTensor<Flex>) -> FloatTensor<Flex> {
    if t.is_contiguous() {
        t
    } else {
        t.to_contiguous()
    }
}

pub(super) fn values(t: &FloatTensor<Flex>) -> &[f32] {
    t.as_slice::<f32>()
        .expect("training op tensors are contiguous f32 (checked by `host_training_applies`)")
}

fn shape3(t: &FloatTensor<Flex>) -> [usize; 3] {
    let dims = t.shape().to_vec();
    dims.try_into().expect("attention op inputs are [B, L, C]")
}

pub(super) fn tensor(values: Vec<f32>, shape: Vec<usize>) -> FloatTensor<Flex> {
    FloatTensor::<Flex>::from_data(TensorData::new(values, shape))
}

fn shapes(q: &FloatTensor<Flex>, kv: &FloatTensor<Flex>) -> PackedShapes {
    let ([b, lq, cq], [bk, lk, ckv]) = (shape3(q), shape3(kv));
    assert_eq!(b, bk, "q and kv batch");
    PackedShapes { b, lq, cq, lk, ckv }
}

impl PackedAttentionBackend for Flex {
    fn packed_attention_with_weights(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (q, kv, bias) = (contiguous(q), contiguous(kv), contiguous(bias));
        let sh = shapes(&q, &kv);
        let dims: [usize; 4] = bias.shape().to_vec().try_into().expect("bias is 4-D");
        assert_eq!(dims[3], sh.lk, "bias key length");
        let bias = Bias {
            data: values(&bias).to_vec(),
            dims,
        };
        let (out, weights) = train::forward(
            values(&q),
            values(&kv),
            sh,
            spec.heads,
            Some(&bias),
            spec.drop,
        );
        let width = spec.heads.heads * spec.heads.dh;
        let pairs = sh.b * spec.heads.heads;
        (
            tensor(out, vec![sh.b, sh.lq, width]),
            tensor(weights, vec![pairs, sh.lq, sh.lk]),
        )
    }

    fn packed_attention_backward(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (q, kv) = (contiguous(q), contiguous(kv));
        let (weights, grad) = (contiguous(weights), contiguous(grad));
        let sh = shapes(&q, &kv);
        let (gq, gkv) = train::backward(
            values(&q),
            values(&kv),
            values(&weights),
            values(&grad),
            sh,
            spec.heads,
            spec.drop,
            spec.same,
        );
        let gq = tensor(gq, vec![sh.b, sh.lq, sh.cq]);
        let gkv = if spec.same {
            gq.clone()
        } else {
            tensor(gkv, vec![sh.b, sh.lk, sh.ckv])
        };
        (gq, gkv)
    }
}

/// The node autodiff records: its backward runs the inner backend's written-out backward.
#[derive(Debug)]
struct PackedAttentionNode;

impl<B: Backend + PackedAttentionBackend> Backward<B, 2> for PackedAttentionNode {
    /// q, kv, the softmax weights, the spec.
    type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, PackedSpec);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let [q_node, kv_node] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (q, kv, weights, spec) = ops.state;
        let (gq, gkv) = B::packed_attention_backward(q, kv, weights, grad, spec);
        if let Some(node) = q_node {
            grads.register::<B>(node.id, gq);
        }
        // Self-attention: kv is the same node as q, whose gradient already holds all three.
        if !spec.same
            && let Some(node) = kv_node
        {
            grads.register::<B>(node.id, gkv);
        }
    }
}

impl<B: Backend + PackedAttentionBackend, C: CheckpointStrategy> PackedAttentionBackend
    for Autodiff<B, C>
{
    fn packed_attention_with_weights(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [q.node(), kv.node()];
        let (q, kv) = (q.into_primitive(), kv.into_primitive());
        let bias = bias.into_primitive();
        match PackedAttentionNode
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (out, weights) =
                    B::packed_attention_with_weights(q.clone(), kv.clone(), bias, spec);
                let out = prep.finish((q, kv, weights.clone(), spec), out);
                (out, <Self as AutodiffBackend>::from_inner(weights))
            }
            OpsKind::UnTracked(prep) => {
                let (out, weights) = B::packed_attention_with_weights(q, kv, bias, spec);
                (
                    prep.finish(out),
                    <Self as AutodiffBackend>::from_inner(weights),
                )
            }
        }
    }

    fn packed_attention_backward(
        q: FloatTensor<Self>,
        kv: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: PackedSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (gq, gkv) = B::packed_attention_backward(
            q.into_primitive(),
            kv.into_primitive(),
            weights.into_primitive(),
            grad.into_primitive(),
            spec,
        );
        (
            <Self as AutodiffBackend>::from_inner(gq),
            <Self as AutodiffBackend>::from_inner(gkv),
        )
    }
}

/// Packed multi-head attention for training on the CPU (check [`host_training_applies`]):
/// softmax(q·kᵀ/√dh + bias) with dropout `drop` on the weights, times v.
/// q: [B, Lq, Cq], kv: [B, Lk, Ckv] (`None`: self-attention, kv is q), bias: broadcastable
/// to [B, H, Lq, Lk] (a constant: its gradient is not computed) -> [B, Lq, H·dh]
pub(crate) fn packed_attention(
    q: Tensor<3>,
    kv: Option<Tensor<3>>,
    heads: PackedHeads,
    bias: Option<Tensor<4>>,
    drop: Dropout,
) -> Tensor<3> {
    let device = q.device();
    let same = kv.is_none();
    let kv = kv.unwrap_or_else(|| q.clone());
    let lk = kv.dims()[1];
    let bias = bias
        .map(Tensor::detach)
        .unwrap_or_else(|| Tensor::zeros([1, 1, 1, lk], &device));
    let spec = PackedSpec {
        heads,
        same,
        drop: drop.mask(&device),
    };
    let (out, _weights) = <Dispatch as PackedAttentionBackend>::packed_attention_with_weights(
        q.into_dispatch(),
        kv.into_dispatch(),
        bias.into_dispatch(),
        spec,
    );
    Tensor::from_dispatch(out)
}

/// Model A's block-local attention: windows of `window` queries, `pad` for the look-around
/// rows outside the sequence.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BlockLocalSpec {
    pub(crate) window: usize,
    pub(crate) pad: f32,
}

/// The block-local op: forward (output and the softmax weights) and backward.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait BlockLocalAttentionBackend: Backend {
    /// q, k, v: [B, N, D] (N a multiple of the window s), mask: [B, N/s, 1, 3s] ->
    /// (out [B, N, D], weights [B·N/s, s, 3s])
    fn block_local_with_weights(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);

    /// (dq, dk, dv), each [B, N, D].
    fn block_local_backward(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// [B, W, s, D] of a [B, N, D] tensor and the window.
fn windows(q: &FloatTensor<Flex>, s: usize) -> [usize; 4] {
    let [b, n, d] = shape3(q);
    assert!(
        s > 0 && n % s == 0,
        "tokens {n} not a multiple of the window {s}"
    );
    [b, n / s, s, d]
}

impl BlockLocalAttentionBackend for Flex {
    fn block_local_with_weights(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (q, k, v, mask) = (
            contiguous(q),
            contiguous(k),
            contiguous(v),
            contiguous(mask),
        );
        let dims = windows(&q, spec.window);
        let [b, w, s, d] = dims;
        let (out, weights) = train::block_local_forward(
            [values(&q), values(&k), values(&v)],
            values(&mask),
            dims,
            spec.pad,
        );
        (
            tensor(out, vec![b, w * s, d]),
            tensor(weights, vec![b * w, s, 3 * s]),
        )
    }

    fn block_local_backward(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (q, k, v, mask) = (
            contiguous(q),
            contiguous(k),
            contiguous(v),
            contiguous(mask),
        );
        let (weights, grad) = (contiguous(weights), contiguous(grad));
        let dims = windows(&q, spec.window);
        let (gq, gk, gv) = train::block_local_backward(
            [values(&q), values(&k), values(&v)],
            values(&mask),
            values(&weights),
            values(&grad),
            dims,
            spec.pad,
        );
        let shape = shape3(&q).to_vec();
        (
            tensor(gq, shape.clone()),
            tensor(gk, shape.clone()),
            tensor(gv, shape),
        )
    }
}

/// The block-local node: its backward runs the inner backend's written-out backward.
#[derive(Debug)]
struct BlockLocalNode;

impl<B: Backend + BlockLocalAttentionBackend> Backward<B, 3> for BlockLocalNode {
    /// q, k, v, the mask, the softmax weights, the spec.
    type State = ([FloatTensor<B>; 5], BlockLocalSpec);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let grad = grads.consume::<B>(&ops.node);
        let ([q, k, v, mask, weights], spec) = ops.state;
        let (gq, gk, gv) = B::block_local_backward(q, k, v, mask, weights, grad, spec);
        for (node, g) in ops.parents.into_iter().zip([gq, gk, gv]) {
            if let Some(node) = node {
                grads.register::<B>(node.id, g);
            }
        }
    }
}

impl<B: Backend + BlockLocalAttentionBackend, C: CheckpointStrategy> BlockLocalAttentionBackend
    for Autodiff<B, C>
{
    fn block_local_with_weights(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [q.node(), k.node(), v.node()];
        let (q, k, v) = (q.into_primitive(), k.into_primitive(), v.into_primitive());
        let mask = mask.into_primitive();
        match BlockLocalNode
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (out, weights) = B::block_local_with_weights(
                    q.clone(),
                    k.clone(),
                    v.clone(),
                    mask.clone(),
                    spec,
                );
                let out = prep.finish(([q, k, v, mask, weights.clone()], spec), out);
                (out, <Self as AutodiffBackend>::from_inner(weights))
            }
            OpsKind::UnTracked(prep) => {
                let (out, weights) = B::block_local_with_weights(q, k, v, mask, spec);
                (
                    prep.finish(out),
                    <Self as AutodiffBackend>::from_inner(weights),
                )
            }
        }
    }

    fn block_local_backward(
        q: FloatTensor<Self>,
        k: FloatTensor<Self>,
        v: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: BlockLocalSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (gq, gk, gv) = B::block_local_backward(
            q.into_primitive(),
            k.into_primitive(),
            v.into_primitive(),
            mask.into_primitive(),
            weights.into_primitive(),
            grad.into_primitive(),
            spec,
        );
        (
            <Self as AutodiffBackend>::from_inner(gq),
            <Self as AutodiffBackend>::from_inner(gk),
            <Self as AutodiffBackend>::from_inner(gv),
        )
    }
}

/// Model A's block-local attention for training on the CPU (check
/// [`host_training_applies`]); the semantics of [`crate::host_attention::block_local_attention`].
/// q, k, v: [B, N, D] (N a multiple of `window`), mask_bias: [B, N/window, 1, 3·window]
/// (a constant) -> [B, N, D]
pub(crate) fn block_local_attention(
    q: Tensor<3>,
    k: Tensor<3>,
    v: Tensor<3>,
    mask_bias: Tensor<4>,
    spec: BlockLocalSpec,
) -> Tensor<3> {
    let (out, _weights) = <Dispatch as BlockLocalAttentionBackend>::block_local_with_weights(
        q.into_dispatch(),
        k.into_dispatch(),
        v.into_dispatch(),
        mask_bias.detach().into_dispatch(),
        spec,
    );
    Tensor::from_dispatch(out)
}

/// Model B's `LocalMHA`: heads, window, the look-around `pad`, the rotary frequencies.
#[derive(Clone, Debug)]
pub(crate) struct LocalMhaSpec {
    pub(crate) heads: usize,
    pub(crate) window: usize,
    pub(crate) pad: f32,
    pub(crate) inv_freq: Arc<[f32]>,
}

/// The `LocalMHA` op: forward (output and the softmax weights) and backward.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait LocalMhaBackend: Backend {
    /// qkv: [B, N, 3D] (N a multiple of the window s), mask: [B, 1, N/s, s, 3s] ->
    /// (out [B, N, D], weights [B·N/s·H, s·3s]: per window, per head, in the layout the
    /// backward reads, see `host_attention::train::local_mha_forward`)
    fn local_mha_with_weights(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);

    /// dqkv: [B, N, 3D].
    fn local_mha_backward(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> FloatTensor<Self>;
}

/// [B, W, s, D] of a packed [B, N, 3D] tensor and the window.
fn qkv_windows(qkv: &FloatTensor<Flex>, s: usize) -> [usize; 4] {
    let [b, n, c3] = shape3(qkv);
    assert!(
        s > 0 && n % s == 0 && c3 % 3 == 0,
        "qkv [{b}, {n}, {c3}], window {s}"
    );
    [b, n / s, s, c3 / 3]
}

impl LocalMhaBackend for Flex {
    fn local_mha_with_weights(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (qkv, mask) = (contiguous(qkv), contiguous(mask));
        let dims = qkv_windows(&qkv, spec.window);
        let [b, w, s, d] = dims;
        let (out, weights) = train::local_mha_forward(
            values(&qkv),
            values(&mask),
            dims,
            spec.heads,
            &spec.inv_freq,
            spec.pad,
        );
        (
            tensor(out, vec![b, w * s, d]),
            tensor(weights, vec![b * w * spec.heads, s * 3 * s]),
        )
    }

    fn local_mha_backward(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> FloatTensor<Self> {
        let (qkv, mask) = (contiguous(qkv), contiguous(mask));
        let (weights, grad) = (contiguous(weights), contiguous(grad));
        let dims = qkv_windows(&qkv, spec.window);
        let g = train::local_mha_backward(
            values(&qkv),
            values(&mask),
            values(&weights),
            values(&grad),
            dims,
            spec.heads,
            &spec.inv_freq,
            spec.pad,
        );
        tensor(g, shape3(&qkv).to_vec())
    }
}

/// The `LocalMHA` node: its backward runs the inner backend's written-out backward.
#[derive(Debug)]
struct LocalMhaNode;

impl<B: Backend + LocalMhaBackend> Backward<B, 1> for LocalMhaNode {
    /// qkv, the mask, the softmax weights, the spec.
    type State = ([FloatTensor<B>; 3], LocalMhaSpec);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let grad = grads.consume::<B>(&ops.node);
        let ([qkv, mask, weights], spec) = ops.state;
        let [node] = ops.parents;
        if let Some(node) = node {
            grads.register::<B>(
                node.id,
                B::local_mha_backward(qkv, mask, weights, grad, spec),
            );
        }
    }
}

impl<B: Backend + LocalMhaBackend, C: CheckpointStrategy> LocalMhaBackend for Autodiff<B, C> {
    fn local_mha_with_weights(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [qkv.node()];
        let (qkv, mask) = (qkv.into_primitive(), mask.into_primitive());
        match LocalMhaNode.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (out, weights) =
                    B::local_mha_with_weights(qkv.clone(), mask.clone(), spec.clone());
                let out = prep.finish(([qkv, mask, weights.clone()], spec), out);
                (out, <Self as AutodiffBackend>::from_inner(weights))
            }
            OpsKind::UnTracked(prep) => {
                let (out, weights) = B::local_mha_with_weights(qkv, mask, spec);
                (
                    prep.finish(out),
                    <Self as AutodiffBackend>::from_inner(weights),
                )
            }
        }
    }

    fn local_mha_backward(
        qkv: FloatTensor<Self>,
        mask: FloatTensor<Self>,
        weights: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        spec: LocalMhaSpec,
    ) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::local_mha_backward(
            qkv.into_primitive(),
            mask.into_primitive(),
            weights.into_primitive(),
            grad.into_primitive(),
            spec,
        ))
    }
}

/// Model B's `LocalMHA` attention for training on the CPU (check [`host_training_applies`]);
/// the semantics of [`crate::host_attention::local_mha_attention`].
/// qkv: [B, N, 3D] (N a multiple of the window), mask_bias: [B, 1, N/s, s, 3s] (a constant)
/// -> [B, N, D]
pub(crate) fn local_mha_attention(
    qkv: Tensor<3>,
    mask_bias: Tensor<5>,
    spec: LocalMhaSpec,
) -> Tensor<3> {
    let (out, _weights) = <Dispatch as LocalMhaBackend>::local_mha_with_weights(
        qkv.into_dispatch(),
        mask_bias.detach().into_dispatch(),
        spec,
    );
    Tensor::from_dispatch(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dropout_mask::keep_mask;
    use crate::nn::{heads as split_heads, merge};
    use burn::tensor::activation::softmax;

    fn seq(n: usize, seed: f32) -> Vec<f32> {
        (0..n)
            .map(|i| ((i as f32 * 0.731 + seed).sin() * 1.7).clamp(-1.5, 1.5))
            .collect()
    }

    fn t<const D: usize>(v: Vec<f32>, s: [usize; D]) -> Tensor<D> {
        Tensor::from_data(TensorData::new(v, s), &crate::cpu().autodiff())
    }

    /// The decomposed form with burn's generic ops; `mask` is the scaled dropout mask.
    fn reference(
        q: Tensor<3>,
        kv: Tensor<3>,
        at: PackedHeads,
        bias: Tensor<4>,
        mask: Option<Tensor<4>>,
    ) -> Tensor<3> {
        let w = at.heads * at.dh;
        let qh = split_heads(q.narrow(2, at.q_col, w), at.heads);
        let kh = split_heads(kv.clone().narrow(2, at.k_col, w), at.heads);
        let vh = split_heads(kv.narrow(2, at.v_col, w), at.heads);
        let s = qh
            .mul_scalar(1.0 / (at.dh as f32).sqrt())
            .matmul(kh.swap_dims(2, 3))
            + bias;
        let mut p = softmax(s, 3);
        if let Some(m) = mask {
            p = p * m;
        }
        merge(p.matmul(vh))
    }

    fn values<const D: usize>(x: Tensor<D>) -> Vec<f32> {
        x.into_data().try_to_vec::<f32>().unwrap()
    }

    fn assert_close(a: &[f32], b: &[f32], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= 2e-5 + 2e-5 * y.abs(),
                "{what}[{i}]: {x} vs reference {y}"
            );
        }
    }

    /// Output and q/kv gradients of the op and of the reference agree, with key padding, a
    /// per-head relative bias and (optionally) dropout.
    fn check(self_attention: bool, keep: Option<f64>) {
        // (batch, queries, keys, heads, head width); self-attention uses keys = queries.
        for (b, lq, lk, heads, dh) in [(2, 5, 7, 3, 4), (1, 1, 9, 2, 8), (3, 6, 3, 1, 16)] {
            let lk = if self_attention { lq } else { lk };
            check_shape(self_attention, keep, [b, lq, lk, heads, dh]);
        }
    }

    fn check_shape(self_attention: bool, keep: Option<f64>, [b, lq, lk, heads, dh]: [usize; 5]) {
        let w = heads * dh;
        let (cq, ckv) = if self_attention {
            (3 * w, 3 * w)
        } else {
            (w, 2 * w)
        };
        let at = if self_attention {
            PackedHeads::self_attention(w, heads)
        } else {
            PackedHeads::cross_attention(w, heads)
        };
        // Key padding: the last batch blocks its last two keys; plus a [1, H, Lq, Lk] bias.
        let mut pad = vec![0f32; b * lk];
        if lk >= 3 {
            pad[b * lk - 1] = f32::NEG_INFINITY;
            pad[b * lk - 2] = f32::NEG_INFINITY;
        }
        let bias =
            || t(pad.clone(), [b, 1, 1, lk]) + t(seq(heads * lq * lk, 0.4), [1, heads, lq, lk]);
        let qv = seq(b * lq * cq, 0.1);
        let kvv = seq(b * lk * ckv, 0.2);
        let g = t(seq(b * lq * w, 0.3), [b, lq, w]);
        let drop = keep.map(|keep| DropMask { seed: 99, keep });
        let run = |own: bool| {
            let q = t(qv.clone(), [b, lq, cq]).require_grad();
            let kv = (!self_attention).then(|| t(kvv.clone(), [b, lk, ckv]).require_grad());
            let out = if own {
                let spec = PackedSpec {
                    heads: at,
                    same: self_attention,
                    drop,
                };
                let kv_in = kv.clone().unwrap_or_else(|| q.clone());
                let (out, _) = <Dispatch as PackedAttentionBackend>::packed_attention_with_weights(
                    q.clone().into_dispatch(),
                    kv_in.into_dispatch(),
                    bias().into_dispatch(),
                    spec,
                );
                Tensor::<3>::from_dispatch(out)
            } else {
                let mask = drop.map(|m| {
                    t(
                        keep_mask(m.seed, b * heads * lq * lk, m.keep),
                        [b, heads, lq, lk],
                    )
                });
                let kv_in = kv.clone().unwrap_or_else(|| q.clone());
                reference(q.clone(), kv_in, at, bias(), mask)
            };
            let before = backwards();
            let grads = (out.clone() * g.clone()).sum().backward();
            assert_eq!(backwards() - before, usize::from(own));
            let gq = values(q.grad(&grads).unwrap());
            let gkv = kv.map(|kv| values(kv.grad(&grads).unwrap()));
            (values(out), gq, gkv)
        };
        let (o1, q1, kv1) = run(true);
        let (o2, q2, kv2) = run(false);
        let case =
            format!("self {self_attention}, keep {keep:?}, [{b}, {lq}, {lk}, {heads}, {dh}]");
        assert_close(&o1, &o2, &format!("{case}: output"));
        assert_close(&q1, &q2, &format!("{case}: dq"));
        if let (Some(a), Some(r)) = (kv1, kv2) {
            assert_close(&a, &r, &format!("{case}: dkv"));
        }
        // Dropout does something: some weights were dropped.
        if keep.is_some() {
            let (o3, _, _) = {
                let q = t(qv.clone(), [b, lq, cq]);
                let kv = t(kvv.clone(), [b, lk, ckv]);
                let kv_in = if self_attention { q.clone() } else { kv };
                (values(reference(q, kv_in, at, bias(), None)), (), ())
            };
            assert!(
                o3.iter().zip(&o1).any(|(a, b)| (a - b).abs() > 1e-3),
                "{case}"
            );
        }
    }

    #[test]
    fn self_attention_matches_the_decomposed_gradients() {
        check(true, None);
    }

    #[test]
    fn cross_attention_matches_the_decomposed_gradients() {
        check(false, None);
    }

    #[test]
    fn dropout_of_the_weights_matches_the_decomposed_gradients() {
        check(true, Some(0.7));
        check(false, Some(0.6));
    }

    /// A query whose keys are all blocked gives 0 and passes no gradient (PyTorch: NaN).
    #[test]
    fn fully_blocked_rows_give_zero_and_finite_gradients() {
        let (b, l, heads, dh) = (1, 3, 2, 2);
        let w = heads * dh;
        let at = PackedHeads::self_attention(w, heads);
        let mut bias = vec![0f32; l * l];
        bias[l..2 * l].fill(f32::NEG_INFINITY); // query 1 sees nothing
        let q = t(seq(b * l * 3 * w, 0.5), [b, l, 3 * w]).require_grad();
        let spec = PackedSpec {
            heads: at,
            same: true,
            drop: None,
        };
        let (out, _) = <Dispatch as PackedAttentionBackend>::packed_attention_with_weights(
            q.clone().into_dispatch(),
            q.clone().into_dispatch(),
            t(bias, [1, 1, l, l]).into_dispatch(),
            spec,
        );
        let out = Tensor::<3>::from_dispatch(out);
        let o = values(out.clone());
        assert!(o[w..2 * w].iter().all(|&x| x == 0.0), "{o:?}");
        let grads = out.sum().backward();
        let gq = values(q.grad(&grads).unwrap());
        assert!(gq.iter().all(|x| x.is_finite()));
        // Query 1's own q columns get no gradient.
        assert!(gq[3 * w..3 * w + w].iter().all(|&x| x == 0.0));
    }

    /// Model A's block-local attention: the op and the decomposed form (look-around `cat`s,
    /// `masked_fill` mask) agree in output and in the gradients of the input and of the three
    /// projections, with padded tokens, a length that is not a multiple of the window, and a
    /// window whose keys are all blocked (its queries attend uniformly, in both).
    #[test]
    fn block_local_attention_matches_the_decomposed_gradients() {
        // (batch, tokens, width, window): padded to whole windows, one window, several.
        for dims in [[2, 11, 8, 4], [2, 3, 16, 4], [3, 16, 4, 2]] {
            block_local_case(dims);
        }
    }

    fn block_local_case([b, n, d, window]: [usize; 4]) {
        use crate::masks::block_local_mask;
        use crate::nn::BlockLocalAttn;
        let device = crate::cpu().autodiff();
        let attn = BlockLocalAttn::new(d, window, &device);
        // Batch 1: only tokens 0..2 are real, so its last window sees no real key at all.
        let valid: Vec<bool> = (0..b * n).map(|i| i < n || i % n < 2).collect();
        let mask = block_local_mask(&valid, b, n, window, &device);
        let g = t(seq(b * n * d, 0.9), [b, n, d]);
        let run = |generic: bool| {
            let x = t(seq(b * n * d, 0.3), [b, n, d]).require_grad();
            let forward = || attn.forward(x.clone(), &mask);
            let out = if generic {
                with_generic_autodiff(forward)
            } else {
                forward()
            };
            let grads = (out.clone() * g.clone()).sum().backward();
            let mut all = vec![values(out), values(x.grad(&grads).unwrap())];
            for lin in [&attn.to_q, &attn.to_k, &attn.to_v] {
                all.push(values(lin.w.val().grad(&grads).unwrap()));
                all.push(values(lin.b.as_ref().unwrap().val().grad(&grads).unwrap()));
            }
            all
        };
        let (own, reference) = (run(false), run(true));
        let names = ["output", "dx", "dWq", "dbq", "dWk", "dbk", "dWv", "dbv"];
        for ((a, r), name) in own.iter().zip(&reference).zip(names) {
            assert_close(a, r, &format!("[{b}, {n}, {d}] window {window}: {name}"));
        }
        assert!(own[1].iter().any(|&x| x != 0.0));
    }

    /// Model B's rotary `LocalMHA`: the op and the decomposed form agree in output and in the
    /// gradients of the input, the norm and both projections, with padded tokens and a length
    /// that is not a multiple of the window; the last case has the paper's head width and
    /// window (the register kernels, on CPUs with AVX-512F).
    #[test]
    fn local_mha_matches_the_decomposed_gradients() {
        // (batch, tokens, width, heads, window).
        for dims in [
            [2, 11, 16, 2, 4],
            [1, 5, 8, 1, 8],
            [2, 16, 32, 4, 2],
            [2, 40, 32, 2, 16],
        ] {
            local_mha_case(dims);
        }
    }

    fn local_mha_case([b, n, d, heads, window]: [usize; 5]) {
        use crate::masks::exact_local_mask;
        use crate::nn::LocalMha;
        let device = crate::cpu().autodiff();
        let attn = LocalMha::new(d, heads, window, &device);
        let valid: Vec<bool> = (0..b * n).map(|i| i < n || i % n < 6).collect();
        let mask = exact_local_mask(&valid, b, n, window, &device);
        let g = t(seq(b * n * d, 0.8), [b, n, d]);
        let run = |generic: bool| {
            let x = t(seq(b * n * d, 0.2), [b, n, d]).require_grad();
            let forward = || attn.forward(x.clone(), &mask);
            let out = if generic {
                with_generic_autodiff(forward)
            } else {
                forward()
            };
            let before = backwards();
            let grads = (out.clone() * g.clone()).sum().backward();
            // Four ops: the pre-norm's LayerNorm, the qkv projection, the attention and the
            // output projection.
            assert_eq!(backwards() - before, 4 * usize::from(!generic));
            vec![
                values(out),
                values(x.grad(&grads).unwrap()),
                values(attn.to_qkv.w.val().grad(&grads).unwrap()),
                values(attn.to_out.w.val().grad(&grads).unwrap()),
                values(attn.norm.g.val().grad(&grads).unwrap()),
            ]
        };
        let (own, reference) = (run(false), run(true));
        for ((a, r), name) in own
            .iter()
            .zip(&reference)
            .zip(["output", "dx", "dWqkv", "dWout", "dγ"])
        {
            assert_close(
                a,
                r,
                &format!("[{b}, {n}, {d}] {heads} heads, window {window}: {name}"),
            );
        }
    }
}
