//! Both training streams on the synthetic world (WOMD Scenario TFRecords, as
//! `synth::write_dataset` writes them): record-kind detection, determinism per (seed, epoch)
//! independent of the thread count, different order per epoch, exact resume, and the ids that
//! map predictions back.

use std::path::PathBuf;

use features::stream::{
    ABatchStream, BBatchStream, BStreamConfig, RecordKind, StreamConfig, StreamPosition,
};

/// 6 synthetic scenes in 3 shards.
fn world(tag: &str) -> Vec<PathBuf> {
    let dir = testdata::temp_dir(tag);
    synth::write_dataset(
        &synth::SynthConfig::default(),
        &dir,
        6,
        5,
        synth::OutputFormat::Womd,
        2,
        |_| {},
    )
    .unwrap();
    let shards = scene::inputs::expand(&[&dir]).unwrap();
    assert_eq!(shards.len(), 3);
    shards
}

fn b_cfg(shards: &[PathBuf], threads: usize, epoch: u64) -> BStreamConfig {
    let mut c = BStreamConfig::new(shards.to_vec());
    c.batch_size = 2;
    c.shuffle_buffer = 4;
    c.chunk_records = 2;
    c.threads = threads;
    c.epoch = epoch;
    c.seed = 9;
    c
}

#[test]
fn b_stream_is_deterministic_and_resumable() {
    let shards = world("stream-b");
    assert_eq!(
        RecordKind::of_shard(&shards[0]).unwrap(),
        Some(RecordKind::Scenario)
    );
    let run = |cfg: BStreamConfig| {
        BBatchStream::new(cfg)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap()
    };
    let a = run(b_cfg(&shards, 1, 0));
    let b = run(b_cfg(&shards, 2, 0));
    let c = run(b_cfg(&shards, 2, 1));
    assert_eq!(a, b, "thread count must not change the batches");
    let ids = |v: &[features::b::batch::BBatch]| {
        v.iter()
            .flat_map(|b| b.scenario_id.clone())
            .collect::<Vec<_>>()
    };
    assert_ne!(ids(&a), ids(&c), "another epoch, another order");
    let mut sorted = ids(&a);
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), 6, "every scene once per epoch");
    assert_eq!(
        a.iter().map(|b| b.size()).collect::<Vec<_>>(),
        vec![2, 2, 2]
    );
    for batch in &a {
        assert_eq!(
            batch.inputs.map_attr.len(),
            batch.size() * 8 * 128 * 20 * 38
        );
        assert_eq!(batch.target_object_id.len(), batch.size() * 8);
        assert_eq!(batch.agent_object_id.len(), batch.size() * 64);
        assert!(batch.target_object_id.iter().any(|&id| id >= 0));
    }
    // Resume after one batch: exactly the rest of the uninterrupted stream.
    let pos = StreamPosition {
        epoch: 0,
        batches: 1,
    };
    let mut s = BBatchStream::resume(b_cfg(&shards, 2, 7), pos).unwrap();
    assert_eq!(s.position(), pos);
    let rest: Vec<_> = s.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(rest, a[1..].to_vec());
    assert_eq!(
        s.position(),
        StreamPosition {
            epoch: 0,
            batches: 3
        }
    );
}

#[test]
fn b_training_mode_draws_dropout_and_frames_per_epoch() {
    let shards = world("stream-b-train");
    let cfg = |epoch| {
        let mut c = BStreamConfig::training(shards.clone());
        c.shuffle_buffer = 0;
        c.batch_size = 6;
        c.epoch = epoch;
        c
    };
    let e0: Vec<_> = BBatchStream::new(cfg(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let e0b: Vec<_> = BBatchStream::new(cfg(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let e1: Vec<_> = BBatchStream::new(cfg(1))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(e0, e0b);
    assert_eq!(e0[0].scenario_id, e1[0].scenario_id, "no shuffling");
    assert_ne!(
        e0[0].scenario_center, e1[0].scenario_center,
        "new random frame"
    );
    // Dropout clears about 15 % of the valid history bits of the others.
    let eval: Vec<_> = BBatchStream::new({
        let mut c = BStreamConfig::new(shards.clone());
        c.shuffle_buffer = 0;
        c.batch_size = 6;
        c.preprocess.training = true;
        c
    })
    .unwrap()
    .collect::<Result<_, _>>()
    .unwrap();
    let on =
        |b: &features::b::batch::BBatch| b.inputs.other_valid.iter().filter(|&&v| v).count() as f64;
    let ratio = on(&e0[0]) / on(&eval[0]);
    assert!((0.75..0.95).contains(&ratio), "kept {ratio}");
}

#[test]
fn a_stream_reads_scenario_records_and_resumes() {
    let shards = world("stream-a-scenario");
    let cfg = |threads| {
        let mut c = StreamConfig::new(shards.clone());
        c.batch_size = 3;
        c.shuffle_buffer = 8;
        c.chunk_records = 2;
        c.threads = threads;
        c.seed = 4;
        c
    };
    let a: Vec<_> = ABatchStream::new(cfg(1))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let b: Vec<_> = ABatchStream::new(cfg(2))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(a, b);
    assert!(a.len() >= 2, "{} batches", a.len());
    for batch in &a {
        assert_eq!(batch.scenario_id.len(), batch.size);
        assert_eq!(batch.object_id.len(), batch.size);
    }
    let rest: Vec<_> = ABatchStream::resume(
        cfg(2),
        StreamPosition {
            epoch: 0,
            batches: 1,
        },
    )
    .unwrap()
    .collect::<Result<_, _>>()
    .unwrap();
    assert_eq!(rest, a[1..].to_vec());
}
