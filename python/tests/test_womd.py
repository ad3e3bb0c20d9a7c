"""redmotion.womd: reading, writing, dense arrays, pickling, corrupt input."""

import pickle
import threading

import numpy as np
import pytest

import redmotion
from redmotion import womd


def test_read_streams_every_scene_in_shard_order(synth_womd):
    files = womd.list_shards(synth_womd)
    assert len(files) == 3
    scenes = list(womd.read(synth_womd))
    assert len(scenes) == 12
    # The same order with one decoding thread as with all cores, and as reading file by file.
    one = [s.scenario_id for s in womd.read(str(synth_womd), threads=1)]
    by_file = [s.scenario_id for f in files for s in womd.read(f)]
    assert [s.scenario_id for s in scenes] == one == by_file
    assert womd.read([str(f) for f in files]).files == files
    # Globs.
    assert len(list(womd.read(str(synth_womd / "synthetic.tfrecord-*")))) == 12


def test_scenario_fields_and_to_arrays_agree(synth_womd):
    s = next(iter(womd.read(synth_womd)))
    assert isinstance(s, redmotion.Scenario)
    assert s.timestamps_seconds.shape == (91,) and s.current_time_index == 10
    tracks = s.tracks
    arr = s.to_arrays()
    a = len(tracks)
    assert arr["states"].shape == (a, 91, 9) and arr["states"].dtype == np.float32
    assert arr["valid"].shape == (a, 91) and arr["valid"].dtype == np.bool_
    wide = s.to_arrays(dtype="float64")
    for i, t in enumerate(tracks):
        assert arr["object_id"][i] == t.id
        assert arr["object_type"][i] == t.object_type
        np.testing.assert_array_equal(wide["states"][i], t.states)
        np.testing.assert_array_equal(arr["valid"][i], t.valid)
        np.testing.assert_array_equal(t.states[:, 0], t.center_x)
        np.testing.assert_array_equal(t.states[:, 8], t.velocity_y)
    assert list(arr["tracks_to_predict"]) == list(s.tracks_to_predict)
    assert arr["sdc_track_index"] == (s.sdc_track_index if s.sdc_track_index is not None else -1)
    feats = s.map_features
    off = arr["map_polyline_offsets"]
    assert len(off) == len(feats) + 1
    for f, feature in enumerate(feats):
        np.testing.assert_array_equal(wide["map_points"][off[f] : off[f + 1]], feature.polyline)
        assert redmotion.MAP_FEATURE_TYPES[arr["map_feature_type"][f]] == feature.type
        assert arr["map_feature_id"][f] == feature.id
    dyn = s.dynamic_map_states
    assert len(dyn) == arr["traffic_light_valid"].shape[0]
    for t, lanes in enumerate(dyn):
        assert arr["traffic_light_valid"][t].sum() == len(lanes)
        for j, lane in enumerate(lanes):
            assert arr["traffic_light_lane_id"][t, j] == lane["lane"]
    with pytest.raises(redmotion.RedmotionError, match="dtype"):
        s.to_arrays(dtype="int8")


def test_write_read_round_trip_and_bytes(synth_womd, tmp_path):
    scenes = list(womd.read(synth_womd))
    out = tmp_path / "copy.tfrecord"
    assert womd.write(out, scenes) == 12
    back = list(womd.read(out))
    assert [s.to_bytes() for s in back] == [s.to_bytes() for s in scenes]
    again = redmotion.Scenario.from_bytes(scenes[3].to_bytes())
    assert again.scenario_id == scenes[3].scenario_id
    with pytest.raises(redmotion.RedmotionError, match="Scenario"):
        redmotion.Scenario.from_bytes(b"\x00\x01garbage")


def test_pickle_is_lossless(synth_womd):
    s = next(iter(womd.read(synth_womd)))
    back = pickle.loads(pickle.dumps(s))
    assert back.to_bytes() == s.to_bytes()
    np.testing.assert_array_equal(back.to_arrays()["states"], s.to_arrays()["states"])


def test_shards_split_disjointly(synth_womd):
    all_ids = [s.scenario_id for s in womd.read(synth_womd)]
    parts = [[s.scenario_id for s in womd.read(synth_womd, shard_index=i, num_shards=2)] for i in range(2)]
    assert sorted(parts[0] + parts[1]) == sorted(all_ids)
    assert not set(parts[0]) & set(parts[1])
    with pytest.raises(redmotion.RedmotionError, match="shard_index"):
        womd.read(synth_womd, shard_index=2, num_shards=2)


def test_more_shards_than_files_split_records(synth_womd):
    """With fewer files than shards every part reads every file and keeps its records
    (round-robin), as `redmotion ... --shard I/N` does: the parts partition the records."""
    files = womd.list_shards(synth_womd)
    n = len(files) + 1
    all_ids = [s.scenario_id for s in womd.read(synth_womd)]
    parts = [[s.scenario_id for s in womd.read(synth_womd, shard_index=i, num_shards=n)]
             for i in range(n)]
    assert sorted(sum(parts, [])) == sorted(all_ids)
    # 3 files of 4 records in 4 parts: each file gives one record to each part.
    assert [len(p) for p in parts] == [len(all_ids) // n] * n


def _corrupt_copy(src, dst):
    """A copy of `src` with one byte of the second record's payload flipped (data CRC wrong)."""
    raw = bytearray(src.read_bytes())
    first = int.from_bytes(raw[:8], "little")
    second_start = 8 + 4 + first + 4
    raw[second_start + 12 + 5] ^= 0xFF
    dst.write_bytes(bytes(raw))


def test_corrupt_record_errors_name_file_and_record(synth_womd, tmp_path):
    bad = tmp_path / "bad.tfrecord"
    _corrupt_copy(womd.list_shards(synth_womd)[0], bad)
    with pytest.raises(redmotion.RedmotionError) as e:
        list(womd.read(bad))
    text = str(e.value)
    assert "bad.tfrecord" in text and "record 1" in text, text
    it = womd.read(bad, skip_corrupt=True)
    assert len(list(it)) == 3
    assert it.skipped == 1


def test_bad_paths_raise():
    with pytest.raises((redmotion.RedmotionError, OSError)) as e:
        womd.read("/nonexistent/dir/file.tfrecord")
    assert "/nonexistent" in str(e.value)
    with pytest.raises(redmotion.RedmotionError, match="paths"):
        womd.read(12345)


def test_not_a_tfrecord(tmp_path):
    p = tmp_path / "x.tfrecord"
    p.write_bytes(b"this is not a tfrecord file at all, just text....")
    with pytest.raises(redmotion.RedmotionError) as e:
        list(womd.read(p))
    assert "x.tfrecord" in str(e.value)


def test_examples_round_trip(tmp_path):
    feats = {
        "scenario/id": [b"abc123"],
        "state/current/x": np.arange(4, dtype=np.float32),
        "state/id": np.array([1, 2, 3, 4]),
    }
    ex = womd.Example(feats)
    out = tmp_path / "ex.tfrecord"
    assert womd.write_examples(out, [ex, ex]) == 2
    back = list(womd.read_examples(out))
    assert len(back) == 2 and back[0].scenario_id == "abc123"
    f = back[1].features
    np.testing.assert_array_equal(f["state/current/x"], feats["state/current/x"])
    assert f["state/id"].dtype == np.int64 and list(f["state/id"]) == [1, 2, 3, 4]
    assert f["scenario/id"] == [b"abc123"]
    assert womd.Example(back[0].features).to_bytes() == ex.to_bytes()
    with pytest.raises(redmotion.RedmotionError, match="scenario/id"):
        womd.Example({"x": np.zeros(2)})


def test_real_scenarios(shared):
    data = shared / "data" / "womd"
    s = list(womd.read(data / "motion_data_one_scenario.tfrecord"))
    assert [x.scenario_id for x in s] == ["637f20cafde22ff8"]
    s2 = list(womd.read(data / "womd_scenario_input.tfrecord"))[0]
    assert s2.scenario_id == "ee519cf571686d19" and len(s2.tracks) == 257
    assert s2.sdc_track_index == 256
    # A WOMD v1.0 tf.Example file: read as examples, converted to the scene model.
    ex = list(womd.read_examples(data / "motion_data_one_example.tfrecord"))
    assert len(ex) == 1 and ex[0].scenario_id == "a3bb37c25ce56418"
    sc = ex[0].to_scenario()
    assert sc.source == "womd_tf_example" and len(sc.tracks) == 128
    # Reading a tf.Example file as Scenario protos says what it is.
    with pytest.raises(redmotion.RedmotionError, match="tf.Example"):
        list(womd.read(data / "motion_data_one_example.tfrecord"))


def test_gil_is_released_during_long_calls(tmp_path):
    """A Python thread keeps running while a long call works in Rust."""
    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        before = counter[0]
        redmotion.synth.write(tmp_path, 40, seed=1, format="womd", shard_size=40)
        during_write = counter[0] - before
        before = counter[0]
        n = sum(1 for _ in womd.read(tmp_path, threads=1))
        during_read = counter[0] - before
    finally:
        stop.set()
        t.join()
    assert n == 40
    assert during_write > 1000, during_write
    assert during_read > 1000, during_read
