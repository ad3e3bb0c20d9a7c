//! Host-side construction of the additive attention biases from plain boolean masks.
//!
//! Memory stays O(tokens x window): the local biases are per window, never tokens x tokens.

use burn::tensor::{Device, Tensor, TensorData};

/// The fill value of masked local-attention logits. The reference (`local-attention`) uses
/// `-torch.finfo(float32).max`, which rounds to `-inf` in bf16 and f16 and turns a window whose
/// keys are all blocked into 0/0 = NaN there. -65504 (f16's largest finite magnitude) is finite
/// in f16, bf16 and f32 and gives the same attention as the reference's value in f32: blocked
/// logits are exactly this value (see [`LocalMask`]), so a fully blocked window is uniform with
/// either fill, and `exp(-65504 - max)` is 0 in every dtype wherever a real key exists.
pub const LOCAL_MASK_VALUE: f32 = -65504.0;

/// A local-attention mask in `masked_fill` form: logits become `logits * keep + bias`, so blocked
/// logits are exactly [`LOCAL_MASK_VALUE`] and receive no gradient (as with PyTorch's `masked_fill`).
#[derive(Debug, Clone)]
pub struct LocalMask<const D: usize> {
    /// 0 where allowed, [`LOCAL_MASK_VALUE`] where blocked.
    pub bias: Tensor<D>,
    /// 1 where allowed, 0 where blocked.
    pub keep: Tensor<D>,
}

impl<const D: usize> LocalMask<D> {
    /// Rows `start..start + len` (dim 0).
    pub fn rows(&self, start: usize, len: usize) -> Self {
        Self {
            bias: self.bias.clone().narrow(0, start, len),
            keep: self.keep.clone().narrow(0, start, len),
        }
    }
}

fn local_mask<const D: usize>(bias: Vec<f32>, shape: [usize; D], device: &Device) -> LocalMask<D> {
    let keep = bias
        .iter()
        .map(|&b| if b == 0.0 { 1.0 } else { 0.0 })
        .collect();
    LocalMask {
        bias: mask_tensor(bias, shape, device),
        keep: mask_tensor(keep, shape, device),
    }
}

/// Mask for model A's block-local attention: for window `w`, slot `j` of the 3·`window` look-around
/// keys is blocked when it lies outside the sequence or its key is padding.
/// `valid`: [b, n] (true = real). Shape [b, W, 1, 3·window] with W = ceil(n / window).
pub fn block_local_mask(
    valid: &[bool],
    b: usize,
    n: usize,
    window: usize,
    device: &Device,
) -> LocalMask<4> {
    let w = n.div_ceil(window);
    let s3 = 3 * window;
    let mut out = vec![0.0f32; b * w * s3];
    for bi in 0..b {
        for wi in 0..w {
            for j in 0..s3 {
                let pos = (wi * window + j) as isize - window as isize;
                let ok = pos >= 0 && (pos as usize) < n && valid[bi * n + pos as usize];
                if !ok {
                    out[(bi * w + wi) * s3 + j] = LOCAL_MASK_VALUE;
                }
            }
        }
    }
    local_mask(out, [b, w, 1, s3], device)
}

/// Mask for model B's `LocalMHA` with the exact ±`window` window.
/// `valid`: [b, n]. Shape [b, 1, W, window, 3·window].
pub fn exact_local_mask(
    valid: &[bool],
    b: usize,
    n: usize,
    window: usize,
    device: &Device,
) -> LocalMask<5> {
    let w = n.div_ceil(window);
    let s3 = 3 * window;
    let mut out = vec![0.0f32; b * w * window * s3];
    for bi in 0..b {
        for wi in 0..w {
            for i in 0..window {
                for j in 0..s3 {
                    let pos = (wi * window + j) as isize - window as isize;
                    let in_seq = pos >= 0 && (pos as usize) < n;
                    // look-around padding slots (outside the padded sequence) are masked too
                    let rel = j as isize - window as isize - i as isize;
                    let in_window = rel.abs() <= window as isize;
                    let ok = in_seq && in_window && valid[bi * n + pos as usize];
                    if !ok {
                        out[((bi * w + wi) * window + i) * s3 + j] = LOCAL_MASK_VALUE;
                    }
                }
            }
        }
    }
    local_mask(out, [b, 1, w, window, s3], device)
}

/// Key bias for a dense attention: `fill` at blocked keys. `blocked`: [b, lk]. Returns [b, 1, 1, lk].
pub fn key_bias(blocked: &[bool], b: usize, lk: usize, fill: f32, device: &Device) -> Tensor<4> {
    let v = blocked
        .iter()
        .map(|&x| if x { fill } else { 0.0 })
        .collect();
    mask_tensor(v, [b, 1, 1, lk], device)
}

/// HPTR key mask from `valid`: [b, lk] (true = valid key).
pub(crate) fn hptr_mask(valid: &[bool], b: usize, lk: usize, device: &Device) -> HptrMask {
    let mut bias = vec![0.0f32; b * lk];
    let mut any = vec![0.0f32; b];
    for bi in 0..b {
        let row = &valid[bi * lk..(bi + 1) * lk];
        if row.iter().any(|&x| x) {
            any[bi] = 1.0;
            for (j, &ok) in row.iter().enumerate() {
                if !ok {
                    bias[bi * lk + j] = f32::NEG_INFINITY;
                }
            }
        }
    }
    HptrMask {
        bias: mask_tensor(bias, [b, 1, 1, lk], device),
        any: mask_tensor(any, [b, 1, 1], device),
    }
}

/// Per-row keep factor [b, l, 1] from `valid`: [b, l].
pub(crate) fn keep(valid: &[bool], b: usize, l: usize, device: &Device) -> Tensor<3> {
    let v = valid.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect();
    mask_tensor(v, [b, l, 1], device)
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

/// A mask tensor from host values (masks are built on the host, then uploaded once).
fn mask_tensor<const D: usize>(values: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

impl HptrMask {
    /// Rows `start..start + len` (dim 0).
    pub(crate) fn rows(&self, start: usize, len: usize) -> Self {
        Self {
            bias: self.bias.clone().narrow(0, start, len),
            any: self.any.clone().narrow(0, start, len),
        }
    }
}
