//! The network being trained, its loss on a batch, stable parameter ids and global-norm
//! gradient clipping.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use features::b::batch::BBatch;
use features::stream::ABatch;
use model::baseline::BaselineModel;
use model::model_a::AOutput;
use model::{ModelAConfig, ModelAInputs, ModelConfig, RedMotionA, RedMotionB};

use crate::config::{Objective, OptimizerConfig};
use crate::error::{Result, TrainError};

/// A network under training.
#[derive(Debug, Clone)]
// One value per run (not stored in bulk), so the size difference of the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum TrainedNetwork {
    /// Variant A.
    A(RedMotionA),
    /// Variant B.
    B(RedMotionB),
    /// The RedMotion baseline (trained on variant-A batches).
    Baseline(BaselineModel),
}

/// A batch of either variant.
#[derive(Debug, Clone)]
// One value per run (not stored in bulk), so the size difference of the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Batch {
    /// Variant-A samples (one per target agent).
    A(ABatch),
    /// Variant-B scenes (8 targets each).
    B(BBatch),
}

impl Batch {
    /// Samples in the batch (A: agents, B: scenes).
    pub fn size(&self) -> usize {
        match self {
            Batch::A(b) => b.size,
            Batch::B(b) => b.size(),
        }
    }
}

impl TrainedNetwork {
    /// A freshly initialised network on `device` (seed the device first for determinism).
    pub fn new(config: &ModelConfig, device: &Device) -> Result<Self> {
        match config {
            ModelConfig::A(c) => Ok(TrainedNetwork::A(renumber(RedMotionA::new(c, device)?))),
            ModelConfig::B(c) => Ok(TrainedNetwork::B(renumber(RedMotionB::new(c, device)?))),
            ModelConfig::Baseline(c) => Ok(TrainedNetwork::Baseline(renumber(BaselineModel::new(
                c, device,
            )?))),
        }
    }

    /// Weights from a safetensors / `.ckpt` file with the reference key names.
    pub fn load(config: &ModelConfig, path: &std::path::Path, device: &Device) -> Result<Self> {
        match config {
            ModelConfig::A(c) => Ok(TrainedNetwork::A(renumber(RedMotionA::load(
                c, path, device,
            )?))),
            ModelConfig::B(c) => Ok(TrainedNetwork::B(renumber(RedMotionB::load(
                c, path, device,
            )?))),
            ModelConfig::Baseline(c) => Ok(TrainedNetwork::Baseline(renumber(
                BaselineModel::load(c, path, device)?,
            ))),
        }
    }

    /// Save as safetensors with the reference key names.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        match self {
            TrainedNetwork::A(m) => m.save(path)?,
            TrainedNetwork::B(m) => m.save(path)?,
            TrainedNetwork::Baseline(m) => m.save(path)?,
        }
        Ok(())
    }

    /// Apply the method state of a pre-training step after the optimiser step (GraphDINO's
    /// teacher and centre; nothing for the others).
    pub(crate) fn after_step(self, state: Option<Tensor<1>>) -> Self {
        match self {
            TrainedNetwork::A(m) => TrainedNetwork::A(m.after_step(state)),
            TrainedNetwork::Baseline(m) => TrainedNetwork::Baseline(m.after_step(state)),
            other => other,
        }
    }

    /// Number of trainable scalars.
    pub fn num_params(&self) -> usize {
        match self {
            TrainedNetwork::A(m) => m.num_params(),
            TrainedNetwork::B(m) => m.num_params(),
            TrainedNetwork::Baseline(m) => m.num_params(),
        }
    }

    /// One optimiser step: update with `grads` at learning rate `lr`.
    pub(crate) fn step(self, optim: &mut ModuleOptimizer, lr: f64, grads: GradientsParams) -> Self {
        match self {
            TrainedNetwork::A(m) => TrainedNetwork::A(optim.step(lr, m, grads)),
            TrainedNetwork::B(m) => TrainedNetwork::B(optim.step(lr, m, grads)),
            TrainedNetwork::Baseline(m) => TrainedNetwork::Baseline(optim.step(lr, m, grads)),
        }
    }

    /// Gradients of `loss` for this network's parameters, clipped to a global norm of
    /// `clip` when set; returns them and the norm before clipping.
    pub(crate) fn gradients(&self, loss: Tensor<1>, clip: Option<f32>) -> (GradientsParams, f64) {
        let grads = loss.backward();
        match self {
            TrainedNetwork::A(m) => {
                let mut gp = GradientsParams::from_grads(grads, m);
                let norm = clip_global_norm(m, &mut gp, clip);
                (gp, norm)
            }
            TrainedNetwork::B(m) => {
                let mut gp = GradientsParams::from_grads(grads, m);
                let norm = clip_global_norm(m, &mut gp, clip);
                (gp, norm)
            }
            TrainedNetwork::Baseline(m) => {
                let mut gp = GradientsParams::from_grads(grads, m);
                let norm = clip_global_norm(m, &mut gp, clip);
                (gp, norm)
            }
        }
    }
}

/// AdamW with the configured hyper-parameters (clipping is done globally by [`TrainedNetwork::gradients`]).
pub fn adamw(c: &OptimizerConfig) -> ModuleOptimizer {
    AdamWConfig::new()
        .with_beta_1(c.beta1)
        .with_beta_2(c.beta2)
        .with_epsilon(c.epsilon)
        .with_weight_decay(c.weight_decay)
        .init()
}

/// Give every float parameter the id 1, 2, … in visit order, so that the optimizer state of a
/// checkpoint (keyed by parameter id) matches the model loaded from its safetensors file.
pub(crate) fn renumber<M: Module>(m: M) -> M {
    struct Renumber(u64);
    impl ModuleMapper for Renumber {
        fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
            self.0 += 1;
            let (_, value, mapper) = p.consume();
            Param::from_mapped_value(ParamId::from(self.0), value, mapper)
        }
    }
    m.map(&mut Renumber(0))
}

/// Scale all gradients by `min(1, max/(‖g‖ + 1e-6))` with ‖g‖ the L2 norm over all of them
/// (PyTorch `clip_grad_norm_`); returns ‖g‖. Without `max` only the norm is computed.
pub(crate) fn clip_global_norm<M: Module>(
    m: &M,
    grads: &mut GradientsParams,
    max: Option<f32>,
) -> f64 {
    struct SqSum<'a> {
        grads: &'a GradientsParams,
        parts: Vec<Tensor<1>>,
    }
    impl ModuleVisitor for SqSum<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(p.id) {
                self.parts.push(g.square().sum());
            }
        }
    }
    let mut v = SqSum {
        grads,
        parts: Vec::new(),
    };
    m.visit(&mut v);
    if v.parts.is_empty() {
        return 0.0;
    }
    let sums = model::to_vec(Tensor::cat(v.parts, 0));
    let norm = sums.iter().map(|&x| x as f64).sum::<f64>().sqrt();
    if let Some(max) = max {
        let coef = max as f64 / (norm + 1e-6);
        if coef < 1.0 {
            struct Scale<'a> {
                grads: &'a mut GradientsParams,
                coef: f32,
            }
            impl ModuleVisitor for Scale<'_> {
                fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                    if let Some(g) = self.grads.remove::<D>(p.id) {
                        self.grads.register(p.id, g.mul_scalar(self.coef));
                    }
                }
            }
            m.visit(&mut Scale {
                grads,
                coef: coef as f32,
            });
        }
    }
    norm
}

/// What a training or validation step minimises: the run's objective and the motion loss's
/// settings ([`crate::config::LossConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLoss {
    /// Motion prediction or pre-training.
    pub objective: Objective,
    /// σ (m) of the MotionCNN mixture NLL of variant A and the baseline.
    pub mixture_sigma_m: f32,
}

impl StepLoss {
    /// The motion loss at `config`'s settings, whatever the run's objective (evaluation and
    /// throughput measure motion prediction).
    pub fn motion(config: &crate::config::TrainConfig) -> Self {
        Self {
            objective: Objective::Motion,
            ..Self::of(config)
        }
    }

    /// The objective and loss settings of `config`.
    pub fn of(config: &crate::config::TrainConfig) -> Self {
        Self {
            objective: config.objective,
            mixture_sigma_m: config.loss.mixture_sigma_m as f32,
        }
    }
}

/// One optimiser step on `batch`: forward, loss (mean over samples), backward, optional
/// global-norm clipping, AdamW update at `lr`. Returns the updated network, the loss and
/// the gradient norm before clipping. A non-finite loss is returned without updating
/// (the caller decides what to do).
pub fn train_step(
    net: TrainedNetwork,
    optim: &mut ModuleOptimizer,
    batch: &Batch,
    loss: StepLoss,
    lr: f64,
    clip: Option<f32>,
    device: &Device,
) -> Result<(TrainedNetwork, f32, f64)> {
    let sigma = loss.mixture_sigma_m;
    let (loss, state) = match (&net, batch, loss.objective) {
        (TrainedNetwork::A(m), Batch::A(b), Objective::Motion) => {
            (a_forward_loss(m, b, sigma, device, true)?.1.mean(), None)
        }
        (TrainedNetwork::A(m), Batch::A(b), Objective::Pretrain) => {
            let p = a_pretrain_loss(m, b, device, true)?;
            (p.loss, p.state)
        }
        (TrainedNetwork::B(m), Batch::B(b), Objective::Motion) => (
            crate::variant_b::b_forward_loss(m, b, device, true)?.1.loss,
            None,
        ),
        (TrainedNetwork::Baseline(m), Batch::A(b), Objective::Motion) => (
            baseline_forward_loss(m, b, sigma, device, true)?.2.mean(),
            None,
        ),
        (TrainedNetwork::Baseline(m), Batch::A(b), Objective::Pretrain) => {
            let p = baseline_pretrain_loss(m, b, device, true)?;
            (p.loss, p.state)
        }
        (TrainedNetwork::B(_), _, Objective::Pretrain) => {
            return Err(TrainError::Config(
                "pre-training exists for model A only".into(),
            ));
        }
        _ => return Err(TrainError::Data("a batch of the other variant".into())),
    };
    let loss_v = model::to_vec(loss.clone())
        .first()
        .copied()
        .unwrap_or(f32::NAN);
    if !loss_v.is_finite() {
        return Ok((net, loss_v, f64::NAN));
    }
    let (grads, norm) = net.gradients(loss, clip);
    Ok((net.step(optim, lr, grads).after_step(state), loss_v, norm))
}

/// Forward the baseline on a variant-A batch and its MotionCNN NLL per sample (spec 4A; σ
/// `sigma_m`, 1 = the reference).
/// -> (conf_logits [B, K], traj [B, K, P, 2], nll [B])
pub fn baseline_forward_loss(
    m: &BaselineModel,
    b: &ABatch,
    sigma_m: f32,
    device: &Device,
    training: bool,
) -> Result<(Tensor<2>, Tensor<4>, Tensor<1>)> {
    let c = m.config();
    let x = m.to_batch(&ModelAInputs::from_batch(b), device)?;
    let out = if training {
        m.forward_train(&x)
    } else {
        m.forward(&x)
    };
    let (g, a) = targets_at(b, &c.predicted_steps())?;
    let p = a.len() / b.size;
    let gt = Tensor::<3>::from_data(TensorData::new(g, [b.size, p, 2]), device);
    let av = Tensor::<2>::from_data(TensorData::new(a, [b.size, p]), device);
    let nll = model::loss::mixture_nll(gt, out.traj.clone(), out.conf_logits.clone(), av, sigma_m);
    Ok((out.conf_logits, out.traj, nll))
}

/// The pre-training loss of the baseline (PreTraM, Traj-MAE, GraphDINO).
pub fn baseline_pretrain_loss(
    m: &BaselineModel,
    b: &ABatch,
    device: &Device,
    training: bool,
) -> Result<model::pretrain::PretrainLoss> {
    let x = m.to_batch(&ModelAInputs::from_batch(b), device)?;
    Ok(m.pretrain_loss(&x, training)?)
}

/// The pre-training loss of model A on a batch that carries the RBT view B.
pub fn a_pretrain_loss(
    m: &RedMotionA,
    b: &ABatch,
    device: &Device,
    training: bool,
) -> Result<model::pretrain::PretrainLoss> {
    if b.env_pos_b.is_none() {
        return Err(TrainError::Data(
            "pre-training batches need the RBT view B (data.rbt_view = true)".into(),
        ));
    }
    let x = ModelAInputs::from_batch(b).to_batch(m.config(), device)?;
    Ok(m.pretrain_loss(&x, training)?)
}

/// Ground truth and availability at the predicted steps.
/// b: batch -> ([B, P, 2], [B, P]) with P = predicted points
pub fn a_targets(b: &ABatch, c: &ModelAConfig) -> Result<(Vec<f32>, Vec<f32>)> {
    targets_at(b, &c.predicted_steps())
}

/// Ground truth and availability of a batch at `steps`. -> ([B, P, 2], [B, P])
pub fn targets_at(b: &ABatch, steps: &[usize]) -> Result<(Vec<f32>, Vec<f32>)> {
    let t_gt = b.gt_future_avail.len() / b.size.max(1);
    if steps.last().is_some_and(|&s| s >= t_gt) {
        return Err(TrainError::Data(format!(
            "the model predicts up to future step {}, the batch has {t_gt}",
            steps.last().copied().unwrap_or(0) + 1
        )));
    }
    let mut g = Vec::with_capacity(b.size * steps.len() * 2);
    let mut a = Vec::with_capacity(b.size * steps.len());
    for i in 0..b.size {
        for &s in steps {
            g.push(b.gt_future[(i * t_gt + s) * 2]);
            g.push(b.gt_future[(i * t_gt + s) * 2 + 1]);
            a.push(b.gt_future_avail[i * t_gt + s] as f32);
        }
    }
    Ok((g, a))
}

/// Forward model A on a batch and its MotionCNN NLL per sample (spec 4A; σ `sigma_m`, 1 = the
/// reference) on the subsampled ground truth; `training` runs the training forward (dropout
/// at the configured rates).
/// -> (output, nll [B])
pub fn a_forward_loss(
    m: &RedMotionA,
    b: &ABatch,
    sigma_m: f32,
    device: &Device,
    training: bool,
) -> Result<(AOutput, Tensor<1>)> {
    let c = m.config();
    let x = ModelAInputs::from_batch(b).to_batch(c, device)?;
    let out = if training {
        m.forward_train(&x)
    } else {
        m.forward(&x)
    };
    let (g, a) = a_targets(b, c)?;
    let p = a.len() / b.size;
    let gt = Tensor::<3>::from_data(TensorData::new(g, [b.size, p, 2]), device);
    let av = Tensor::<2>::from_data(TensorData::new(a, [b.size, p]), device);
    let nll = model::loss::mixture_nll(gt, out.traj.clone(), out.conf_logits.clone(), av, sigma_m);
    Ok((out, nll))
}
