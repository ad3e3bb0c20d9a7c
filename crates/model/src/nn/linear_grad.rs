//! The linear layer as one differentiable op on the CPU (a burn backend extension with a
//! written-out backward, as [`super::attention_grad`]; the kernels are
//! [`crate::host_linear`], which says why).

use super::attention_grad::{contiguous, count_backward, tensor, values};
use crate::host_linear as kernels;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::Tensor;
use burn::tensor::module as tmod;

/// Which gradients the backward computes (those of the tracked inputs).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LinearGrads {
    pub(crate) x: bool,
    pub(crate) w: bool,
    pub(crate) b: bool,
}

/// The op: forward and backward.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait LinearBackend: Backend {
    /// x: [R, in], w: [in, out] -> [R, out]
    fn linear_train(x: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self>;

    /// x: [R, in], w: [in, out], b: [out] -> [R, out]
    fn linear_train_bias(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// (dx [R, in], dw [in, out], db [out]), those asked for.
    #[allow(clippy::type_complexity)]
    fn linear_train_backward(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        want: LinearGrads,
    ) -> (
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
    );
}

/// [rows, in, out] of x [R, in] and w [in, out].
fn dims(x: &FloatTensor<Flex>, w: &FloatTensor<Flex>) -> [usize; 3] {
    let (xs, ws) = (x.shape().to_vec(), w.shape().to_vec());
    assert!(
        xs.len() == 2 && ws.len() == 2 && xs[1] == ws[0],
        "linear op: x {xs:?} and w {ws:?} are not [R, in] and [in, out]"
    );
    [xs[0], ws[0], ws[1]]
}

/// `f` of the weight [in, out] as a host view, read in place where its strides are
/// non-negative (column slices of a wider parameter: GEGLU's halves, the packed attention's
/// projections), else from a contiguous copy.
fn with_weight_view<R>(w: FloatTensor<Flex>, f: impl FnOnce(kernels::View) -> R) -> R {
    let [d_in, d_out]: [usize; 2] = w.shape().to_vec().try_into().expect("a 2-D weight");
    let layout = w.layout();
    let strides = layout.strides();
    if let (Ok(rs), Ok(cs)) = (usize::try_from(strides[0]), usize::try_from(strides[1])) {
        let data = &w.storage::<f32>()[layout.start_offset()..];
        return f(kernels::View::strided(data, [d_in, d_out], [rs, cs]));
    }
    let w = w.to_contiguous();
    f(kernels::View::new(values(&w), d_in, d_out))
}

/// The forward on the host, with or without a bias.
fn forward_on_host(
    x: FloatTensor<Flex>,
    w: FloatTensor<Flex>,
    b: Option<FloatTensor<Flex>>,
) -> FloatTensor<Flex> {
    let (x, b) = (contiguous(x), b.map(contiguous));
    let [r, _, d_out] = dims(&x, &w);
    let y = with_weight_view(w, |w| {
        kernels::forward(values(&x), w, b.as_ref().map(values), r)
    });
    tensor(y, vec![r, d_out])
}

impl LinearBackend for Flex {
    fn linear_train(x: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        forward_on_host(x, w, None)
    }

    fn linear_train_bias(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        forward_on_host(x, w, Some(b))
    }

    #[allow(clippy::type_complexity)]
    fn linear_train_backward(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        want: LinearGrads,
    ) -> (
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
    ) {
        let (x, grad) = (contiguous(x), contiguous(grad));
        let [r, d_in, d_out] = dims(&x, &w);
        let dy = values(&grad);
        let dx = want.x.then(|| {
            let dx = with_weight_view(w, |w| kernels::input_grad(dy, w, r));
            tensor(dx, vec![r, d_in])
        });
        let (dw, db) = kernels::param_grads(values(&x), dy, [r, d_in, d_out], want.w, want.b);
        (
            dx,
            dw.map(|v| tensor(v, vec![d_in, d_out])),
            db.map(|v| tensor(v, vec![d_out])),
        )
    }
}

/// The node autodiff records, with N = 2 parents (x, w) or 3 (x, w, b).
#[derive(Debug)]
struct LinearNode<const N: usize>;

impl<B: Backend + LinearBackend, const N: usize> Backward<B, N> for LinearNode<N> {
    /// x, w.
    type State = (FloatTensor<B>, FloatTensor<B>);

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        count_backward();
        let grad = grads.consume::<B>(&ops.node);
        let (x, w) = ops.state;
        let tracked = |i: usize| ops.parents.get(i).is_some_and(Option::is_some);
        let want = LinearGrads {
            x: tracked(0),
            w: tracked(1),
            b: tracked(2),
        };
        let (dx, dw, db) = B::linear_train_backward(x, w, grad, want);
        for (node, g) in ops.parents.into_iter().zip([dx, dw, db]) {
            if let (Some(node), Some(g)) = (node, g) {
                grads.register::<B>(node.id, g);
            }
        }
    }
}

impl<B: Backend + LinearBackend, C: CheckpointStrategy> LinearBackend for Autodiff<B, C> {
    fn linear_train(x: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        let nodes = [x.node(), w.node()];
        let (x, w) = (x.into_primitive(), w.into_primitive());
        match LinearNode::<2>
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = B::linear_train(x.clone(), w.clone());
                prep.finish((x, w), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::linear_train(x, w)),
        }
    }

    fn linear_train_bias(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), w.node(), b.node()];
        let (x, w, b) = (x.into_primitive(), w.into_primitive(), b.into_primitive());
        match LinearNode::<3>
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = B::linear_train_bias(x.clone(), w.clone(), b);
                prep.finish((x, w), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::linear_train_bias(x, w, b)),
        }
    }

    #[allow(clippy::type_complexity)]
    fn linear_train_backward(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        want: LinearGrads,
    ) -> (
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
        Option<FloatTensor<Self>>,
    ) {
        let (dx, dw, db) = B::linear_train_backward(
            x.into_primitive(),
            w.into_primitive(),
            grad.into_primitive(),
            want,
        );
        let lift = |t: Option<FloatTensor<B>>| t.map(<Self as AutodiffBackend>::from_inner);
        (lift(dx), lift(dw), lift(db))
    }
}

/// `x·w + b` (PyTorch's `F.linear` with the weight kept as `[in, out]`): the host kernels for
/// f32 on the CPU, under autodiff as the op above ([`super::host_training_applies`]) and
/// outside it directly ([`crate::host_attention::applies`]); burn's `linear` elsewhere (other
/// devices and dtypes, and the generic autodiff reference).
/// x: [..., in], w: [in, out], b: [out] -> [..., out]
pub(crate) fn linear<const N: usize>(
    x: Tensor<N>,
    w: Tensor<2>,
    b: Option<Tensor<1>>,
) -> Tensor<N> {
    if !(super::host_training_applies(&x) || crate::host_attention::applies(&x)) {
        return tmod::linear(x, w, b);
    }
    let mut dims = x.dims();
    let d_in = dims[N - 1];
    let rows = dims[..N - 1].iter().product();
    dims[N - 1] = w.dims()[1];
    let (x, w) = (x.reshape([rows, d_in]).into_dispatch(), w.into_dispatch());
    let y = match b {
        Some(b) => <Dispatch as LinearBackend>::linear_train_bias(x, w, b.into_dispatch()),
        None => <Dispatch as LinearBackend>::linear_train(x, w),
    };
    Tensor::<2>::from_dispatch(y).reshape(dims)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::attention_grad::backwards;
    use crate::nn::with_generic_autodiff;
    use burn::tensor::TensorData;

    fn vec_of<const N: usize>(x: Tensor<N>) -> Vec<f32> {
        x.into_data().try_to_vec::<f32>().unwrap()
    }

    fn values(n: usize, seed: f32) -> Vec<f32> {
        (0..n)
            .map(|i| (i as f32 * 0.419 + seed).sin() * 1.3)
            .collect()
    }

    /// (y, dx, dw, db) of `Σ v ⊙ linear(x, w[:, cols], b)` through [`linear`] or burn's ops;
    /// the weight is a column slice of a wider parameter when `cols` is narrower (GEGLU's
    /// halves, the packed attention's projections); dx is absent when x is a constant.
    fn run(
        dims: [usize; 3],
        d_out: usize,
        cols: std::ops::Range<usize>,
        bias: bool,
        track_x: bool,
        ours: bool,
    ) -> Vec<Option<Vec<f32>>> {
        let device = crate::cpu().autodiff();
        let d_in = dims[2];
        let n: usize = dims.iter().product();
        let x = Tensor::<3>::from_data(TensorData::new(values(n, 0.1), dims), &device);
        let x = if track_x { x.require_grad() } else { x };
        let w = Tensor::<2>::from_data(
            TensorData::new(values(d_in * d_out, 0.2), [d_in, d_out]),
            &device,
        )
        .require_grad();
        let b = Tensor::<1>::from_data(TensorData::new(values(d_out, 0.3), [d_out]), &device)
            .require_grad();
        let width = cols.len();
        let (ws, bs) = (
            w.clone().slice([0..d_in, cols.clone()]),
            b.clone().slice([cols]),
        );
        let forward = || linear(x.clone(), ws.clone(), bias.then(|| bs.clone()));
        let y = if ours {
            forward()
        } else {
            with_generic_autodiff(forward)
        };
        let v = Tensor::<3>::from_data(
            TensorData::new(
                values(dims[0] * dims[1] * width, 0.4),
                [dims[0], dims[1], width],
            ),
            &device,
        );
        let grads = (y.clone() * v).sum().backward();
        vec![
            Some(vec_of(y)),
            x.grad(&grads).map(vec_of),
            w.grad(&grads).map(vec_of),
            b.grad(&grads).map(vec_of),
        ]
    }

    #[test]
    fn linear_matches_burns_ops_with_and_without_bias_on_weight_views() {
        // (input dims, full out width, the columns used, bias, x tracked)
        let cases = [
            ([1, 1, 3], 2, 0..2, true, true),
            ([2, 7, 16], 10, 0..10, false, true),
            ([3, 600, 32], 24, 8..24, true, true),
            ([2, 3000, 8], 12, 0..6, true, false),
            ([1, 5, 4], 6, 2..4, false, false),
        ];
        for (dims, d_out, cols, bias, track_x) in cases {
            let before = backwards();
            let got = run(dims, d_out, cols.clone(), bias, track_x, true);
            assert_eq!(backwards() - before, 1, "{dims:?}: the op's backward ran");
            let want = run(dims, d_out, cols.clone(), bias, track_x, false);
            assert_eq!(
                backwards() - before,
                1,
                "{dims:?}: the reference is decomposed"
            );
            for (k, what) in ["y", "dx", "dw", "db"].iter().enumerate() {
                assert_eq!(
                    got[k].is_some(),
                    want[k].is_some(),
                    "{dims:?}: {what} present in one only"
                );
                let (Some(g), Some(w)) = (&got[k], &want[k]) else {
                    continue;
                };
                assert_eq!(g.len(), w.len(), "{dims:?}: {what} length");
                let scale = w.iter().fold(1f32, |m, v| m.max(v.abs()));
                for (i, (a, b)) in g.iter().zip(w).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-5 * scale,
                        "{dims:?} {cols:?} bias {bias}: {what}[{i}] {a} vs reference {b}"
                    );
                }
            }
            assert_eq!(got[3].is_some(), bias, "{dims:?}: db only with a bias");
            assert_eq!(
                got[1].is_some(),
                track_x,
                "{dims:?}: dx only for a tracked x"
            );
        }
    }
}
