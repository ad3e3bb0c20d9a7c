//! Which kind of scene record a TFRecord shard holds, detected from its first record, and the
//! decoding of one record into the inputs of either variant.
//!
//! Two kinds: WOMD v1.0 `tf.Example` (variant A's reference input) and WOMD `Scenario` protos
//! (variant B's reference input, and what `synth::write_dataset` writes). Each variant reads
//! both: A converts Scenarios with [`ExampleArrays::from_scenario`], B converts tf.Examples with
//! `ExampleScene::to_scenario` (both conversions documented at their definitions).

use std::path::Path;

use scene::Scenario;
use scene::tfrecord::{Record, RecordReader};
use scene::womd::tf_example::ExampleScene;

use crate::a::example::ExampleArrays;
use crate::error::{FeatureError, Result};

/// The record kind of a shard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordKind {
    /// WOMD v1.0 `tf.Example`.
    TfExample,
    /// WOMD `Scenario` proto.
    Scenario,
}

impl RecordKind {
    /// Detects the kind from one record: a record that decodes as a Scenario (it has a
    /// scenario id and timestamps) is one; otherwise it must decode as a tf.Example.
    pub fn of_record(path: &Path, rec: &Record) -> Result<RecordKind> {
        if scene::womd::decode_scenario(path, rec).is_ok() {
            return Ok(RecordKind::Scenario);
        }
        ExampleScene::decode(path, rec)
            .map(|_| RecordKind::TfExample)
            .map_err(|e| {
                FeatureError::bad_input(
                    &path.display().to_string(),
                    &format!("record {}", rec.index),
                    format!("neither a WOMD Scenario nor a WOMD v1.0 tf.Example: {e}"),
                )
            })
    }

    /// The kind of a shard from its first record; `None` for an empty shard.
    pub fn of_shard(path: &Path) -> Result<Option<RecordKind>> {
        match RecordReader::open(path)?.next() {
            None => Ok(None),
            Some(r) => Ok(Some(Self::of_record(path, &r?)?)),
        }
    }
}

/// One record decoded as variant-A input arrays.
pub fn example_arrays(kind: RecordKind, path: &Path, rec: &Record) -> Result<ExampleArrays> {
    match kind {
        RecordKind::TfExample => ExampleArrays::from_example(&ExampleScene::decode(path, rec)?),
        RecordKind::Scenario => {
            ExampleArrays::from_scenario(&scene::womd::decode_scenario(path, rec)?)
        }
    }
}

/// One record decoded as a scene for variant B.
pub fn scenario(kind: RecordKind, path: &Path, rec: &Record) -> Result<Scenario> {
    match kind {
        RecordKind::Scenario => Ok(scene::womd::decode_scenario(path, rec)?),
        RecordKind::TfExample => Ok(ExampleScene::decode(path, rec)?.to_scenario()?),
    }
}
