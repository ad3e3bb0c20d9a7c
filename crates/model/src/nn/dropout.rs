//! Dropout, with the keep mask drawn on the host for CPU tensors.
//!
//! Why: burn 0.22's `random_like(Bernoulli)` draws every element through ChaCha and a
//! distribution sampler. In profiles of one training step on 2 cores that was 12 % of variant
//! B's step (`tra-dec-b`, 2 scenes) and 3.5 % of variant A's (`paper-a`, batch 8). Here one
//! draw from burn's seeded generator (so `Device::seed` still makes a run reproducible) seeds a
//! counter-based generator ([`crate::dropout_mask`]), whose mask is the same whatever the
//! thread count, and the mask already holds the `1/(1-p)` scale, so the whole dropout is one
//! multiplication. Other devices and dtypes keep burn's Bernoulli draw.

use super::from_host;
use crate::dropout_mask::{DropMask, keep_mask};
use burn::tensor::{DType, Device, Distribution, Tensor};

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
        let device = x.device();
        if device == crate::cpu() && x.dtype() == DType::F32 {
            let mask = keep_mask(draw_seed(&device), x.shape().num_elements(), keep);
            let dims = x.dims();
            return x * from_host(mask, dims, &device);
        }
        let m = x.random_like(Distribution::Bernoulli(keep));
        x * m.div_scalar(keep)
    }
}

/// A 63-bit seed from burn's generator of `device` (three 21-bit integers).
fn draw_seed(device: &Device) -> u64 {
    const SPAN: f64 = (1u64 << 21) as f64;
    let draw = Tensor::<1>::random([3], Distribution::Uniform(0.0, SPAN), device);
    draw.into_data().iter::<f64>().fold(0u64, |seed, v| {
        (seed << 21) | (v.floor() as u64 & ((1 << 21) - 1))
    })
}

impl Dropout {
    /// The mask generator of one application of this dropout on `device`, drawn from burn's
    /// generator as [`Dropout::apply`] does; `None` when inactive. Rate 1 is not representable
    /// (keep = 0) and is clamped to keep 1e-12.
    pub(crate) fn mask(self, device: &Device) -> Option<DropMask> {
        self.active().then(|| DropMask {
            seed: draw_seed(device),
            keep: (1.0 - self.p).max(1e-12),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dropout_is_reproducible_from_the_device_seed_and_differentiable() {
        let _section = crate::seeded_rng::exclusive();
        let device = crate::cpu().autodiff();
        let drop = Dropout::new(0.25);
        let x = || Tensor::<2>::ones([64, 33], &device).require_grad();
        device.seed(5);
        let (x1, y1) = {
            let x = x();
            (x.clone(), drop.apply(x.clone()))
        };
        device.seed(5);
        let y2 = drop.apply(x());
        let v1 = y1.clone().into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(v1, y2.into_data().try_to_vec::<f32>().unwrap());
        // A second draw without reseeding differs.
        let y3 = drop.apply(x());
        assert_ne!(v1, y3.into_data().try_to_vec::<f32>().unwrap());
        // d(sum y)/dx is the scaled mask itself.
        let grads = y1.sum().backward();
        let g = x1
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(g, v1);
    }
}
