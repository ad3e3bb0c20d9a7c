//! Inputs the fuzz targets (`fuzz/`) found, kept as regression tests: each goes through the
//! same checks as `fuzz_targets/tfrecord_scenario.rs` (no panic; the fault locator agrees with
//! prost on whether the wire format is sound; the decoder agrees with prost +
//! `scenario_from_proto`).

use std::path::Path;

use prost::Message as _;
use scene::tfrecord::{Record, RecordReader};

fn check(data: &[u8]) {
    let path = Path::new("<regression>");
    for record in RecordReader::new(path, data).allow_empty(true) {
        let Ok(record) = record else { break };
        let _ = scene::womd::decode_scenario(path, &record);
    }
    let record = Record {
        index: 0,
        offset: 0,
        data: data.to_vec(),
    };
    let ours = scene::womd::decode_scenario(path, &record).ok();
    let prost = scene::womd::proto::Scenario::decode(data);
    let fault = scene::womd::locate::locate(data);
    assert_eq!(
        prost.is_ok(),
        fault.is_none(),
        "prost: {:?}, locator: {fault:?}",
        prost.as_ref().err()
    );
    let theirs = prost.ok().and_then(|m| {
        let named = m.scenario_id.as_deref().is_some_and(|id| !id.is_empty());
        (named && !m.timestamps_seconds.is_empty())
            .then(|| scene::womd::scenario_from_proto(&m).ok())
            .flatten()
    });
    assert_eq!(
        format!("{ours:?}"),
        format!("{theirs:?}"),
        "the decoder and prost disagree"
    );
}

#[test]
fn every_kept_fuzz_input_passes() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        println!("{}", path.display());
        check(&data);
        n += 1;
    }
    assert!(n >= 1, "no regression inputs in {}", dir.display());
}

/// The first finding: a 10-byte varint whose last byte overflows 64 bits (prost refuses it;
/// the locator took it).
#[test]
fn a_varint_overflowing_64_bits_is_a_fault() {
    let data = [
        0x50, 0xff, 0xe8, 0xe8, 0xff, 0xff, 0xff, 0xef, 0xff, 0xff, 0x52,
    ];
    let fault = scene::womd::locate::locate(&data).expect("a fault");
    assert_eq!(fault.field, "current_time_index");
    assert!(fault.what.contains("overflows"), "{}", fault.what);
    check(&data);
}

/// The second finding: a key varint above 32 bits (prost: "invalid key"), which the locator
/// truncated to a field number and took.
#[test]
fn a_key_above_32_bits_is_a_fault() {
    let data = [0xc2, 0xed, 0xef, 0xff, 0x1a];
    assert!(scene::womd::proto::Scenario::decode(&data[..]).is_err());
    let fault = scene::womd::locate::locate(&data).expect("a fault");
    assert_eq!(fault.offset, 0);
    assert!(fault.what.contains("out of range"), "{}", fault.what);
    check(&data);
}

/// The third finding: an unknown field of group wire type inside a track, which prost skips up
/// to its end tag, and the locator called a fault.
#[test]
fn an_unknown_group_is_skipped_as_prost_skips_it() {
    // tracks { <field 4> start-group ... <field 4> end-group }
    let data = [0x12, 0x04, 0x23, 0x08, 0x01, 0x24];
    assert!(scene::womd::proto::Scenario::decode(&data[..]).is_ok());
    assert_eq!(scene::womd::locate::locate(&data), None);
    // A group that ends with another field's end tag, or an end tag alone, is a fault.
    for bad in [&[0x12, 0x02, 0x23, 0x2c][..], &[0x12, 0x01, 0x24][..]] {
        assert!(scene::womd::proto::Scenario::decode(bad).is_err());
        assert!(scene::womd::locate::locate(bad).is_some());
    }
    check(&data);
}
