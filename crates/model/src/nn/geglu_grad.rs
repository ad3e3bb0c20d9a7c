//! Model B's GEGLU gating with its dropout, `a·gelu(g)·mask`, as one differentiable op on the
//! CPU (a burn backend extension with a written-out backward, as [`super::attention_grad`]).
//!
//! Why: burn's decomposed form evaluates GELU with the scalar libm `erff`, records the product
//! and the dropout as separate nodes, and its GELU backward is a chain of elementwise ops, each
//! a pass over a `[rows, 2·D]` buffer; together ~10 % of a `tra-dec-b` training step. Here the
//! forward is one vectorised pass ([`crate::host_math::geglu_into`]); the backward regenerates
//! the dropout mask from its seed and computes both gradients in one more pass. The node keeps
//! only `a` and `g`.

use super::attention_grad::{contiguous, count_backward, tensor, values};
use crate::dropout_mask::{DropMask, apply_keep_mask};
use crate::host_math::{geglu_backward_into, geglu_into};
use crate::nn::Dropout;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::Tensor;
use rayon::prelude::*;

/// The op: forward `a·gelu(g)·mask` and its backward.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait GegluBackend: Backend {
    /// a, g: [R, F] -> [R, F]
    fn geglu_gate(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> FloatTensor<Self>;

    /// (da, dg), each [R, F].
    fn geglu_gate_backward(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

/// Elements per parallel task.
const TASK: usize = 1 << 14;

fn same_shape(a: &FloatTensor<Flex>, g: &FloatTensor<Flex>) -> Vec<usize> {
    let shape = a.shape().to_vec();
    assert_eq!(shape, g.shape().to_vec(), "GEGLU halves differ in shape");
    shape
}

impl GegluBackend for Flex {
    fn geglu_gate(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> FloatTensor<Self> {
        let (a, g) = (contiguous(a), contiguous(g));
        let shape = same_shape(&a, &g);
        let (av, gv) = (values(&a), values(&g));
        let mut out = vec![0f32; av.len()];
        out.par_chunks_mut(TASK)
            .zip(av.par_chunks(TASK).zip(gv.par_chunks(TASK)))
            .enumerate()
            .for_each(|(t, (out, (a, g)))| {
                geglu_into(a, g, out);
                apply_keep_mask(drop, t * TASK, out);
            });
        tensor(out, shape)
    }

    fn geglu_gate_backward(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (a, g, grad) = (contiguous(a), contiguous(g), contiguous(grad));
        let shape = same_shape(&a, &g);
        let (av, gv, dy) = (values(&a), values(&g), values(&grad));
        assert_eq!(dy.len(), av.len(), "GEGLU gradient length");
        let (mut da, mut dg) = (vec![0f32; av.len()], vec![0f32; av.len()]);
        da.par_chunks_mut(TASK)
            .zip(dg.par_chunks_mut(TASK))
            .zip(av.par_chunks(TASK).zip(gv.par_chunks(TASK)))
            .zip(dy.par_chunks(TASK))
            .enumerate()
            .for_each(|(t, (((da, dg), (a, g)), dy))| {
                // d(y·mask)/dy = mask: the incoming gradient is scaled first.
                if drop.is_some() {
                    let mut masked = dy.to_vec();
                    apply_keep_mask(drop, t * TASK, &mut masked);
                    geglu_backward_into(a, g, &masked, da, dg);
                } else {
                    geglu_backward_into(a, g, dy, da, dg);
                }
            });
        (tensor(da, shape.clone()), tensor(dg, shape))
    }
}

/// The node autodiff records: its backward runs the inner backend's written-out backward.
#[derive(Debug)]
struct GegluNode;

impl<B: Backend + GegluBackend> Backward<B, 2> for GegluNode {
    /// a, g, the dropout mask.
    type State = (FloatTensor<B>, FloatTensor<B>, Option<DropMask>);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let grad = grads.consume::<B>(&ops.node);
        let (a, g, drop) = ops.state;
        let (da, dg) = B::geglu_gate_backward(a, g, grad, drop);
        for (node, grad) in ops.parents.into_iter().zip([da, dg]) {
            if let Some(node) = node {
                grads.register::<B>(node.id, grad);
            }
        }
    }
}

impl<B: Backend + GegluBackend, C: CheckpointStrategy> GegluBackend for Autodiff<B, C> {
    fn geglu_gate(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> FloatTensor<Self> {
        let nodes = [a.node(), g.node()];
        let (a, g) = (a.into_primitive(), g.into_primitive());
        match GegluNode.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let out = B::geglu_gate(a.clone(), g.clone(), drop);
                prep.finish((a, g, drop), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::geglu_gate(a, g, drop)),
        }
    }

    fn geglu_gate_backward(
        a: FloatTensor<Self>,
        g: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        drop: Option<DropMask>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (da, dg) = B::geglu_gate_backward(
            a.into_primitive(),
            g.into_primitive(),
            grad.into_primitive(),
            drop,
        );
        (
            <Self as AutodiffBackend>::from_inner(da),
            <Self as AutodiffBackend>::from_inner(dg),
        )
    }
}

/// `drop.apply(a · gelu(g))` for training on the CPU (check
/// [`super::host_training_applies`]); the same mask as [`Dropout::apply`] from the same
/// generator state.
/// a, g: [R, F] -> [R, F]
pub(crate) fn geglu_gate(a: Tensor<2>, g: Tensor<2>, drop: Dropout) -> Tensor<2> {
    let mask = drop.mask(&a.device());
    geglu_gate_masked(a, g, mask)
}

/// [`geglu_gate`] with the mask's generator given.
fn geglu_gate_masked(a: Tensor<2>, g: Tensor<2>, mask: Option<DropMask>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as GegluBackend>::geglu_gate(
        a.into_dispatch(),
        g.into_dispatch(),
        mask,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dropout_mask::keep_mask;
    use crate::nn::attention_grad::backwards;
    use crate::nn::with_generic_autodiff;
    use burn::tensor::TensorData;
    use burn::tensor::activation::gelu;

    fn leaf(values: Vec<f32>, shape: [usize; 2]) -> Tensor<2> {
        Tensor::<2>::from_data(TensorData::new(values, shape), &crate::cpu().autodiff())
            .require_grad()
    }

    fn vec_of(x: Tensor<2>) -> Vec<f32> {
        x.into_data().try_to_vec::<f32>().unwrap()
    }

    /// (output, da, dg) of `loss = Σ w ⊙ gate(a, g)` for the op or burn's decomposed form,
    /// which multiplies by the same mask (regenerated from its seed).
    fn run(shape: [usize; 2], mask: Option<DropMask>, ours: bool) -> [Vec<f32>; 3] {
        let n = shape[0] * shape[1];
        // Gates over the whole range, both tails included; a and the loss weights vary.
        let gv: Vec<f32> = (0..n)
            .map(|i| ((i as f32 * 0.37).sin() * 7.0) + if i % 11 == 0 { 9.5 } else { 0.0 })
            .collect();
        let av: Vec<f32> = (0..n).map(|i| (i as f32 * 0.91).cos() * 2.0).collect();
        let wv: Vec<f32> = (0..n).map(|i| 0.5 + (i % 7) as f32 * 0.25).collect();
        let (a, g) = (leaf(av, shape), leaf(gv, shape));
        let device = a.device();
        let w = Tensor::<2>::from_data(TensorData::new(wv, shape), &device);
        let out = if ours {
            geglu_gate_masked(a.clone(), g.clone(), mask)
        } else {
            with_generic_autodiff(|| {
                let gated = a.clone() * gelu(g.clone());
                match mask {
                    Some(m) => {
                        let values = keep_mask(m.seed, n, m.keep);
                        gated * Tensor::from_data(TensorData::new(values, shape), &device)
                    }
                    None => gated,
                }
            })
        };
        let grads = (out.clone() * w).sum().backward();
        let da = a.grad(&grads).unwrap();
        let dg = g.grad(&grads).unwrap();
        [
            vec_of(out),
            da.into_data().try_to_vec().unwrap(),
            dg.into_data().try_to_vec().unwrap(),
        ]
    }

    #[test]
    fn geglu_gate_matches_the_decomposed_form_with_and_without_dropout() {
        // Shapes below one task, across task and mask-piece boundaries, and a single row.
        for shape in [[3, 5], [37, 1000], [1, 2 * TASK + 17]] {
            for (keep, seed) in [(1.0, 0), (0.9, 2), (0.4, 3)] {
                let mask = (keep < 1.0).then_some(DropMask { seed, keep });
                let before = backwards();
                let got = run(shape, mask, true);
                assert_eq!(backwards() - before, 1, "the op's backward ran");
                let want = run(shape, mask, false);
                assert_eq!(backwards() - before, 1, "the reference is decomposed");
                for (k, what) in ["output", "da", "dg"].iter().enumerate() {
                    for (i, (x, y)) in got[k].iter().zip(&want[k]).enumerate() {
                        assert!(
                            (x - y).abs() <= 1e-5 + 1e-5 * y.abs(),
                            "{shape:?} keep {keep}: {what}[{i}] {x} vs reference {y}"
                        );
                    }
                }
                // Dropout acted: a share 1 - keep of the outputs is 0.
                let zeros = got[0].iter().filter(|&&v| v == 0.0).count() as f64;
                let n = got[0].len() as f64;
                let p = 1.0 - keep;
                assert!(
                    (zeros / n - p).abs() < 0.05 + 5.0 * (p * keep / n).sqrt(),
                    "{shape:?} keep {keep}: {zeros} of {n} dropped"
                );
            }
        }
    }
}
