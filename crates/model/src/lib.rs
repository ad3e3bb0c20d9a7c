//! RedMotion networks on burn 0.22: variant A (`RedMotionCrossFusion`, mlp-dec, RBT heads) and
//! variant B (future-motion tra-dec), weight import from the reference PyTorch checkpoints
//! (safetensors / Lightning `.ckpt`) by their key names, losses, MPA rescoring, inference and
//! benchmarking entry points.
//!
//! Device-agnostic: every forward takes tensors created on a [`burn::tensor::Device`] chosen at
//! run time (`Device::flex()` on CPU; `.autodiff()` for gradients).

pub mod baseline;
pub mod bench;
pub mod config;
pub mod device;
mod dropout_mask;
pub mod error;
pub mod heads;
mod host_attention;
mod host_layer_norm;
mod host_linear;
mod host_math;
pub mod infer;
pub mod inputs;
pub mod loss;
pub mod masks;
pub mod model_a;
pub mod model_b;
mod nn;
pub use nn::with_generic_autodiff;
mod parallel;
pub mod precision;
pub mod pretrain;
pub mod pretrain_baselines;
pub mod seeded_rng;
pub mod store;
mod weights;

pub use burn::tensor::Device;
pub use config::{ModelAConfig, ModelBConfig, ModelConfig, Projector};
pub use error::{ModelError, Result, WeightMismatch};
pub use inputs::{BTensors, ModelAInputs, check_b_inputs, read_b_inputs};
pub use model_a::RedMotionA;
pub use model_b::RedMotionB;
pub use store::{HostData, HostTensor, TensorMap};

/// The CPU device used by default (burn's pure-Rust `flex` backend).
pub fn cpu() -> Device {
    Device::flex()
}

/// Host copy of a float tensor's values as f32 (any float dtype is converted); an error names
/// the dtype when the values cannot be read as floats (e.g. a quantized tensor).
pub fn try_to_vec<const D: usize>(t: burn::tensor::Tensor<D>) -> Result<Vec<f32>> {
    let data = t.into_data();
    let dtype = data.dtype();
    let shape = data.shape().to_vec();
    data.try_into_vec_as::<f32>()
        .map_err(|e| ModelError::Input {
            name: "tensor".into(),
            message: format!(
                "expected float values readable as f32, got a {dtype:?} tensor of shape \
                 {shape:?} ({e:?})"
            ),
        })
}

/// Host copy of a float tensor's values as f32, for tensors this crate made itself.
///
/// # Panics
/// When the values cannot be read as f32 ([`try_to_vec`] says why): a float tensor always can,
/// so this is a bug, never a silently empty result.
pub fn to_vec<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    try_to_vec(t).unwrap_or_else(|e| panic!("{e}"))
}
