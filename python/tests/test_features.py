"""redmotion.features: the same tensors as `redmotion features` writes."""

import numpy as np

import redmotion
from redmotion import features, womd
from conftest import read_safetensors, run_cli


def _same(py: dict, file: dict):
    assert set(py) == set(file), set(py) ^ set(file)
    for k in py:
        assert py[k].dtype == file[k].dtype, k
        assert py[k].shape == file[k].shape, k
        np.testing.assert_array_equal(py[k], file[k], err_msg=k)


def test_variant_a_and_b_equal_the_cli(synth_womd, tmp_path, cli):
    shard = womd.list_shards(synth_womd)[0]
    scenes = list(womd.read(shard))
    run_cli(cli, "features", "--variant", "a", shard, "--out", tmp_path / "a")
    run_cli(cli, "features", "--variant", "b", shard, "--out", tmp_path / "b")
    n = 0
    for s in scenes:
        got = features.variant_a(s)
        files = sorted((tmp_path / "a" / s.scenario_id).glob("agent_obj*.safetensors"))
        assert sorted(got) == sorted(int(f.stem[len("agent_obj"):]) for f in files)
        for f in files:
            _same(got[int(f.stem[len("agent_obj"):])], read_safetensors(f))
            n += 1
        b = features.variant_b(s)
        _same(b["packed"], read_safetensors(tmp_path / "b" / f"{s.scenario_id}.packed.safetensors"))
        _same(b["inputs"], read_safetensors(tmp_path / "b" / f"{s.scenario_id}.inputs.safetensors"))
    assert n > 0


def test_augmented_view_is_deterministic(synth_womd):
    s = next(iter(womd.read(synth_womd)))
    a1 = features.variant_a(s, augment_seed=5)
    a2 = features.variant_a(s, augment_seed=5)
    k = next(iter(a1))
    assert "env_pos_b" in a1[k]
    np.testing.assert_array_equal(a1[k]["env_pos_b"], a2[k]["env_pos_b"])
    assert "env_pos_b" not in features.variant_a(s)[k]


def test_tf_example_path_equals_the_cli(shared, tmp_path, cli):
    f = shared / "data" / "womd" / "motion_data_one_example.tfrecord"
    run_cli(cli, "features", "--variant", "a", f, "--out", tmp_path)
    ex = next(iter(womd.read_examples(f)))
    got = features.variant_a(ex.to_scenario())
    files = sorted((tmp_path / ex.scenario_id).glob("*.safetensors"))
    assert len(files) == len(got) == 8
    for p in files:
        _same(got[int(p.stem[len("agent_obj"):])], read_safetensors(p))


def test_variant_a_matches_the_reference_fixture(shared):
    """The reference preprocessing's tensors (README 2.1) for the real tf.Example scene."""
    d = shared / "fixtures" / "features" / "a" / "motion_data_one_example"
    ex = next(iter(womd.read_examples(shared / "data" / "womd" / "motion_data_one_example.tfrecord")))
    got = features.variant_a(ex.to_scenario())
    fixtures = sorted(d.glob("agent_*_obj*.safetensors"))
    assert fixtures
    for p in fixtures:
        obj = int(p.stem.split("obj")[1])
        want = read_safetensors(p)
        mine = got[obj]
        for name in ("ego_pos", "env_pos", "gt_future"):
            if name in want:
                np.testing.assert_allclose(mine[name].astype(np.float64),
                                           want[name].astype(np.float64), atol=1e-4, err_msg=(p.name, name))
