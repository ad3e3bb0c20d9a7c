//! Dropout keep masks from a counter-based generator: what [`crate::nn::Dropout`] multiplies
//! by, and what the training kernels ([`crate::host_attention::train`]) regenerate in their
//! backward instead of storing the mask. SplitMix64 of the element's draw index, so a mask
//! depends on nothing but its seed, length and keep probability (not on the thread count).
//!
//! Allows `unsafe` only through [`crate::host_math::vectorised`] (run-time CPU dispatch: with
//! AVX-512 DQ's 64-bit multiplies the generator runs 4x faster than scalar code).
#![allow(unsafe_code)]

use crate::host_math::vectorised;
use rayon::prelude::*;

/// SplitMix64's output function of one counter value.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Counter step between draws (odd, so draws `j` map one to one onto SplitMix64 inputs).
const DRAW_STRIDE: u64 = 0xD6E8_FEB8_6659_FD93;

/// A dropout mask by its generator: what an op stores instead of the mask itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DropMask {
    /// Seed of the counter-based generator.
    pub(crate) seed: u64,
    /// Keep probability, in (0, 1].
    pub(crate) keep: f64,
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
    // The head up to the next multiple of 4, then whole draws, then the tail of one draw.
    let lead = ((4 - first % 4) % 4).min(out.len());
    let (head, body) = out.split_at_mut(lead);
    for (k, v) in head.iter_mut().enumerate() {
        let i = first + k;
        *v = lane_value(draw(m.seed, i / 4), i % 4, threshold, scale);
    }
    let start = (first + lead) / 4;
    let whole = body.len() / 4 * 4;
    let (quads, tail) = body.split_at_mut(whole);
    whole_draws(m.seed, start, threshold, scale, quads);
    let r = draw(m.seed, start + whole / 4);
    for (lane, v) in tail.iter_mut().enumerate() {
        *v = lane_value(r, lane, threshold, scale);
    }
}

/// Draw `j` of the generator seeded with `seed`.
#[inline(always)]
fn draw(seed: u64, j: usize) -> u64 {
    splitmix64(seed.wrapping_add((j as u64).wrapping_mul(DRAW_STRIDE)))
}

/// The mask value of 16-bit lane `lane` of draw `r`.
#[inline(always)]
fn lane_value(r: u64, lane: usize, threshold: u64, scale: f32) -> f32 {
    if (r >> (16 * lane)) & 0xFFFF < threshold {
        scale
    } else {
        0.0
    }
}

vectorised! {
    /// `out` (a multiple of 4 long) from draws `start ..`: the body of [`fill_keep_mask`].
    fn whole_draws(seed: u64, start: usize, threshold: u64, scale: f32, out: &mut [f32]) {
        for (j, quad) in out.chunks_exact_mut(4).enumerate() {
            let r = draw(seed, start + j);
            for (lane, v) in quad.iter_mut().enumerate() {
                *v = lane_value(r, lane, threshold, scale);
            }
        }
    }
}

/// Elements needed on the stack by [`apply_keep_mask`] at a time.
const MASK_PIECE: usize = 1 << 10;

/// In place: `out *= ` elements `first .. first + out.len()` of `m`'s mask (no-op for `None`),
/// drawn piece by piece on the stack instead of materialising the mask.
pub(crate) fn apply_keep_mask(m: Option<DropMask>, first: usize, out: &mut [f32]) {
    let Some(m) = m else { return };
    let mut mask = [0f32; MASK_PIECE];
    for (p, piece) in out.chunks_mut(MASK_PIECE).enumerate() {
        let mask = &mut mask[..piece.len()];
        fill_keep_mask(m, first + p * MASK_PIECE, mask);
        for (v, &k) in piece.iter_mut().zip(mask.iter()) {
            *v *= k;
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

    /// The definition, one element at a time: what the vectorised generator must reproduce.
    #[test]
    fn mask_is_its_definition_element_by_element() {
        for (seed, keep) in [(0u64, 0.9), (42, 0.5), (u64::MAX, 0.1)] {
            let n = 4_099;
            let threshold = (keep * 65_536.0_f64).round() as u64;
            let scale = (1.0 / keep) as f32;
            let want: Vec<f32> = (0..n)
                .map(|i| {
                    let r = splitmix64(seed.wrapping_add((i as u64 / 4).wrapping_mul(DRAW_STRIDE)));
                    if (r >> (16 * (i % 4))) & 0xFFFF < threshold {
                        scale
                    } else {
                        0.0
                    }
                })
                .collect();
            assert_eq!(keep_mask(seed, n, keep), want, "seed {seed}");
            for first in [1, 2, 3, 5, 4_090] {
                let mut part = vec![0f32; n - first];
                fill_keep_mask(DropMask { seed, keep }, first, &mut part);
                assert_eq!(part, &want[first..], "seed {seed} from {first}");
            }
        }
    }

    #[test]
    fn applying_a_mask_window_multiplies_by_it() {
        let m = DropMask { seed: 9, keep: 0.6 };
        let n = 3 * MASK_PIECE + 7;
        let whole = keep_mask(m.seed, n + 5, m.keep);
        let mut x: Vec<f32> = (0..n).map(|i| 1.0 + i as f32).collect();
        apply_keep_mask(Some(m), 5, &mut x);
        for (i, v) in x.iter().enumerate() {
            assert_eq!(*v, (1.0 + i as f32) * whole[5 + i], "element {i}");
        }
        let mut y = vec![2.0f32; 10];
        apply_keep_mask(None, 0, &mut y);
        assert_eq!(y, vec![2.0; 10]);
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
}
