"""redmotion.av2: reading and writing AV2 scenario folders."""

import numpy as np
import pytest

import redmotion
from redmotion import av2


def test_read_write_round_trip(synth_av2, tmp_path):
    dirs = av2.list_scenarios(synth_av2)
    assert len(dirs) == 3
    scenes = list(av2.read(synth_av2))
    assert [s.scenario_id for s in scenes] == [d.name for d in dirs]
    for s in scenes:
        assert s.timestamps_seconds.shape == (110,) and s.current_time_index == 49
        out = av2.write(tmp_path, s)
        assert out.name == s.scenario_id
    back = list(av2.read(tmp_path))
    for a, b in zip(scenes, back):
        assert a.av2 == b.av2
        np.testing.assert_array_equal(a.to_arrays(dtype="float64")["states"],
                                      b.to_arrays(dtype="float64")["states"])
        assert [t.av2 for t in a.tracks] == [t.av2 for t in b.tracks]
    # Split as the CLI's --shard splits: contiguous blocks of folders.
    parts = [len(list(av2.read(synth_av2, shard_index=i, num_shards=2))) for i in range(2)]
    assert parts == [1, 2]


def test_real_scenario(shared):
    d = shared / "data" / "av2"
    (s,) = list(av2.read(d))
    assert s.scenario_id == "0a1e6f0a-1817-4a98-b02e-db8c9327d151"
    assert s.av2["city"] == "austin" and s.av2["focal_track_id"] == "138951"
    assert len(s.tracks) == 58 and s.timestamps_seconds.shape == (110,)


def test_not_a_scenario_folder(tmp_path):
    with pytest.raises((redmotion.RedmotionError, OSError)) as e:
        list(av2.read(tmp_path))
    assert str(tmp_path) in str(e.value)
