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
pub mod error;
mod host_attention;
mod host_math;
pub mod infer;
pub mod inputs;
pub mod loss;
pub mod masks;
pub mod model_a;
pub mod model_b;
pub mod mpa;
mod nn;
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
pub use inputs::{ModelAInputs, ModelBInputs};
pub use model_a::RedMotionA;
pub use model_b::RedMotionB;
pub use store::{HostData, HostTensor, TensorMap};

/// The CPU device used by default (burn's pure-Rust `flex` backend).
pub fn cpu() -> Device {
    Device::flex()
}

/// Host copy of a float tensor's values.
pub fn to_vec<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap_or_default()
}
