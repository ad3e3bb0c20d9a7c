//! Model inputs for both RedMotion variants, equal to the reference preprocessing.
//!
//! - [`a`]: variant A (mlp-dec / RBT): WOMD v1.0 `tf.Example` -> `vector_data` -> tokens.
//! - [`b`]: variant B (tra-dec, HPTR pipeline): `Scenario` -> packed scene -> agent-centric
//!   inputs.
//! - [`frame`]: the agent-centric frame and the transform of predictions back to world.
//! - [`kinematics`]: the constant-velocity and multimodal kinematic baselines' extrapolation.
//! - [`tensor`]: plain arrays and safetensors files (fixture layout).
//! - [`export`]: the `redmotion features` command as a library function.
//! - [`stream`]: multi-threaded sample streams (both variants) with a shuffle buffer for training.
//! - [`source`]: record-kind detection (tf.Example vs Scenario) per shard.
//!
//! No ML dependency: outputs are plain `Vec` + shape arrays.

pub mod a;
pub mod b;
pub mod error;
pub mod export;
pub mod f16round;
pub mod frame;
pub mod kinematics;
pub mod rng;
pub mod source;
pub mod stream;
pub mod subset;
pub mod tensor;

pub use error::{FeatureError, Result};
