//! Dropout, with the keep mask drawn on the host for CPU tensors.
//!
//! Why: burn 0.22's `random_like(Bernoulli)` draws every element through ChaCha and a
//! distribution sampler. In profiles of one training step on 2 cores that was 12 % of variant
//! B's step (`tra-dec-b`, 2 scenes) and 3.5 % of variant A's (`paper-a`, batch 8). Here one
//! draw from burn's seeded generator (so `Device::seed` still makes a run reproducible) seeds a
//! counter-based generator (SplitMix64 of the element index), whose mask is the same whatever
//! the thread count, and the mask already holds the `1/(1-p)` scale, so the whole dropout is
//! one multiplication. Other devices and dtypes keep burn's Bernoulli draw.

use super::from_host;
use burn::tensor::{DType, Device, Distribution, Tensor};
use rayon::prelude::*;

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

/// SplitMix64's output function of one counter value.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A dropout mask by its generator: what an op stores instead of the mask itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DropMask {
    /// Seed of the counter-based generator.
    pub(crate) seed: u64,
    /// Keep probability, in (0, 1].
    pub(crate) keep: f64,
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

/// Elements per parallel task (a multiple of 4, so that each task starts on a whole draw).
const MASK_CHUNK: usize = 1 << 16;

/// The scaled keep mask of `n` elements: `1/keep` with probability `keep` (to 1/65536), else
/// 0; it depends on nothing but (seed, n, keep) ([`fill_keep_mask`] says how).
pub(crate) fn keep_mask(seed: u64, n: usize, keep: f64) -> Vec<f32> {
    let mut mask = vec![0f32; n];
    let m = DropMask { seed, keep };
    mask.par_chunks_mut(MASK_CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| fill_keep_mask(m, c * MASK_CHUNK, chunk));
    mask
}

/// Elements `first .. first + out.len()` of the mask [`keep_mask`] gives for `m`: element `i`
/// is kept iff 16-bit lane `i % 4` of draw `i / 4` is below `round(keep · 2^16)`, so the keep
/// probability is that threshold / 65536 (0.9 -> 0.899994); four elements per hash keep the
/// generator at a few per cent of a training step.
pub(crate) fn fill_keep_mask(m: DropMask, first: usize, out: &mut [f32]) {
    let threshold = (m.keep.clamp(0.0, 1.0) * 65_536.0).round() as u64;
    let scale = (1.0 / m.keep) as f32;
    let draw = |j: usize| {
        splitmix64(
            m.seed
                .wrapping_add((j as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93)),
        )
    };
    let value = |r: u64, lane: usize| {
        if (r >> (16 * lane)) & 0xFFFF < threshold {
            scale
        } else {
            0.0
        }
    };
    // The head up to the next multiple of 4, then whole draws.
    let lead = ((4 - first % 4) % 4).min(out.len());
    let (head, body) = out.split_at_mut(lead);
    for (k, v) in head.iter_mut().enumerate() {
        let i = first + k;
        *v = value(draw(i / 4), i % 4);
    }
    let start = (first + lead) / 4;
    for (j, quad) in body.chunks_mut(4).enumerate() {
        let r = draw(start + j);
        for (lane, v) in quad.iter_mut().enumerate() {
            *v = value(r, lane);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_keeps_the_expected_share_with_the_scale() {
        for keep in [0.9, 0.5, 0.1] {
            let n = 200_001;
            let m = keep_mask(7, n, keep);
            let scale = (1.0 / keep) as f32;
            assert!(m.iter().all(|&v| v == 0.0 || v == scale));
            let kept = m.iter().filter(|&&v| v > 0.0).count() as f64 / n as f64;
            // 5 binomial standard deviations.
            let sd = (keep * (1.0 - keep) / n as f64).sqrt();
            assert!((kept - keep).abs() < 5.0 * sd, "keep {keep}: kept {kept}");
            // The scale keeps the mean: E[mask] = 1.
            let mean = m.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
            assert!(
                (mean - 1.0).abs() < 5.0 * sd / keep,
                "keep {keep}: mean {mean}"
            );
        }
    }

    #[test]
    fn mask_depends_only_on_its_seed() {
        let a = keep_mask(11, 300_000, 0.7);
        assert_eq!(a, keep_mask(11, 300_000, 0.7));
        assert_ne!(a, keep_mask(12, 300_000, 0.7));
        // A prefix of a longer mask is the shorter mask: tasks do not shift the stream.
        assert_eq!(&keep_mask(11, 400_000, 0.7)[..300_000], &a[..]);
        // Any window, odd starts included, is that window of the whole mask.
        let m = DropMask {
            seed: 11,
            keep: 0.7,
        };
        for (first, len) in [
            (0, 5),
            (1, 4),
            (2, 1),
            (3, 9),
            (65_535, 3),
            (131_071, 70_000),
        ] {
            let mut part = vec![0f32; len];
            fill_keep_mask(m, first, &mut part);
            assert_eq!(part, &a[first..first + len], "window {first}+{len}");
        }
        // Neighbouring elements are not correlated (both halves of a draw are used).
        let both = a
            .chunks(2)
            .filter(|p| p.len() == 2 && p[0] > 0.0 && p[1] > 0.0)
            .count();
        let share = both as f64 / 150_000.0;
        assert!(
            (share - 0.49).abs() < 0.01,
            "P(both kept) {share}, expected 0.49"
        );
    }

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
