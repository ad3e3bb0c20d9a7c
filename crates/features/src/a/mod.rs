//! Variant A (mlp-dec / RBT model): WOMD v1.0 `tf.Example` -> `vector_data` (stage 1) ->
//! environment tokens, ego tokens and future ground truth (stage 2).

pub mod augment;
pub mod example;
pub mod sample;
pub mod tokens;
pub mod vectorize;
