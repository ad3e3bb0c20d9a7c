//! Building blocks shared by both variants, each written once.
//!
//! Shapes use `B` = batch rows, `L`/`N` = tokens, `D` = model width (128), `H` = heads,
//! `W` = number of attention windows. All attention masks are precomputed additive biases
//! (0 = attend, [`crate::masks::LOCAL_MASK_VALUE`] = blocked in local attention (finite in every
//! float dtype; the reference fills `-f32::MAX`), `-inf` = blocked the way
//! PyTorch / HPTR fill), built on the host from plain boolean masks by [`crate::masks`].

mod attention;
mod attention_grad;
mod cross;
mod dropout;
mod ffn;
mod geglu_grad;
mod hptr;
mod layer_norm_grad;
mod layers;
mod linear_grad;
mod local;
mod post_norm;
mod tensors;

pub(crate) use attention::*;
pub use attention_grad::with_generic_autodiff;
pub(crate) use attention_grad::*;
pub(crate) use cross::*;
pub(crate) use dropout::*;
pub(crate) use ffn::*;
pub(crate) use geglu_grad::geglu_gate;
pub(crate) use hptr::*;
pub(crate) use layer_norm_grad::layer_norm_train;
pub(crate) use layers::*;
pub(crate) use linear_grad::linear;
pub(crate) use local::*;
pub(crate) use post_norm::*;
pub(crate) use tensors::*;
