//! Variant B (tra-dec, HPTR pipeline). Implemented so far: the stage-2 selections
//! ([`select`]) on top of torch's CPU `topk` with its exact tie order ([`topk`]), tested against
//! the reference's captured `sel/*` tensors. Packing (stage 1) and the feature vectors are not
//! implemented yet.

pub mod select;
pub mod topk;
