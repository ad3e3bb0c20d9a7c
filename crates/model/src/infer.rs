//! `redmotion infer`: run a network on input tensors named like the fixtures' `a-inputs` /
//! `b-inputs` and write the outputs under the fixture names.

use std::path::Path;
use std::str::FromStr;

use burn::tensor::activation::softmax;

use crate::config::{ModelAConfig, ModelBConfig, Projector};
use crate::error::{ModelError, Result};
use crate::inputs::{ModelAInputs, ModelBInputs};
use crate::model_a::RedMotionA;
use crate::model_b::RedMotionB;
use crate::store::{HostTensor, TensorMap};
use crate::to_vec;

/// Which network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// `RedMotionCrossFusion` (mlp-dec).
    A,
    /// future-motion tra-dec.
    B,
}

impl FromStr for Variant {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "a" => Ok(Self::A),
            "b" => Ok(Self::B),
            other => Err(ModelError::Config(format!(
                "unknown variant `{other}` (a or b)"
            ))),
        }
    }
}

/// What [`run`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct InferSummary {
    /// The variant run.
    pub variant: Variant,
    /// Batch rows (A: samples, B: scenes × targets).
    pub rows: usize,
    /// Names of the tensors written.
    pub written: Vec<String>,
    /// Rows whose outputs contain a non-finite value (only possible with the legacy mask).
    pub non_finite_rows: Vec<usize>,
}

/// The paper-A configuration adapted to a checkpoint: projector kind and horizon are read off
/// the stored shapes (K = 6 assumed).
pub fn config_a_for(weights: &TensorMap, legacy_red_mask: bool) -> ModelAConfig {
    let mut c = ModelAConfig::paper_a();
    c.legacy_inverted_red_mask = legacy_red_mask;
    c.projector = match weights
        .get("projection_head.0.weight")
        .map(|t| t.shape.clone())
    {
        None => Projector::None,
        Some(s) if s.len() == 2 && s[1] == c.learned_feats * c.red_tokens => Projector::Learned,
        Some(_) => Projector::MeanVar,
    };
    if let Some(t) = weights.get("motion_head.1.weight") {
        let out = t.shape.first().copied().unwrap_or(0);
        let k = c.proposals;
        if out > k && (out - k).is_multiple_of(2 * k) {
            c.horizon = (out - k) / (2 * k);
        }
    }
    c
}

/// The device a network's parameters live on (the CPU for a network without any).
fn device_of<M: burn::module::Module>(model: &M) -> burn::tensor::Device {
    model
        .devices()
        .into_iter()
        .next()
        .unwrap_or_else(crate::cpu)
}

/// Run variant A on `inputs` on the network's device, returning the output tensors (f32).
pub fn infer_a(model: &RedMotionA, inputs: &ModelAInputs) -> Result<(TensorMap, Vec<usize>)> {
    let device = device_of(model);
    let batch = inputs.to_batch(model.config(), &device)?;
    let out = model.forward(&batch);
    let [b, k, p, _] = out.traj.dims();
    let logits = to_vec(out.conf_logits.clone());
    let soft = to_vec(softmax(out.conf_logits, 1));
    let traj = to_vec(out.traj);
    let non_finite = (0..b)
        .filter(|&r| {
            !logits[r * k..(r + 1) * k].iter().all(|x| x.is_finite())
                || !traj[r * k * p * 2..(r + 1) * k * p * 2]
                    .iter()
                    .all(|x| x.is_finite())
        })
        .collect();
    let mut m = TensorMap::new();
    m.insert("conf_logits", HostTensor::f32(vec![b, k], logits));
    m.insert("conf_softmax", HostTensor::f32(vec![b, k], soft));
    m.insert("traj", HostTensor::f32(vec![b, k, p, 2], traj));
    Ok((m, non_finite))
}

/// Run variant B on `inputs` on the network's device, returning the output tensors (f32).
pub fn infer_b(model: &RedMotionB, inputs: &ModelBInputs) -> Result<(TensorMap, Vec<usize>)> {
    let device = device_of(model);
    let batch = inputs.to_batch(model.config(), &device)?;
    let out = model.forward(&batch);
    let [_, s, nt, k] = out.conf_logits.dims();
    let h = out.pred.dims()[4];
    let logits = to_vec(out.conf_logits.clone());
    let soft = to_vec(softmax(out.conf_logits, 3));
    let pred = to_vec(out.pred);
    let non_finite = (0..s * nt)
        .filter(|&r| {
            !pred[r * k * h * 5..(r + 1) * k * h * 5]
                .iter()
                .all(|x| x.is_finite())
        })
        .collect();
    let mut m = TensorMap::new();
    m.insert("conf_logits", HostTensor::f32(vec![1, s, nt, k], logits));
    m.insert("conf_softmax", HostTensor::f32(vec![1, s, nt, k], soft));
    m.insert("pred", HostTensor::f32(vec![1, s, nt, k, h, 5], pred));
    m.insert("valid", HostTensor::bool(vec![s, nt], out.valid));
    Ok((m, non_finite))
}

/// `redmotion infer --variant a|b --weights FILE --inputs FILE.safetensors --out FILE.safetensors
/// [--legacy-red-mask] [--device D] [--precision P]`. Weights: safetensors or Lightning `.ckpt`
/// with the reference keys. `legacy_red_mask` only affects variant A. The network runs on
/// `device` in `precision` ([`crate::precision`]; chosen before the device's first tensor).
pub fn run(
    variant: Variant,
    weights_path: &Path,
    inputs_path: &Path,
    out_path: &Path,
    legacy_red_mask: bool,
    device: crate::device::DeviceSpec,
    precision: crate::precision::Precision,
) -> Result<InferSummary> {
    use crate::precision::cast_float_params;
    let device = crate::precision::device_in(device, precision)?;
    let weights = TensorMap::read_weights(weights_path)?;
    let inputs = TensorMap::read_safetensors(inputs_path)?;
    let (map, non_finite_rows, rows) = match variant {
        Variant::A => {
            let cfg = config_a_for(&weights, legacy_red_mask);
            let model = cast_float_params(
                RedMotionA::from_tensors(&cfg, &weights, &device)?,
                precision,
            );
            let x = ModelAInputs::from_tensors(&inputs)?;
            let (m, nf) = infer_a(&model, &x)?;
            (m, nf, x.batch)
        }
        Variant::B => {
            let cfg = ModelBConfig::tra_dec_b();
            let model = cast_float_params(
                RedMotionB::from_tensors(&cfg, &weights, &device)?,
                precision,
            );
            let x = ModelBInputs::from_tensors(&inputs, &cfg)?;
            let (m, nf) = infer_b(&model, &x)?;
            (m, nf, x.n_batch())
        }
    };
    map.write_safetensors(out_path)?;
    Ok(InferSummary {
        variant,
        rows,
        written: map.tensors.keys().cloned().collect(),
        non_finite_rows,
    })
}
