//! Variant B (tra-dec): batches from the features crate's [`BBatchStream`] (WOMD Scenario
//! shards), the HPTR NLL (spec 4B) and validation minADE/minFDE in the target frame.

use std::path::PathBuf;

use burn::module::Module;
use burn::tensor::Device;
use features::b::batch::BBatch;
use features::stream::{BBatchStream, BStreamConfig, StreamPosition as FeatPosition};
use metrics::l5kit::l5kit_metrics;
use model::model_b::BOutput;
use model::{BTensors, RedMotionB};

use crate::config::DataConfig;
use crate::error::{Result, TrainError};

/// The batch sequence of variant-B shards (scenes of 8 targets each); no in-memory cache.
pub(crate) struct BLoader {
    shards: Vec<PathBuf>,
    cfg: DataConfig,
    seed: u64,
    training: bool,
    stream: Option<BBatchStream>,
}

impl BLoader {
    pub(crate) fn new(
        shards: Vec<PathBuf>,
        cfg: &DataConfig,
        seed: u64,
        training: bool,
    ) -> Result<Self> {
        if shards.is_empty() {
            return Err(TrainError::Data("no data files given".into()));
        }
        if let Some(p) = shards.iter().find(|p| !p.is_file()) {
            return Err(TrainError::Data(format!(
                "{}: not a file (expected a WOMD Scenario TFRecord shard)",
                p.display()
            )));
        }
        Ok(Self {
            shards,
            cfg: cfg.clone(),
            seed,
            training,
            stream: None,
        })
    }

    pub(crate) fn start_epoch(&mut self, epoch: u64, skip: u64) -> Result<()> {
        let mut sc = if self.training {
            BStreamConfig::training(self.shards.clone())
        } else {
            BStreamConfig::new(self.shards.clone())
        };
        sc.batch_size = self.cfg.batch_size;
        sc.shuffle_buffer = if self.training {
            self.cfg.shuffle_buffer
        } else {
            0
        };
        sc.seed = self.seed;
        sc.epoch = epoch;
        sc.threads = self.cfg.threads;
        sc.drop_last = self.training && self.cfg.drop_last;
        sc.scene_fraction = if self.training {
            self.cfg.train_fraction
        } else {
            1.0
        };
        self.stream = Some(BBatchStream::resume(
            sc,
            FeatPosition {
                epoch,
                batches: skip,
            },
        )?);
        Ok(())
    }

    pub(crate) fn next_batch(&mut self) -> Option<Result<BBatch>> {
        let r = self.stream.as_mut()?.next()?;
        Some(r.map_err(TrainError::from))
    }
}

/// Targets that carry a role (sdc, interest, predict). -> [S·8]
fn has_role(b: &BBatch) -> Vec<bool> {
    b.ref_role.chunks(3).map(|r| r.iter().any(|&x| x)).collect()
}

/// Forward model B and its HPTR NLL (spec 4B); `training` runs the training forward (dropout
/// at the configured rates). -> (output, loss [1])
pub fn b_forward_loss(
    m: &RedMotionB,
    b: &BBatch,
    device: &Device,
    training: bool,
) -> Result<(BOutput, model::loss::HptrNll)> {
    let c = m.config();
    let x = BTensors::new(&b.inputs, c, device)?;
    let out = if training {
        m.forward_train(&x)
    } else {
        m.forward(&x)
    };
    let [_, s, nt, k, h, f] = out.pred.dims();
    let pred = out.pred.clone().reshape([s * nt, k, h, f]);
    let conf = out.conf_logits.clone().reshape([s * nt, k]);
    let t_gt = b.gt_valid.len() / (s * nt).max(1);
    if t_gt < h {
        return Err(TrainError::Data(format!(
            "the model predicts {h} steps, the batch has {t_gt}"
        )));
    }
    let mut gt = Vec::with_capacity(s * nt * h * 2);
    let mut valid = Vec::with_capacity(s * nt * h);
    for a in 0..s * nt {
        for t in 0..h {
            gt.push(b.gt_pos[(a * t_gt + t) * 2]);
            gt.push(b.gt_pos[(a * t_gt + t) * 2 + 1]);
            valid.push(b.gt_valid[a * t_gt + t]);
        }
    }
    let nll = model::loss::hptr_nll(pred, conf, &gt, &valid, &has_role(b), device)?;
    Ok((out, nll))
}

/// Validation sums of one batch: (loss·agents, Σ minADE, Σ minFDE, agents).
pub(crate) fn eval_b_batch(
    m: &RedMotionB,
    b: &BBatch,
    device: &model::Device,
) -> Result<(f64, f64, f64, usize)> {
    let m = m.valid();
    let (out, nll) = b_forward_loss(&m, b, device, false)?;
    let [_, s, nt, k, h, _] = out.pred.dims();
    let pred = model::to_vec(out.pred);
    let logits = model::to_vec(out.conf_logits);
    let loss = model::to_vec(nll.loss)[0] as f64;
    let roles = has_role(b);
    let t_gt = b.gt_valid.len() / (s * nt).max(1);
    let (mut ade, mut fde, mut n) = (0.0, 0.0, 0usize);
    for a in 0..s * nt {
        let av: Vec<f64> = (0..h)
            .map(|t| b.gt_valid[a * t_gt + t] as u8 as f64)
            .collect();
        if !roles[a] || av.iter().all(|&x| x == 0.0) {
            continue;
        }
        let gt: Vec<[f64; 2]> = (0..h)
            .map(|t| {
                let o = (a * t_gt + t) * 2;
                [b.gt_pos[o] as f64, b.gt_pos[o + 1] as f64]
            })
            .collect();
        let modes: Vec<Vec<[f64; 2]>> = (0..k)
            .map(|ki| {
                (0..h)
                    .map(|t| {
                        let o = ((a * k + ki) * h + t) * 5;
                        [pred[o] as f64, pred[o + 1] as f64]
                    })
                    .collect()
            })
            .collect();
        let l = &logits[a * k..(a + 1) * k];
        let mx = l.iter().fold(f32::NEG_INFINITY, |x, &y| x.max(y)) as f64;
        let e: Vec<f64> = l.iter().map(|&x| (x as f64 - mx).exp()).collect();
        let z: f64 = e.iter().sum();
        let conf: Vec<f64> = e.iter().map(|x| x / z).collect();
        let r = l5kit_metrics(&gt, &modes, &conf, &av, h)?;
        ade += r.min_ade;
        fde += r.min_fde;
        n += 1;
    }
    Ok((loss * n as f64, ade, fde, n))
}
