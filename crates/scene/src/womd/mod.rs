//! WOMD readers and writers: `Scenario` protos in TFRecord shards, and v1.0 `tf.Example`s.

pub mod convert;
pub mod locate;
pub mod proto;
pub mod tf_example;
mod wire;

use std::path::{Path, PathBuf};

use prost::Message;

use crate::error::{Result, SceneError};
use crate::scenario::Scenario;
use crate::tfrecord::{Record, RecordReader, RecordWriter};
use wire::WireFault;

pub use convert::{scenario_from_proto, scenario_to_proto};

/// Decodes one TFRecord payload into a [`Scenario`]; `path`/`record` give the error context.
///
/// The record is read straight from the wire format (`wire`, which accepts what prost accepts
/// and checks what [`scenario_from_proto`] checks). A record that is not a sound protobuf
/// message is reported with the field path and byte where it breaks ([`locate`]); one that is
/// sound but fails a check, with the element and field.
pub fn decode_scenario(path: &Path, record: &Record) -> Result<Scenario> {
    let decode_error = |detail: String| SceneError::Decode {
        path: path.to_path_buf(),
        record: record.index,
        offset: record.offset,
        message: "waymo.open_dataset.Scenario",
        detail,
    };
    wire::decode(&record.data).map_err(|fault| match fault {
        WireFault::Malformed(words) => {
            let hint = if tf_example::ExampleScene::decode(path, record).is_ok() {
                " (the record is a WOMD v1.0 tf.Example: read it as a tf.Example file)"
            } else {
                ""
            };
            decode_error(format!("{}{hint}", fault_text(record, words)))
        }
        // A record that happens to parse as protobuf but is something else (a tf.Example
        // parses: its field 1 reads as packed `timestamps_seconds`) lacks the id every
        // Scenario carries.
        WireFault::NotAScenario => decode_error(
            "no scenario_id or no timestamps_seconds (is this a tf.Example file?)".into(),
        ),
        WireFault::Invalid { id, what } => SceneError::BadRecord {
            path: path.to_path_buf(),
            record: record.index,
            offset: record.offset,
            what: format!("scenario {id}: {what}"),
        },
    })
}

/// Where the record breaks, for an error message: the proto field path and the byte of the
/// file (the record's payload starts 12 bytes after its frame), from [`locate::locate`]; the
/// decoder's own words when the wire format is sound.
pub fn fault_text(record: &Record, decoder_error: &str) -> String {
    fault_text_with(record, decoder_error, locate::locate)
}

/// [`fault_text`] with another schema's locator ([`locate::locate_example`]).
pub fn fault_text_with(
    record: &Record,
    decoder_error: &str,
    locate: fn(&[u8]) -> Option<locate::Fault>,
) -> String {
    match locate(&record.data) {
        Some(fault) => {
            let byte = record.offset + 12 + fault.offset as u64;
            if fault.field.is_empty() {
                format!("at byte {byte}: {}", fault.what)
            } else {
                format!("field {} at byte {byte}: {}", fault.field, fault.what)
            }
        }
        None => decoder_error.to_string(),
    }
}

/// Encodes a scenario as the bytes of one TFRecord payload.
pub fn encode_scenario(scenario: &Scenario) -> Vec<u8> {
    scenario_to_proto(scenario).encode_to_vec()
}

/// Streams the scenarios of one TFRecord file, one record in memory at a time.
pub struct ScenarioReader {
    records: RecordReader,
    skip_corrupt: bool,
    skipped: usize,
}

impl ScenarioReader {
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Ok(Self {
            records: RecordReader::open(path)?,
            skip_corrupt: false,
            skipped: 0,
        })
    }

    /// Read only the records `filter` keeps (a job shard's part of the file).
    pub fn only(mut self, filter: crate::shard::RecordFilter) -> Self {
        self.records = self.records.only(filter);
        self
    }

    /// Skip records that frame correctly but do not decode as a valid Scenario, counting them
    /// (see [`ScenarioReader::skipped`]). Framing errors (bad CRC, truncation) still end the
    /// stream with an error, since the position of the next record is unknown.
    pub fn skip_corrupt(mut self, yes: bool) -> Self {
        self.skip_corrupt = yes;
        self
    }

    /// Records skipped so far under `skip_corrupt`.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    pub fn path(&self) -> &Path {
        self.records.path()
    }
}

impl Iterator for ScenarioReader {
    type Item = Result<Scenario>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let record = match self.records.next()? {
                Ok(r) => r,
                // Intact framing, damaged data: skippable like an undecodable record.
                Err(e) if self.skip_corrupt && e.is_skippable_record() => {
                    tracing::warn!("skipping corrupt record: {e}");
                    self.skipped += 1;
                    continue;
                }
                Err(e) => return Some(Err(e)),
            };
            match decode_scenario(self.records.path(), &record) {
                Ok(s) => return Some(Ok(s)),
                Err(e) if self.skip_corrupt => {
                    tracing::warn!("skipping corrupt record: {e}");
                    self.skipped += 1;
                }
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// Reads every scenario of one TFRecord file.
pub fn read_scenarios(path: impl AsRef<Path>) -> Result<Vec<Scenario>> {
    ScenarioReader::open(path)?.collect()
}

/// Writes scenarios as WOMD `Scenario` records.
pub struct ScenarioWriter {
    records: RecordWriter,
}

impl ScenarioWriter {
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Ok(Self {
            records: RecordWriter::create(path)?,
        })
    }

    /// Validates and appends one scenario.
    pub fn write(&mut self, scenario: &Scenario) -> Result<()> {
        scenario.validate()?;
        self.records.write(&encode_scenario(scenario))
    }

    pub fn records(&self) -> usize {
        self.records.records()
    }

    pub fn finish(self) -> Result<()> {
        self.records.finish().map(|_| ())
    }
}

/// Writes `scenarios` into one TFRecord file.
pub fn write_scenarios(path: impl AsRef<Path>, scenarios: &[Scenario]) -> Result<()> {
    let mut w = ScenarioWriter::create(path)?;
    for s in scenarios {
        w.write(s)?;
    }
    w.finish()
}

/// Streams scenarios over many shards in order, one record in memory at a time.
pub struct ShardStream {
    shards: std::vec::IntoIter<PathBuf>,
    current: Option<ScenarioReader>,
    skip_corrupt: bool,
    skipped: usize,
}

impl ShardStream {
    /// `shards` as returned by [`crate::inputs::expand`].
    pub fn new(shards: Vec<PathBuf>) -> Self {
        Self {
            shards: shards.into_iter(),
            current: None,
            skip_corrupt: false,
            skipped: 0,
        }
    }

    pub fn skip_corrupt(mut self, yes: bool) -> Self {
        self.skip_corrupt = yes;
        self
    }

    /// Records skipped so far (finished shards and the current one).
    pub fn skipped(&self) -> usize {
        self.skipped + self.current.as_ref().map_or(0, |r| r.skipped())
    }
}

impl Iterator for ShardStream {
    type Item = Result<Scenario>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(reader) = &mut self.current {
                match reader.next() {
                    Some(item) => return Some(item),
                    None => {
                        self.skipped += reader.skipped();
                        self.current = None;
                    }
                }
            }
            let path = self.shards.next()?;
            match ScenarioReader::open(&path) {
                Ok(r) => self.current = Some(r.skip_corrupt(self.skip_corrupt)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
