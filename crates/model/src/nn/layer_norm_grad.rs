//! Layer normalisation as one differentiable op on the CPU (a burn backend extension with a
//! written-out backward, as [`super::attention_grad`]; the kernels are
//! [`crate::host_layer_norm`], which says why).

use super::attention_grad::{contiguous, count_backward, tensor, values};
use crate::host_layer_norm::{self as kernels, STATS};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::Tensor;

/// The op: forward (output and the rows' statistics) and backward.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait LayerNormBackend: Backend {
    /// x: [R, D], gamma, beta: [D] -> (y [R, D], stats [R, 2] = (mean, 1/σ) per row)
    fn layer_norm_with_stats(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);

    /// (dx [R, D], dgamma [D], dbeta [D])
    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        stats: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

impl LayerNormBackend for Flex {
    fn layer_norm_with_stats(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (x, gamma, beta) = (contiguous(x), contiguous(gamma), contiguous(beta));
        let shape = x.shape().to_vec();
        let (y, stats) = kernels::forward(values(&x), values(&gamma), values(&beta), eps as f32);
        let rows = stats.len() / STATS;
        (tensor(y, shape), tensor(stats, vec![rows, STATS]))
    }

    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        stats: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (x, gamma) = (contiguous(x), contiguous(gamma));
        let (stats, grad) = (contiguous(stats), contiguous(grad));
        let shape = x.shape().to_vec();
        let d = gamma.shape().to_vec();
        let (dx, dgamma, dbeta) =
            kernels::backward(values(&x), values(&gamma), values(&stats), values(&grad));
        (
            tensor(dx, shape),
            tensor(dgamma, d.clone()),
            tensor(dbeta, d),
        )
    }
}

/// The node autodiff records: its backward runs the inner backend's written-out backward.
#[derive(Debug)]
struct LayerNormNode;

impl<B: Backend + LayerNormBackend> Backward<B, 3> for LayerNormNode {
    /// x, gamma, the rows' statistics.
    type State = [FloatTensor<B>; 3];

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let grad = grads.consume::<B>(&ops.node);
        let [x, gamma, stats] = ops.state;
        let (dx, dgamma, dbeta) = B::layer_norm_backward(x, gamma, stats, grad);
        for (node, g) in ops.parents.into_iter().zip([dx, dgamma, dbeta]) {
            if let Some(node) = node {
                grads.register::<B>(node.id, g);
            }
        }
    }
}

impl<B: Backend + LayerNormBackend, C: CheckpointStrategy> LayerNormBackend for Autodiff<B, C> {
    fn layer_norm_with_stats(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [x.node(), gamma.node(), beta.node()];
        let (x, gamma, beta) = (
            x.into_primitive(),
            gamma.into_primitive(),
            beta.into_primitive(),
        );
        match LayerNormNode.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (y, stats) = B::layer_norm_with_stats(x.clone(), gamma.clone(), beta, eps);
                let y = prep.finish([x, gamma, stats.clone()], y);
                (y, <Self as AutodiffBackend>::from_inner(stats))
            }
            OpsKind::UnTracked(prep) => {
                let (y, stats) = B::layer_norm_with_stats(x, gamma, beta, eps);
                (prep.finish(y), <Self as AutodiffBackend>::from_inner(stats))
            }
        }
    }

    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        stats: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (dx, dgamma, dbeta) = B::layer_norm_backward(
            x.into_primitive(),
            gamma.into_primitive(),
            stats.into_primitive(),
            grad.into_primitive(),
        );
        (
            <Self as AutodiffBackend>::from_inner(dx),
            <Self as AutodiffBackend>::from_inner(dgamma),
            <Self as AutodiffBackend>::from_inner(dbeta),
        )
    }
}

/// Layer normalisation over the last axis for training on the CPU (check
/// [`super::host_training_applies`]): `(x − mean)/√(var + eps)·γ + β`.
/// x: [..., D], gamma, beta: [D] -> [..., D]
pub(crate) fn layer_norm_train<const N: usize>(
    x: Tensor<N>,
    gamma: Tensor<1>,
    beta: Tensor<1>,
    eps: f64,
) -> Tensor<N> {
    let dims = x.dims();
    let d = dims[N - 1];
    let rows = dims[..N - 1].iter().product();
    let (y, _stats) = <Dispatch as LayerNormBackend>::layer_norm_with_stats(
        x.reshape([rows, d]).into_dispatch(),
        gamma.into_dispatch(),
        beta.into_dispatch(),
        eps,
    );
    Tensor::<2>::from_dispatch(y).reshape(dims)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::LayerNorm;
    use crate::nn::attention_grad::backwards;
    use crate::nn::with_generic_autodiff;
    use burn::tensor::TensorData;

    fn vec_of<const N: usize>(x: Tensor<N>) -> Vec<f32> {
        x.into_data().try_to_vec::<f32>().unwrap()
    }

    /// (y, dx, dγ, dβ) of `Σ w ⊙ LayerNorm(x)` through [`LayerNorm::forward`].
    fn run(dims: [usize; 3], ours: bool) -> [Vec<f32>; 4] {
        let device = crate::cpu().autodiff();
        let n: usize = dims.iter().product();
        let d = dims[2];
        let mut norm = LayerNorm::new(d, 1e-5, &device);
        let gv: Vec<f32> = (0..d).map(|j| 0.7 + 0.05 * j as f32).collect();
        let bv: Vec<f32> = (0..d).map(|j| 0.1 - 0.02 * j as f32).collect();
        norm.g =
            burn::module::Param::from_tensor(Tensor::from_data(TensorData::new(gv, [d]), &device));
        norm.b =
            burn::module::Param::from_tensor(Tensor::from_data(TensorData::new(bv, [d]), &device));
        // Rows with offsets far from 0 and one constant row (σ = 0, only eps keeps it finite).
        let xv: Vec<f32> = (0..n)
            .map(|i| {
                if i < d {
                    1.5
                } else {
                    (i as f32 * 0.173).sin() * 2.0 + (i / d) as f32 * 0.75
                }
            })
            .collect();
        let wv: Vec<f32> = (0..n).map(|i| ((i % 13) as f32 - 6.0) * 0.2).collect();
        let x = Tensor::<3>::from_data(TensorData::new(xv, dims), &device).require_grad();
        let w = Tensor::<3>::from_data(TensorData::new(wv, dims), &device);
        let y = if ours {
            norm.forward(x.clone())
        } else {
            with_generic_autodiff(|| norm.forward(x.clone()))
        };
        let grads = (y.clone() * w).sum().backward();
        [
            vec_of(y),
            vec_of(x.grad(&grads).unwrap()),
            vec_of(norm.g.val().grad(&grads).unwrap()),
            vec_of(norm.b.val().grad(&grads).unwrap()),
        ]
    }

    #[test]
    fn layer_norm_matches_the_decomposed_form() {
        for dims in [[1, 1, 5], [2, 7, 16], [3, 50, 128]] {
            let before = backwards();
            let got = run(dims, true);
            assert_eq!(backwards() - before, 1, "the op's backward ran");
            let want = run(dims, false);
            assert_eq!(backwards() - before, 1, "the reference is decomposed");
            for (k, what) in ["y", "dx", "dgamma", "dbeta"].iter().enumerate() {
                // The constant row's dx is rstd·(…) with rstd = 1/√eps ≈ 316: compare
                // relative to the largest value.
                let scale = want[k].iter().fold(1f32, |m, v| m.max(v.abs()));
                for (i, (x, y)) in got[k].iter().zip(&want[k]).enumerate() {
                    assert!(
                        (x - y).abs() <= 2e-5 * scale,
                        "{dims:?}: {what}[{i}] {x} vs reference {y}"
                    );
                }
            }
        }
    }
}
