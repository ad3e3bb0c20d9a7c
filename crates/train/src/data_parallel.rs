//! Data-parallel training on several devices of one machine (`--devices cuda:0,cuda:1`).
//!
//! Each global batch (the configured `data.batch_size`) is split into contiguous shards, one
//! per device, whose sizes differ by at most one sample. Every device runs the forward and
//! backward pass of a replica of the network on its shard; the gradients are moved to the
//! main device (the first one) and summed there with burn's `GradientsAccumulator`, then
//! clipped to the global norm and applied by the single optimiser on the main device. This is
//! burn's own multi-device scheme (`burn-train`'s `MultiDevice` with the optimiser on the main
//! device: `Module::fork`, `GradientsParams::to_device`, `GradientsAccumulator`), driven by our
//! loop so that resume, validation and checkpoints stay the same.
//!
//! Why the result equals single-device training with the same global batch (up to float
//! reordering): every loss here is a sum over samples divided by a count over the whole batch
//! (MotionCNN NLL: Σ nll / samples; HPTR NLL: Σ position NLL / valid steps + Σ CE / used
//! agents). Each shard contributes its sums divided by the *global* counts, so the summed shard
//! gradients are exactly the gradient of the full-batch loss. The counts are known only after
//! the forward passes, hence two phases: all forwards, then all backwards.
//!
//! Pre-training objectives are refused: Barlow Twins' cross-correlation and the projectors'
//! BatchNorm use statistics of the whole batch, which do not decompose into per-shard sums.
//!
//! GPU replicas run in one thread each. Replicas on the CPU (the CPU may be named several
//! times, to check the sharding without a GPU) run one after another: burn's CPU backend has
//! one process-wide random generator, and sequential shards keep dropout draws reproducible.

use std::ops::Range;

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use model::device::DeviceSpec;

use crate::config::Objective;
use crate::error::{Result, TrainError};
use crate::net::{
    Batch, StepLoss, TrainedNetwork, a_forward_loss, baseline_forward_loss, clip_global_norm,
};

/// Why a pre-training run cannot be data parallel.
pub const PRETRAIN_ON_SEVERAL_DEVICES: &str = "pre-training on several devices is not supported: \
    its Barlow Twins and BatchNorm statistics span the whole batch (train on one device)";

/// `n` rows split into at most `parts` contiguous ranges whose lengths differ by at most one
/// (the first ranges are the longer ones); empty ranges are left out.
pub fn shard_ranges(n: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.max(1);
    let (base, extra) = (n / parts, n % parts);
    let mut out = Vec::with_capacity(parts);
    let mut start = 0;
    for i in 0..parts {
        let len = base + usize::from(i < extra);
        if len > 0 {
            out.push(start..start + len);
        }
        start += len;
    }
    out
}

/// Rows `r` of a row-major array that holds `n` rows of equal length.
impl Batch {
    /// Samples (A) or scenes (B) `r` of this batch.
    pub fn rows(&self, r: Range<usize>) -> Batch {
        match self {
            Batch::A(b) => Batch::A(b.rows(r)),
            Batch::B(b) => Batch::B(b.rows(r)),
        }
    }
}

/// The devices of a data-parallel run: the main device (optimiser, validation, checkpoints)
/// first.
#[derive(Debug, Clone)]
pub struct Replicas {
    specs: Vec<DeviceSpec>,
    /// Autodiff devices, as `specs`.
    devices: Vec<Device>,
}

impl Replicas {
    /// Replicas on `specs` (at least one; the first is the main device).
    pub fn new(specs: &[DeviceSpec]) -> Result<Self> {
        let Some(first) = specs.first() else {
            return Err(TrainError::Config("no training device given".into()));
        };
        if let Some(other) = specs.iter().find(|s| s.kind() != first.kind()) {
            return Err(TrainError::Config(format!(
                "data-parallel devices must be of one kind: {first} and {other}"
            )));
        }
        Ok(Self {
            specs: specs.to_vec(),
            devices: specs.iter().map(|s| s.device().autodiff()).collect(),
        })
    }

    /// How many devices share each batch.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Never true (a run has a device).
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// The main autodiff device.
    pub fn main(&self) -> &Device {
        &self.devices[0]
    }

    /// Whether the shards run in one thread per device (GPUs) rather than one after another.
    fn threaded(&self) -> bool {
        self.specs.iter().all(DeviceSpec::is_gpu)
    }

    /// Seed every replica device for step seed `seed` (the main device gets `seed` itself,
    /// as in single-device training; the CPU's one generator is seeded once).
    pub fn seed(&self, seed: u64) {
        self.devices[0].seed(seed);
        if self.threaded() {
            for (i, d) in self.devices.iter().enumerate().skip(1) {
                d.seed(seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            }
        }
    }
}

impl TrainedNetwork {
    /// This network's parameters on `device` (same parameter ids).
    fn fork(&self, device: &Device) -> TrainedNetwork {
        match self {
            TrainedNetwork::A(m) => TrainedNetwork::A(m.clone().fork(device)),
            TrainedNetwork::B(m) => TrainedNetwork::B(m.clone().fork(device)),
            TrainedNetwork::Baseline(m) => TrainedNetwork::Baseline(m.clone().fork(device)),
        }
    }

    /// Gradients of `loss` (computed by `self`) keyed for, and moved to the device of, `main`.
    fn gradients_for(
        &self,
        loss: Tensor<1>,
        main_net: &TrainedNetwork,
        main: &Device,
    ) -> GradientsParams {
        let grads = loss.backward();
        let gp = match self {
            TrainedNetwork::A(m) => GradientsParams::from_grads(grads, m),
            TrainedNetwork::B(m) => GradientsParams::from_grads(grads, m),
            TrainedNetwork::Baseline(m) => GradientsParams::from_grads(grads, m),
        };
        match main_net {
            TrainedNetwork::A(m) => gp.to_device(main, m),
            TrainedNetwork::B(m) => gp.to_device(main, m),
            TrainedNetwork::Baseline(m) => gp.to_device(main, m),
        }
    }
}

/// A shard's share of the batch loss: sums over its samples, and the counts (over the shard)
/// that the full-batch loss divides them by; the batch loss is
/// `Σ_j (Σ_shards sums[j]) / max(1, Σ_shards counts[j])`.
struct ShardLoss {
    sums: Vec<Tensor<1>>,
    counts: Vec<f64>,
}

/// Forward `net` on `batch` (on `device`) in training mode and its loss as sums and counts.
fn shard_loss(
    net: &TrainedNetwork,
    batch: &Batch,
    loss: StepLoss,
    device: &Device,
) -> Result<ShardLoss> {
    if loss.objective == Objective::Pretrain {
        return Err(TrainError::Config(PRETRAIN_ON_SEVERAL_DEVICES.into()));
    }
    match (net, batch) {
        (TrainedNetwork::A(m), Batch::A(b)) => {
            let nll = a_forward_loss(m, b, loss.mixture_sigma_m, device, true)?.1;
            Ok(ShardLoss {
                sums: vec![nll.sum()],
                counts: vec![b.size as f64],
            })
        }
        (TrainedNetwork::Baseline(m), Batch::A(b)) => {
            let nll = baseline_forward_loss(m, b, loss.mixture_sigma_m, device, true)?.2;
            Ok(ShardLoss {
                sums: vec![nll.sum()],
                counts: vec![b.size as f64],
            })
        }
        (TrainedNetwork::B(m), Batch::B(b)) => {
            let l = crate::variant_b::b_forward_loss(m, b, device, true)?.1;
            Ok(ShardLoss {
                sums: vec![l.error_pos, l.error_conf],
                counts: vec![l.counter_traj as f64, l.counter_conf as f64],
            })
        }
        _ => Err(TrainError::Data("a batch of the other variant".into())),
    }
}

/// `f` on every item, in one thread each when `threaded`, else in order; results in order.
fn each<T: Send, R: Send>(
    threaded: bool,
    items: Vec<T>,
    f: impl Fn(usize, T) -> Result<R> + Sync,
) -> Result<Vec<R>> {
    if !threaded {
        return items
            .into_iter()
            .enumerate()
            .map(|(i, t)| f(i, t))
            .collect();
    }
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .into_iter()
            .enumerate()
            .map(|(i, t)| {
                let f = &f;
                s.spawn(move || f(i, t))
            })
            .collect();
        handles
            .into_iter()
            .enumerate()
            .map(|(i, h)| {
                h.join().unwrap_or_else(|_| {
                    Err(TrainError::Data(format!(
                        "the worker of device {i} panicked"
                    )))
                })
            })
            .collect()
    })
}

/// One data-parallel optimiser step: the batch split over `replicas`, forward and backward per
/// shard, gradients summed on the main device, global-norm clipping, AdamW at `lr`. Returns the
/// updated network (on the main device), the batch loss and the gradient norm before clipping,
/// like [`crate::net::train_step`], which it is for a single replica (every objective); a
/// non-finite loss is returned without updating.
pub fn sharded_train_step(
    net: TrainedNetwork,
    optim: &mut ModuleOptimizer,
    batch: &Batch,
    loss: StepLoss,
    lr: f64,
    clip: Option<f32>,
    replicas: &Replicas,
) -> Result<(TrainedNetwork, f32, f64)> {
    let main = replicas.main();
    if replicas.len() == 1 {
        return crate::net::train_step(net, optim, batch, loss, lr, clip, main);
    }
    let work: Vec<(TrainedNetwork, Batch, Device)> = shard_ranges(batch.size(), replicas.len())
        .into_iter()
        .zip(&replicas.devices)
        .map(|(r, d)| {
            let replica = if d == main { net.clone() } else { net.fork(d) };
            (replica, batch.rows(r), d.clone())
        })
        .collect();
    let threaded = replicas.threaded();
    // Phase 1: every forward, so that the global counts are known.
    let forwards = each(threaded, work, |_, (replica, shard, d)| {
        let l = shard_loss(&replica, &shard, loss, &d)?;
        Ok((replica, l))
    })?;
    let parts = forwards.first().map_or(0, |(_, l)| l.counts.len());
    let totals: Vec<f64> = (0..parts)
        .map(|j| {
            forwards
                .iter()
                .map(|(_, l)| l.counts[j])
                .sum::<f64>()
                .max(1.0)
        })
        .collect();
    // Phase 2: each shard's share of the batch loss, backward, gradients onto the main device.
    let backwards = each(threaded, forwards, |_, (replica, l)| {
        let loss = l
            .sums
            .into_iter()
            .zip(&totals)
            .map(|(s, &t)| s.div_scalar(t))
            .reduce(|a, b| a + b)
            .ok_or_else(|| TrainError::Data("a shard without a loss".into()))?;
        let value = model::to_vec(loss.clone())
            .first()
            .copied()
            .unwrap_or(f32::NAN);
        if !value.is_finite() {
            return Ok((value, None));
        }
        Ok((value, Some(replica.gradients_for(loss, &net, main))))
    })?;
    let loss_v: f32 = backwards.iter().map(|(v, _)| *v).sum();
    if !loss_v.is_finite() {
        return Ok((net, loss_v, f64::NAN));
    }
    let (grads, norm) = match &net {
        TrainedNetwork::A(m) => accumulate(m, backwards, clip),
        TrainedNetwork::B(m) => accumulate(m, backwards, clip),
        TrainedNetwork::Baseline(m) => accumulate(m, backwards, clip),
    };
    Ok((net.step(optim, lr, grads), loss_v, norm))
}

/// Sum the shards' gradients for module `m` and clip them to the global norm `clip`.
fn accumulate<M: Module>(
    m: &M,
    shards: Vec<(f32, Option<GradientsParams>)>,
    clip: Option<f32>,
) -> (GradientsParams, f64) {
    let mut acc = GradientsAccumulator::<M>::new();
    for g in shards.into_iter().filter_map(|(_, g)| g) {
        acc.accumulate(m, g);
    }
    let mut grads = acc.grads();
    let norm = clip_global_norm(m, &mut grads, clip);
    (grads, norm)
}
