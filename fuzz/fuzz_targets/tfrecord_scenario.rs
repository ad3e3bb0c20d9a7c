//! Fuzzes the TFRecord framing and the Scenario / tf.Example decoders: any byte string must
//! give records or typed errors, never a panic, an abort or an unbounded allocation; the
//! Scenario decoder must agree with prost + `scenario_from_proto` on every payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scene::tfrecord::RecordReader;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("<fuzz>");
    for record in RecordReader::new(path, data).allow_empty(true) {
        let Ok(record) = record else { break };
        let _ = scene::womd::decode_scenario(path, &record);
        if let Ok(ex) = scene::womd::tf_example::ExampleScene::decode(path, &record) {
            let _ = ex.to_scenario();
        }
    }
    // A job shard's view of the same bytes: records of other shards are stepped over unchecked.
    if let Some((&pick, _)) = data.split_first() {
        let stride = usize::from(pick % 5) + 1;
        let filter = scene::shard::RecordFilter {
            stride,
            offset: usize::from(pick / 5) % stride,
        };
        for record in RecordReader::new(path, data).allow_empty(true).only(filter) {
            let Ok(record) = record else { break };
            assert!(filter.keeps(record.index), "a record of another shard was handed out");
        }
    }
    // The raw bytes as a single record payload, past the framing checks.
    let record = scene::tfrecord::Record { index: 0, offset: 0, data: data.to_vec() };
    let ours = scene::womd::decode_scenario(path, &record);
    // The fault locator names a field wherever prost refuses the wire format, and never
    // claims a fault in bytes prost accepts.
    use prost::Message as _;
    let msg = scene::womd::proto::Scenario::decode(data);
    let fault = scene::womd::locate::locate(data);
    assert_eq!(msg.is_ok(), fault.is_none(), "prost ok: {}, locator: {fault:?}", msg.is_ok());
    // The decoder accepts what prost + `scenario_from_proto` accept, with the same scene.
    let theirs = msg.ok().and_then(|m| {
        let named = m.scenario_id.as_deref().is_some_and(|id| !id.is_empty());
        (named && !m.timestamps_seconds.is_empty())
            .then(|| scene::womd::scenario_from_proto(&m).ok())
            .flatten()
    });
    let ours = ours.ok();
    if ours != theirs {
        // (A NaN compares unequal to itself; Debug spells it the same on both sides.)
        assert_eq!(format!("{ours:?}"), format!("{theirs:?}"), "the decoder and prost disagree");
    }
});
