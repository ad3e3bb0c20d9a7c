//! `redmotion infer`: run a network on input tensors named like the fixtures' `a-inputs` /
//! `b-inputs` and write the outputs under the fixture names.

use std::path::Path;
use std::str::FromStr;

use burn::tensor::activation::softmax;
use features::b::batch::BNetworkInputs;

use crate::config::{ModelAConfig, ModelBConfig, Projector};
use crate::error::{ModelError, Result};
use crate::inputs::{BTensors, ModelAInputs, read_b_inputs};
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
pub fn infer_b(model: &RedMotionB, inputs: &BNetworkInputs) -> Result<(TensorMap, Vec<usize>)> {
    let device = device_of(model);
    let batch = BTensors::new(inputs, model.config(), &device)?;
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

/// One training step's loss and gradients under the fixture names (`a-grads` /
/// `b-grads`): the loss (`loss.nll_mean` for A; `loss.hptr_nll.{loss, error_pos, error_conf,
/// counter_traj, counter_conf}` and the hard1 `loss.per_agent.winner` for B), and for every
/// parameter with a gradient `gradnorm.<key>` (L2 norm accumulated in float64) and
/// `grad.<key>`, plus `gradnorm.__total__`.
#[derive(Debug, Clone)]
pub struct GradSummary {
    /// The loss the gradients are of.
    pub loss: f32,
    /// Parameters that received a gradient.
    pub parameters: usize,
    /// sqrt of the sum of every squared gradient norm.
    pub total_norm: f64,
}

/// The gradient entries of `grads` (reference keys) added to `map`; returns (count, total norm).
fn put_grads(map: &mut TensorMap, grads: TensorMap) -> (usize, f64) {
    let mut total = 0f64;
    let n = grads.tensors.len();
    for (key, t) in grads.tensors {
        let sq: f64 = t.to_f32().iter().map(|v| (*v as f64).powi(2)).sum();
        total += sq;
        map.insert(
            format!("gradnorm.{key}"),
            HostTensor::f32(vec![], vec![sq.sqrt() as f32]),
        );
        map.insert(format!("grad.{key}"), t);
    }
    map.insert(
        "gradnorm.__total__",
        HostTensor::f32(vec![], vec![total.sqrt() as f32]),
    );
    (n, total.sqrt())
}

/// Variant A's training step on `inputs` (with `future_ego_trajectory.{trajectory,
/// is_available}`): train-mode forward with dropout 0, batch-mean MotionCNN NLL, backward.
/// `model` must live on an autodiff device.
pub fn grads_a(model: &RedMotionA, inputs: &TensorMap) -> Result<(TensorMap, GradSummary)> {
    use burn::tensor::{Tensor, TensorData};
    let device = device_of(model);
    let x = ModelAInputs::from_tensors(inputs)?;
    let (b, h) = (x.batch, model.config().horizon);
    let gt = inputs.require(
        "future_ego_trajectory.trajectory",
        &[Some(b), Some(h), Some(2)],
    )?;
    let av = inputs.require("future_ego_trajectory.is_available", &[Some(b), Some(h)])?;
    let gt = Tensor::<3>::from_data(TensorData::new(gt.to_f32(), [b, h, 2]), &device);
    let av = Tensor::<2>::from_data(TensorData::new(av.to_f32(), [b, h]), &device);
    let out = model.forward_train(&x.to_batch(model.config(), &device)?);
    let loss = crate::loss::motion_cnn_nll(gt, out.traj, out.conf_logits, av).mean();
    let value = to_vec(loss.clone())[0];
    let mut map = TensorMap::new();
    map.insert("loss.nll_mean", HostTensor::f32(vec![], vec![value]));
    let (parameters, total_norm) = put_grads(&mut map, model.grads(&loss.backward()));
    Ok((
        map,
        GradSummary {
            loss: value,
            parameters,
            total_norm,
        },
    ))
}

/// Variant B's training step on `inputs` (with `gt_pos`, `gt_valid`, `ref_role`): train-mode
/// forward with dropout 0, HPTR NLL (hard1, agents with any role), backward. `model` must
/// live on an autodiff device.
pub fn grads_b(model: &RedMotionB, inputs: &TensorMap) -> Result<(TensorMap, GradSummary)> {
    let device = device_of(model);
    let c = model.config();
    let x = read_b_inputs(inputs, c)?;
    let (s, nt, h) = (x.scenes, x.n_target, c.horizon);
    let gt = inputs.require("gt_pos", &[Some(s), Some(nt), Some(h), Some(2)])?;
    let valid = inputs.require("gt_valid", &[Some(s), Some(nt), Some(h)])?;
    let role = inputs.require("ref_role", &[Some(s), Some(nt), Some(3)])?;
    let has_role: Vec<bool> = role
        .to_bool()
        .chunks(3)
        .map(|r| r.iter().any(|&v| v))
        .collect();
    let out = model.forward_train(&BTensors::new(&x, c, &device)?);
    let [_, _, _, k, hp, f] = out.pred.dims();
    let nll = crate::loss::hptr_nll(
        out.pred.reshape([s * nt, k, hp, f]),
        out.conf_logits.reshape([s * nt, k]),
        &gt.to_f32(),
        &valid.to_bool(),
        &has_role,
        &device,
    )?;
    let value = to_vec(nll.loss.clone())[0];
    let mut map = TensorMap::new();
    let scalar = |v: f32| HostTensor::f32(vec![], vec![v]);
    map.insert("loss.hptr_nll.loss", scalar(value));
    map.insert(
        "loss.hptr_nll.error_pos",
        scalar(to_vec(nll.error_pos.clone())[0]),
    );
    map.insert(
        "loss.hptr_nll.error_conf",
        scalar(to_vec(nll.error_conf.clone())[0]),
    );
    map.insert("loss.hptr_nll.counter_traj", scalar(nll.counter_traj));
    map.insert("loss.hptr_nll.counter_conf", scalar(nll.counter_conf));
    map.insert(
        "loss.per_agent.winner",
        HostTensor::i64(vec![s, nt], nll.winner.clone()),
    );
    let (parameters, total_norm) = put_grads(&mut map, model.grads(&nll.loss.backward()));
    Ok((
        map,
        GradSummary {
            loss: value,
            parameters,
            total_norm,
        },
    ))
}

/// `redmotion infer --grads FILE`: one training step of the reference weights at
/// `weights_path` on `inputs_path` (which must hold the ground truth), in f32 on `device`'s
/// autodiff backend, written to `out_path` under the fixture names ([`grads_a`], [`grads_b`]).
pub fn run_grads(
    variant: Variant,
    weights_path: &Path,
    inputs_path: &Path,
    out_path: &Path,
    legacy_red_mask: bool,
    device: crate::device::DeviceSpec,
) -> Result<GradSummary> {
    let device = device.device().autodiff();
    let weights = TensorMap::read_weights(weights_path)?;
    let inputs = TensorMap::read_safetensors(inputs_path)?;
    let (map, summary) = match variant {
        Variant::A => {
            let mut cfg = config_a_for(&weights, legacy_red_mask);
            cfg.dropout = 0.0;
            grads_a(&RedMotionA::from_tensors(&cfg, &weights, &device)?, &inputs)?
        }
        Variant::B => {
            let mut cfg = ModelBConfig::tra_dec_b();
            cfg.dropout = 0.0;
            cfg.geglu_dropout = 0.0;
            grads_b(&RedMotionB::from_tensors(&cfg, &weights, &device)?, &inputs)?
        }
    };
    map.write_safetensors(out_path)?;
    Ok(summary)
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
            let x = read_b_inputs(&inputs, &cfg)?;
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
