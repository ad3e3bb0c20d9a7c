//! The dataset writer: WOMD shards that the foundation reader reads back equal to the generated
//! scenes, independent of the thread count; the AV2 layout read back by the `av2` reader.

use scene::SourceFormat;
use std::cell::RefCell;
use synth::{OutputFormat, SynthConfig, generate_scenario, write_dataset};

#[test]
fn womd_shards_read_back_equal_to_the_generated_scenes() {
    let cfg = SynthConfig::default();
    let dir = testdata::temp_dir("synth-womd");
    let calls = RefCell::new(Vec::new());
    let summary = write_dataset(&cfg, &dir, 5, 11, OutputFormat::Womd, 2, |n| {
        calls.borrow_mut().push(n)
    })
    .unwrap();
    assert_eq!(calls.into_inner(), vec![1, 2, 3, 4, 5]);
    assert_eq!(summary.scenarios, 5);
    let names: Vec<String> = summary
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "synthetic.tfrecord-00000-of-00003",
            "synthetic.tfrecord-00001-of-00003",
            "synthetic.tfrecord-00002-of-00003"
        ]
    );
    // Shard discovery sees the shards only (the manifest is hidden).
    let shards = scene::inputs::expand(&[&dir]).unwrap();
    assert_eq!(shards, summary.files);
    let mut index = 0;
    for shard in &shards {
        for mut read in scene::womd::read_scenarios(shard).unwrap() {
            let generated = generate_scenario(&cfg, 11, index).unwrap();
            assert_eq!(read.source, SourceFormat::WomdScenario);
            read.source = SourceFormat::Synthetic;
            assert_eq!(
                read, generated,
                "scenario {index} differs after the round trip"
            );
            index += 1;
        }
    }
    assert_eq!(index, 5);
    assert!(summary.tracks > 0 && summary.tracks_to_predict > 0 && summary.map_features > 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let cfg = SynthConfig::default();
    let write = |threads: usize| {
        let dir = testdata::temp_dir("synth-threads");
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let summary = pool
            .install(|| write_dataset(&cfg, &dir, 6, 5, OutputFormat::Womd, 4, |_| {}))
            .unwrap();
        let bytes: Vec<Vec<u8>> = summary
            .files
            .iter()
            .map(|p| std::fs::read(p).unwrap())
            .collect();
        std::fs::remove_dir_all(&dir).unwrap();
        bytes
    };
    assert_eq!(write(1), write(3));
}

#[test]
fn zero_shard_size_is_refused() {
    let dir = testdata::temp_dir("synth-zero");
    let err = write_dataset(
        &SynthConfig::default(),
        &dir,
        3,
        1,
        OutputFormat::Womd,
        0,
        |_| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("shard size"), "{err}");
}

#[cfg(feature = "av2")]
#[test]
fn av2_layout_reads_back() {
    let cfg = SynthConfig::default();
    let dir = testdata::temp_dir("synth-av2");
    let summary = write_dataset(&cfg, &dir, 2, 3, OutputFormat::Av2, 1, |_| {}).unwrap();
    assert_eq!(summary.files.len(), 2);
    for (i, folder) in summary.files.iter().enumerate() {
        let generated =
            synth::generate_scenario_on(&cfg, 3, i as u64, OutputFormat::Av2.timeline()).unwrap();
        assert_eq!(generated.num_steps(), 110);
        assert_eq!(generated.current_time_index, 49);
        let read = av2::read_scenario_dir(folder).unwrap();
        assert_eq!(read.num_steps(), 110);
        assert_eq!(read.current_time_index, 49);
        // The written scene is the generated one with its AV2 facts: a focal track observed
        // at all 110 steps (not necessarily the first WOMD-style track to predict), a UUID.
        let facts = synth::av2_facts::as_av2_scenario(
            generated.clone(),
            3,
            i as u64,
            cfg.max_tracks_to_predict,
        )
        .unwrap();
        let focal_track = &facts.tracks[facts.tracks_to_predict[0].track_index];
        assert!(focal_track.states.iter().all(|s| s.valid));
        let info = read.av2.as_ref().unwrap();
        assert_eq!(info.focal_track_id, focal_track.id.to_string());
        assert_eq!(read.id, facts.id);
        assert_eq!(info.city, facts.av2.as_ref().unwrap().city);
        assert_eq!(info.map_id, facts.av2.as_ref().unwrap().map_id);
        let sdc = read.sdc_track_index.expect("AV track");
        let g_sdc = &generated.tracks[generated.sdc_track_index.unwrap()];
        let r_sdc = &read.tracks[sdc];
        for (a, b) in g_sdc.states.iter().zip(&r_sdc.states) {
            assert!(
                (a.center_x - b.center_x).abs() < 1e-6 && (a.center_y - b.center_y).abs() < 1e-6
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
