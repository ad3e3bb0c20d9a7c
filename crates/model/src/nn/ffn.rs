//! Feed-forward blocks: GEGLU (model B), the ReLU MLP (model A), and their row-chunked
//! evaluation.

use super::{Dropout, Kernel, LayerNorm, Linear, geglu_gate, host_training_applies, kernel_for};
use crate::weights::{Named, ParamVisitor, join};
use burn::module::Module;
use burn::tensor::activation::{gelu, relu};
use burn::tensor::{Device, Tensor, TensorData};

/// GEGLU feed-forward: LN -> Linear(D -> 2F, no bias) -> x * GELU(gate) -> Linear(F -> D, no bias).
/// Reference keys `0` (norm), `1` (first linear), `4` (second linear).
#[derive(Module, Debug)]
pub(crate) struct GegluFfn {
    pub(crate) norm: LayerNorm,
    pub(crate) l1: Linear,
    pub(crate) l2: Linear,
}

impl GegluFfn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            norm: LayerNorm::new(d, 1e-5, device),
            l1: Linear::new(d, 2 * inner, false, device),
            l2: Linear::new(inner, d, false, device),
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
            let a = super::linear(x.clone(), wx.clone(), None);
            let g = super::linear(x, wg.clone(), None);
            let gated = if kernel_for(&a, drop, false) == Kernel::Host {
                let (dims, device) = (a.dims(), a.device());
                let mut av = crate::to_vec(a);
                crate::host_math::geglu_in_place(&mut av, &crate::to_vec(g));
                Tensor::<2>::from_data(TensorData::new(av, dims), &device)
            } else if host_training_applies(&a) {
                geglu_gate(a, g, drop)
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

/// Two-layer feed-forward with ReLU (`Sequential(Linear, ReLU, Linear)`, keys `0`, `2`).
#[derive(Module, Debug)]
pub(crate) struct Ffn {
    pub(crate) l1: Linear,
    pub(crate) l2: Linear,
}

impl Ffn {
    pub(crate) fn new(d: usize, inner: usize, device: &Device) -> Self {
        Self {
            l1: Linear::new(d, inner, true, device),
            l2: Linear::new(inner, d, true, device),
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

/// Rows per chunk of the row-chunked feed-forward layers: the wide hidden activations of one
/// chunk stay in cache instead of streaming a `[rows, hidden]` buffer through memory.
const FFN_CHUNK_ROWS: usize = 256;

/// Apply a row-wise function to `x` in chunks of at most [`FFN_CHUNK_ROWS`] rows; outside autodiff the
/// chunks run in parallel on the rayon pool (the CPU backend runs elementwise ops on the calling
/// thread, so this is what uses every core when the batch has a single sample).
///
/// Under autodiff `f` sees all rows at once: the graph keeps every chunk's activations anyway,
/// and each chunk's `narrow` has a backward that zero-fills a gradient of the *whole* input and
/// adds them all up, quadratic in the rows (a quarter of a `tra-dec-b` training step).
/// x: [B, N, D] -> [B, N, D'] (f maps [r, D] -> [r, D'])
pub(crate) fn by_row_chunks(x: Tensor<3>, f: impl Fn(Tensor<2>) -> Tensor<2> + Sync) -> Tensor<3> {
    use rayon::prelude::*;
    let [b, n, d] = x.dims();
    let rows = b * n;
    let flat = x.reshape([rows, d]);
    let out = if rows <= FFN_CHUNK_ROWS || flat.is_autodiff() {
        f(flat)
    } else {
        // An even number of near-equal chunks: equal halves for two threads.
        let mut n_chunks = rows.div_ceil(FFN_CHUNK_ROWS);
        n_chunks += n_chunks % 2;
        let chunk = rows.div_ceil(n_chunks);
        let chunks: Vec<Tensor<2>> = (0..rows)
            .step_by(chunk)
            .map(|s| flat.clone().narrow(0, s, chunk.min(rows - s)))
            .collect();
        let parts = if crate::parallel::splittable(&flat) {
            chunks
                .into_par_iter()
                .map(|c| crate::parallel::beside_others(|| f(c)))
                .collect()
        } else {
            chunks.into_iter().map(&f).collect()
        };
        Tensor::cat(parts, 0)
    };
    let d_out = out.dims()[1];
    out.reshape([b, n, d_out])
}
