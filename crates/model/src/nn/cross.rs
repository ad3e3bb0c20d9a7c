//! vit-pytorch's CrossTransformer (both variants fuse their local and RED tokens with it).

use super::{Dropout, LayerNorm, Linear, heads, merge, sdpa};
use crate::weights::{Named, ParamVisitor, join};
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// vit-pytorch CrossTransformer attention of one cls token over `[LN(cls); patches]`.
#[derive(Module, Debug)]
pub(crate) struct CrossAttn {
    pub(crate) norm: LayerNorm,
    pub(crate) to_q: Linear,
    pub(crate) to_kv: Linear,
    pub(crate) to_out: Linear,
    pub(crate) heads: usize,
}

impl CrossAttn {
    pub(crate) fn new(d: usize, heads: usize, device: &Device) -> Self {
        Self {
            norm: LayerNorm::new(d, 1e-5, device),
            to_q: Linear::new(d, d, false, device),
            to_kv: Linear::new(d, 2 * d, false, device),
            to_out: Linear::new(d, d, true, device),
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
