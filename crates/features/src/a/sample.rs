//! Variant A end to end: one scene -> one [`ASample`] per target, and the fixture file layout
//! (`agent_obj<id>.safetensors`, README 2.1).

use super::augment::RbtParams;
use super::example::{ExampleArrays, FUTURE_STEPS, HISTORY_STEPS};
use super::tokens::{EgoTokens, EnvTokens, TokenOptions, build_tokens, pad_positions};
use super::vectorize::{COLS, TargetSelection, VectorSample, vectorize};
use crate::error::Result;
use crate::rng::Rng;
use crate::tensor::{Array, TensorFile};

/// One model-A sample: stage 1 output, tokens, ego history and the optional RBT view B.
#[derive(Debug, Clone, PartialEq)]
pub struct ASample {
    pub stage1: VectorSample,
    pub env: EnvTokens,
    pub ego: EgoTokens,
    /// RBT view B: the parameters drawn and the augmented (unpadded) token positions.
    pub view_b: Option<(RbtParams, Vec<[f32; 2]>)>,
}

/// Options of the variant-A pipeline.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AOptions {
    pub targets: TargetSelection,
    pub tokens: TokenOptions,
    /// When set, draw an RBT view B per sample from a stream derived from (seed, scenario id,
    /// sample index), so that the result does not depend on processing order.
    pub augment_seed: Option<u64>,
}

/// A stable 64-bit hash of a string (FNV-1a), used to derive per-scene random streams.
pub fn stable_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Stage 1 + stage 2 for every target of one scene.
pub fn a_samples(ex: &ExampleArrays, opts: &AOptions) -> Result<Vec<ASample>> {
    vectorize(ex, &opts.targets)?
        .into_iter()
        .map(|stage1| {
            let (env, ego) = build_tokens(&stage1.scenario_id, &stage1.vector_data, &opts.tokens)?;
            let view_b = opts.augment_seed.map(|seed| {
                let mut rng = Rng::derive(
                    seed,
                    &[
                        stable_hash(&stage1.scenario_id),
                        stage1.prerender_index as u64,
                    ],
                );
                let p = RbtParams::draw(&mut rng, &Default::default());
                let pos = p.apply(&env.pos);
                (p, pos)
            });
            Ok(ASample {
                stage1,
                env,
                ego,
                view_b,
            })
        })
        .collect()
}

fn flat2(v: &[[f32; 2]]) -> Vec<f32> {
    v.iter().flat_map(|p| p.iter().copied()).collect()
}

impl ASample {
    /// The file name of the CLI layout: `agent_obj<object_id>.safetensors`.
    pub fn file_name(&self) -> String {
        format!("agent_obj{}.safetensors", self.stage1.object_id as i64)
    }

    /// The tensors of README 2.1 with the fixture names, dtypes and metadata.
    pub fn to_tensor_file(&self, max_len: usize) -> TensorFile {
        let s = &self.stage1;
        let mut f = TensorFile::default();
        f.insert(
            "vector_data",
            Array::f16(&[s.vector_data.rows, COLS], s.vector_data.data.clone()),
        );
        let n = self.env.idx.len();
        f.insert("env_idx", Array::i32(&[n], self.env.idx.clone()));
        f.insert("env_pos", Array::f32(&[n, 2], flat2(&self.env.pos)));
        let p = self.env.padded(max_len);
        let len = p.idx.len();
        f.insert("env_idx_padded", Array::i32(&[len], p.idx));
        f.insert("env_pos_padded", Array::f32(&[len, 2], flat2(&p.pos)));
        f.insert("env_mask_padded", Array::bool(&[len], p.mask));
        f.insert(
            "ego_idx",
            Array::i32(&[HISTORY_STEPS], self.ego.idx.to_vec()),
        );
        f.insert(
            "ego_pos",
            Array::f32(&[HISTORY_STEPS, 2], flat2(&self.ego.pos)),
        );
        f.insert(
            "gt_future",
            Array::f32(&[FUTURE_STEPS, 2], flat2(&s.gt_future)),
        );
        f.insert(
            "gt_future_avail",
            Array::i64(&[FUTURE_STEPS], s.gt_future_avail.clone()),
        );
        f.insert(
            "gt_future_world",
            Array::f32(&[FUTURE_STEPS, 2], flat2(&s.gt_future_world)),
        );
        f.insert("frame_shift", Array::f32(&[2], s.frame.shift.to_vec()));
        f.insert("frame_yaw", Array::f32(&[1], vec![s.frame.yaw]));
        f.insert("object_id", Array::f32(&[1], vec![s.object_id]));
        f.insert("self_type", Array::f32(&[1], vec![s.self_type]));
        if let Some((params, pos_b)) = &self.view_b {
            f.insert("rbt_angle_deg", Array::f32(&[1], vec![params.angle_deg]));
            f.insert("rbt_shift_xy", Array::f32(&[2], params.shift.to_vec()));
            f.insert("env_pos_b", Array::f32(&[n, 2], flat2(pos_b)));
            let pb = pad_positions(&self.env.idx, pos_b, max_len);
            f.insert("env_pos_b_padded", Array::f32(&[len, 2], flat2(&pb.pos)));
        }
        let type_name = scene::ObjectType::from_i32(s.self_type as i32)
            .map(|t| t.name())
            .unwrap_or("other");
        f.metadata
            .insert("scenario_id".into(), s.scenario_id.clone());
        f.metadata
            .insert("object_id".into(), (s.object_id as i64).to_string());
        f.metadata.insert("agent_type".into(), type_name.into());
        f.metadata
            .insert("prerender_index".into(), s.prerender_index.to_string());
        f
    }
}
