//! The training stream: shapes, determinism per (seed, epoch), independence of thread count.

use features::stream::{ABatchStream, StreamConfig};

#[test]
fn batches_have_fixed_shapes_and_deterministic_order() {
    let input = testdata::require_shared!("data/womd/motion_data_one_example.tfrecord");
    // The same shard three times = 24 samples.
    let shards = vec![input.clone(), input.clone(), input];
    let run = |threads: usize, epoch: u64| {
        let mut cfg = StreamConfig::new(shards.clone());
        cfg.batch_size = 5;
        cfg.shuffle_buffer = 10;
        cfg.chunk_records = 2;
        cfg.threads = threads;
        cfg.epoch = epoch;
        cfg.seed = 11;
        ABatchStream::new(cfg)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap()
    };
    let a = run(1, 0);
    let b = run(2, 0);
    let c = run(2, 1);
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(
        a.iter().map(|b| b.size).collect::<Vec<_>>(),
        vec![5, 5, 5, 5, 4]
    );
    for batch in &a {
        assert_eq!(batch.env_idx.len(), batch.size * 1200);
        assert_eq!(batch.env_pos.len(), batch.size * 2400);
        assert_eq!(batch.gt_future.len(), batch.size * 160);
        assert!(batch.env_pos_b.is_none());
    }
}
