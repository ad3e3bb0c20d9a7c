"""redmotion.data.ScenarioDataset and redmotion.synth."""

import numpy as np

import redmotion
from redmotion import data, features, synth


def test_dataset_without_torch(synth_womd):
    ds = data.ScenarioDataset(synth_womd)
    ids = [s.scenario_id for s in ds]
    assert len(ids) == 12
    parts = [[s.scenario_id for s in data.ScenarioDataset(synth_womd, shard_index=i, num_shards=3)]
             for i in range(3)]
    assert sorted(sum(parts, [])) == sorted(ids)
    ds_b = data.ScenarioDataset(synth_womd, transform=features.variant_b)
    first = next(iter(ds_b))
    assert set(first) == {"packed", "inputs"}


def test_dataset_formats(synth_av2, shared):
    assert len(list(data.ScenarioDataset(synth_av2, format="av2"))) == 3
    f = shared / "data" / "womd" / "motion_data_one_example.tfrecord"
    scenes = list(data.ScenarioDataset(f, format="tf_example"))
    assert len(scenes) == 1 and scenes[0].source == "womd_tf_example"


def test_synth_is_deterministic(tmp_path):
    a = synth.generate(3, seed=11)
    b = synth.generate(3, seed=11)
    assert [x.to_bytes() for x in a] == [x.to_bytes() for x in b]
    assert synth.generate(1, seed=11, start=2)[0].to_bytes() == a[2].to_bytes()
    # In memory as written: the files hold the same scenes.
    files = synth.write(tmp_path, 3, seed=11, shard_size=3)
    on_disk = list(redmotion.womd.read(files))
    assert [x.to_bytes() for x in on_disk] == [x.to_bytes() for x in a]
    av = synth.generate(2, seed=1, format="av2")
    assert av[0].timestamps_seconds.shape == (110,) and av[0].av2["city"]


def test_dataset_in_a_torch_dataloader(synth_womd):
    import pytest

    torch = pytest.importorskip("torch")
    loader = torch.utils.data.DataLoader(
        data.ScenarioDataset(synth_womd, transform=lambda s: s.scenario_id),
        batch_size=None, num_workers=2)
    ids = list(loader)
    assert sorted(ids) == sorted(s.scenario_id for s in redmotion.womd.read(synth_womd))


def test_worker_sharding_follows_torch_worker_info(synth_womd, monkeypatch):
    """Without installing torch: the loader's worker info and the distributed rank decide the
    part each process reads (a stand-in for torch.utils.data / torch.distributed)."""
    import sys
    import types

    state = {"worker": None, "rank": None}
    torch = types.ModuleType("torch")
    tud = types.ModuleType("torch.utils.data")
    tud.get_worker_info = lambda: state["worker"]
    dist = types.ModuleType("torch.distributed")
    dist.is_available = lambda: True
    dist.is_initialized = lambda: state["rank"] is not None
    dist.get_rank = lambda: state["rank"][0]
    dist.get_world_size = lambda: state["rank"][1]
    utils = types.ModuleType("torch.utils")
    utils.data = tud
    torch.utils, torch.distributed = utils, dist
    for name, mod in (("torch", torch), ("torch.utils", utils), ("torch.utils.data", tud),
                      ("torch.distributed", dist)):
        monkeypatch.setitem(sys.modules, name, mod)
    everything = sorted(s.scenario_id for s in data.ScenarioDataset(synth_womd))
    seen = []
    for rank in range(2):
        for worker in range(2):
            state["rank"] = (rank, 2)
            state["worker"] = types.SimpleNamespace(id=worker, num_workers=2)
            seen.append([s.scenario_id for s in data.ScenarioDataset(synth_womd)])
    # 3 files over 4 processes: split by records (as --shard 0..3/4 splits them), disjoint
    # parts that together are everything, and no process idle.
    assert sorted(sum(seen, [])) == everything
    assert all(seen)
