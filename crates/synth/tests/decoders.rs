//! The WOMD Scenario decoder (`scene::womd::decode_scenario`, a hand-written wire decoder)
//! against the reference path it replaced, prost's generated messages +
//! `scene::womd::scenario_from_proto`, on synthetic worlds: every scene encoded as the writer
//! encodes it, and the same records mutated (bytes replaced, inserted, removed, cut, spans
//! repeated). Both must accept the same records with the same scene, and reject the rest.

use prost::Message as _;
use scene::tfrecord::Record;
use scene::womd::{decode_scenario, encode_scenario, proto, scenario_from_proto};

/// The reference: prost, the id check, the conversion. `None`: rejected.
fn prost_path(bytes: &[u8]) -> Option<scene::Scenario> {
    let m = proto::Scenario::decode(bytes).ok()?;
    if m.scenario_id.as_deref().is_none_or(str::is_empty) || m.timestamps_seconds.is_empty() {
        return None;
    }
    scenario_from_proto(&m).ok()
}

fn ours(bytes: &[u8]) -> Option<scene::Scenario> {
    let record = Record {
        index: 0,
        offset: 0,
        data: bytes.to_vec(),
    };
    decode_scenario(std::path::Path::new("<synthetic>"), &record).ok()
}

fn same(a: &Option<scene::Scenario>, b: &Option<scene::Scenario>) -> bool {
    // (A mutated double may be a NaN on both sides; Debug spells it the same.)
    a == b || format!("{a:?}") == format!("{b:?}")
}

#[test]
fn synthetic_scenes_decode_as_prost_decodes_them() {
    let config = synth::SynthConfig::default();
    let mut mutator = testdata::mutate::Mutator::new(0x2545_f491_4f6c_dd1d);
    let (mut accepted, mut rejected) = (0, 0);
    for (seed, index) in [(1, 0), (1, 1), (7, 3), (42, 0), (42, 9), (1234, 5)] {
        let scene = synth::generate_scenario(&config, seed, index).expect("scene");
        let good = encode_scenario(&scene);
        let decoded = ours(&good).expect("the decoder reads what the writer wrote");
        assert_eq!(
            prost_path(&good).as_ref(),
            Some(&decoded),
            "seed {seed} scene {index}"
        );
        assert_eq!(decoded.tracks.len(), scene.tracks.len());
        for round in 0..150 {
            let b = mutator.mutate(&good, 60);
            let (a, p) = (ours(&b), prost_path(&b));
            assert!(same(&a, &p), "seed {seed} scene {index} round {round}");
            if a.is_some() {
                accepted += 1;
            } else {
                rejected += 1;
            }
        }
    }
    // The mutations reach both outcomes.
    assert!(
        accepted > 0 && rejected > 0,
        "{accepted} accepted, {rejected} rejected"
    );
}
