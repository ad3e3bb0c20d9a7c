//! `redmotion features --variant a|b INPUT --out DIR [--augment-seed S]` as library functions:
//! safetensors files with the fixture names and layout (README 2.1, 3.1, 3.2), so that the
//! output can be compared with the reference or read by other tools.

use std::path::{Path, PathBuf};

use scene::shard::Shard;
use scene::tfrecord::RecordReader;

use crate::a::sample::{AOptions, a_samples};
use crate::b::pack::{PackOptions, pack_scenario};
use crate::b::preprocess::{PreprocessOptions, preprocess};
use crate::error::{FeatureError, Result};
use crate::source::RecordKind;

/// What [`write_features`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportSummary {
    /// Input shards read.
    pub shards: usize,
    /// Scenes read.
    pub scenes: usize,
    /// Samples (files) written.
    pub samples: usize,
    /// Scenes that produced no sample (no valid target).
    pub scenes_without_samples: usize,
    /// Every file written, in order.
    pub files: Vec<PathBuf>,
}

/// Variant A export: for every record of `input` (a file, directory or glob; see
/// `scene::inputs::expand`; WOMD v1.0 `tf.Example` or WOMD `Scenario`, detected per shard),
/// writes `out_dir/<scenario_id>/agent_obj<object_id>.safetensors`.
/// With `augment_seed` the RBT view B tensors (`env_pos_b`, `env_pos_b_padded`, `rbt_angle_deg`,
/// `rbt_shift_xy`) are added, drawn deterministically per (seed, scenario, sample).
pub fn write_features_a(input: &Path, out_dir: &Path, options: &AOptions) -> Result<ExportSummary> {
    write_features_a_shard(input, out_dir, options, Shard::WHOLE)
}

/// [`write_features_a`] of one job shard's part of `input` (see [`scene::shard`]): the shards
/// of a job together write exactly the files of one unsharded export.
pub fn write_features_a_shard(
    input: &Path,
    out_dir: &Path,
    options: &AOptions,
    job_shard: Shard,
) -> Result<ExportSummary> {
    let shards = job_shard.select(&scene::inputs::expand(&[input])?);
    let mut summary = ExportSummary {
        shards: shards.len(),
        ..Default::default()
    };
    for (shard, filter) in &shards {
        let mut kind = None;
        for rec in RecordReader::open(shard)?.only(*filter) {
            let rec = rec?;
            let k = match kind {
                Some(k) => k,
                None => *kind.insert(RecordKind::of_record(shard, &rec)?),
            };
            let arrays = crate::source::example_arrays(k, shard, &rec)?;
            let samples = a_samples(&arrays, options)?;
            summary.scenes += 1;
            if samples.is_empty() {
                summary.scenes_without_samples += 1;
                continue;
            }
            let dir = out_dir.join(safe_name(&arrays.scenario_id));
            std::fs::create_dir_all(&dir).map_err(|e| FeatureError::io(&dir, e))?;
            for s in &samples {
                let path = dir.join(s.file_name());
                s.to_tensor_file(options.tokens.max_len).write(&path)?;
                summary.files.push(path);
                summary.samples += 1;
            }
        }
    }
    Ok(summary)
}

/// Convenience wrapper with the reference options and an optional augmentation seed.
pub fn write_features(
    input: &Path,
    out_dir: &Path,
    augment_seed: Option<u64>,
) -> Result<ExportSummary> {
    let options = AOptions {
        augment_seed,
        ..Default::default()
    };
    write_features_a(input, out_dir, &options)
}

/// A scenario id usable as a directory name (ids are hex in WOMD; anything else is replaced).
fn safe_name(id: &str) -> String {
    let s: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "_".into() } else { s }
}

/// Variant B export: for every record of `input` (WOMD `Scenario` protos, or WOMD v1.0
/// `tf.Example`s converted with `ExampleScene::to_scenario`; detected per shard), writes
/// `out_dir/<scenario_id>.packed.safetensors` (README 3.1) and
/// `out_dir/<scenario_id>.inputs.safetensors` (README 3.2, plus the model's forward names, see
/// [`crate::b::batch::BBatch::scene_file`]). One "sample" is one scene (8 targets).
pub fn write_features_b(
    input: &Path,
    out_dir: &Path,
    pack: &PackOptions,
    pre: &PreprocessOptions,
) -> Result<ExportSummary> {
    write_features_b_shard(input, out_dir, pack, pre, Shard::WHOLE)
}

/// [`write_features_b`] of one job shard's part of `input` (see [`scene::shard`]).
pub fn write_features_b_shard(
    input: &Path,
    out_dir: &Path,
    pack: &PackOptions,
    pre: &PreprocessOptions,
    job_shard: Shard,
) -> Result<ExportSummary> {
    let shards = job_shard.select(&scene::inputs::expand(&[input])?);
    let mut summary = ExportSummary {
        shards: shards.len(),
        ..Default::default()
    };
    std::fs::create_dir_all(out_dir).map_err(|e| FeatureError::io(out_dir, e))?;
    for (shard, filter) in &shards {
        let mut kind = None;
        for rec in RecordReader::open(shard)?.only(*filter) {
            let rec = rec?;
            let k = match kind {
                Some(k) => k,
                None => *kind.insert(RecordKind::of_record(shard, &rec)?),
            };
            let s = crate::source::scenario(k, shard, &rec)?;
            summary.scenes += 1;
            let packed = pack_scenario(&s, pack)?;
            let inputs = preprocess(&packed, pre);
            let name = safe_name(&s.id);
            let p = out_dir.join(format!("{name}.packed.safetensors"));
            packed.to_tensor_file().write(&p)?;
            let q = out_dir.join(format!("{name}.inputs.safetensors"));
            inputs.scene_file(0).write(&q)?;
            summary.files.push(p);
            summary.files.push(q);
            summary.samples += 1;
        }
    }
    Ok(summary)
}
