"""redmotion.metrics: the drop-in op, breakdown names, configs, evaluate, Evaluator."""

import json
import pickle

import numpy as np
import pytest

import redmotion
from redmotion import metrics, submission, womd

OP_FIELDS = ["min_ade", "min_fde", "miss_rate", "overlap_rate", "map"]


def assert_same_report(a, b, rel=1e-12):
    """Equal reports; floats up to float64 summation order (partial sums merge in any order)."""
    if isinstance(a, dict):
        assert set(a) == set(b), set(a) ^ set(b)
        for k in a:
            assert_same_report(a[k], b[k], rel)
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same_report(x, y, rel)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=rel, abs=1e-15)
    else:
        assert a == b


def _load_case(shared, case):
    d = shared / "fixtures" / "womd-metrics" / "op-cases"
    z = np.load(d / case["file"])
    return {k: z[k] for k in z.files}


def test_op_cases_equal_the_official_op(shared):
    d = shared / "fixtures" / "womd-metrics" / "op-cases"
    cases = json.loads((d / "cases.json").read_text())["cases"]
    assert len(cases) >= 6
    for case in cases:
        args = _load_case(shared, case)
        out = metrics.motion_metrics(**args)
        assert metrics.breakdown_names() == case["breakdown_names"]
        for i, name in enumerate(OP_FIELDS):
            want = np.array(case["official"][name], dtype=np.float64)
            got = np.asarray(out[i], dtype=np.float64)
            assert got.dtype == np.float64 and out[i].dtype == np.float32
            tol = 1e-4 + 1e-4 * np.abs(want) if name in ("min_ade", "min_fde") else 1e-5
            assert np.all(np.abs(got - want) <= tol), (case["file"], name, got, want)
        # Named access as well as the op's positional access.
        np.testing.assert_array_equal(out.mean_average_precision, out[4])
        assert out.soft_mean_average_precision.shape == (9,)


def test_op_argument_forms(shared):
    d = shared / "fixtures" / "womd-metrics" / "op-cases"
    case = json.loads((d / "cases.json").read_text())["cases"][2]
    args = _load_case(shared, case)
    base = metrics.motion_metrics(**args)
    # Positional arguments, other dtypes, no object ids (= agent index here), str ids.
    loose = dict(args)
    loose["prediction_trajectory"] = args["prediction_trajectory"].astype(np.float64)
    loose["prediction_ground_truth_indices"] = args["prediction_ground_truth_indices"].astype(np.int32)
    loose["object_type"] = args["object_type"].tolist()
    loose["object_id"] = None
    loose["scenario_id"] = [s.decode() for s in args["scenario_id"]]
    other = metrics.motion_metrics(**loose)
    for a, b in zip(base, other):
        np.testing.assert_array_equal(a, b)
    # The serialized config (what MTR passes), its text form and None agree.
    config_text = (shared / "fixtures" / "womd-metrics" / "config_challenge.textproto").read_text()
    for config in (metrics.serialize_config(), config_text, None):
        out = metrics.motion_metrics(**args, config=config)
        for a, b in zip(base, out):
            np.testing.assert_array_equal(a, b)
    assert metrics.breakdown_names(config_text) == metrics.breakdown_names()


def _straight_batch(b=2, a=3, m=3, k=6):
    """Agents driving straight along x at 5 m/s; predictions = truth + k metres."""
    rng = np.random.default_rng(0)
    gt = np.zeros((b, a, 91, 7), np.float32)
    t = np.arange(91) / 10.0
    for i in range(b):
        for j in range(a):
            y0 = rng.uniform(-50, 50)
            gt[i, j, :, 0] = 5.0 * t + 10 * j
            gt[i, j, :, 1] = y0
            gt[i, j, :, 2:4] = (4.5, 2.0)
            gt[i, j, :, 5] = 5.0
    valid = np.ones((b, a, 91), bool)
    steps = np.arange(15, 91, 5)
    pred = np.zeros((b, m, k, 1, 16, 2), np.float32)
    for i in range(b):
        for p in range(m):
            for q in range(k):
                pred[i, p, q, 0, :, 0] = gt[i, p % a, steps, 0] + q
                pred[i, p, q, 0, :, 1] = gt[i, p % a, steps, 1]
    score = np.tile(np.linspace(0.5, 0.1, k, dtype=np.float32), (b, m, 1))
    idx = np.tile(np.arange(m)[None, :, None] % a, (b, 1, 1)).astype(np.int64)
    mask = np.ones((b, m, 1), bool)
    types = np.ones((b, a), np.int64)
    return dict(prediction_trajectory=pred, prediction_score=score, ground_truth_trajectory=gt,
                ground_truth_is_valid=valid, prediction_ground_truth_indices=idx,
                prediction_ground_truth_indices_mask=mask, object_type=types)


def test_masked_predictions_do_not_count():
    args = _straight_batch()
    out = metrics.motion_metrics(**args)
    assert out.min_ade[0] == pytest.approx(0.0, abs=1e-6)
    assert out.mean_average_precision[0] == pytest.approx(1.0)
    assert np.all(out.min_ade[3:] == -1.0)  # no pedestrians or cyclists
    garbage = dict(args)
    pred = args["prediction_trajectory"].copy()
    mask = args["prediction_ground_truth_indices_mask"].copy()
    pred[:, 2] = 1e4
    mask[:, 2] = False
    garbage["prediction_trajectory"], garbage["prediction_ground_truth_indices_mask"] = pred, mask
    out2 = metrics.motion_metrics(**garbage)
    assert out2.min_ade[0] == pytest.approx(0.0, abs=1e-6)


def test_bad_op_input_raises_with_the_argument_name():
    args = _straight_batch()
    bad = dict(args, prediction_score=args["prediction_score"][:, :, :3])
    with pytest.raises(redmotion.RedmotionError, match="prediction_score"):
        metrics.motion_metrics(**bad)
    bad = dict(args, prediction_trajectory=args["prediction_trajectory"][..., :10, :])
    with pytest.raises(redmotion.RedmotionError, match="points per trajectory"):
        metrics.motion_metrics(**bad)
    idx = args["prediction_ground_truth_indices"].copy()
    idx[0, 0, 0] = 99
    with pytest.raises(redmotion.RedmotionError, match=r"prediction_ground_truth_indices\[0, 0, 0\] = 99"):
        metrics.motion_metrics(**dict(args, prediction_ground_truth_indices=idx))
    with pytest.raises(redmotion.RedmotionError, match="dimensions"):
        metrics.motion_metrics(**dict(args, ground_truth_is_valid=np.ones(3, bool)))
    with pytest.raises(redmotion.RedmotionError, match="config"):
        metrics.motion_metrics(**args, config=b"\xff\xff\xff")


def test_evaluator_add_batch_equals_the_op_and_merges_exactly():
    args = _straight_batch(b=4)
    whole = metrics.Evaluator()
    whole.add_batch(**args)
    op = metrics.motion_metrics(**args)
    for a, b in zip(op, whole.op_result()):
        np.testing.assert_array_equal(a, b)
    halves = [metrics.Evaluator(), metrics.Evaluator()]
    for h, sl in zip(halves, (slice(0, 2), slice(2, 4))):
        h.add_batch(**{k: v[sl] for k, v in args.items()})
    # As data-parallel workers would: ship the state (pickle), merge, compute once.
    merged = pickle.loads(pickle.dumps(halves[0]))
    merged.merge(pickle.loads(pickle.dumps(halves[1])))
    assert_same_report(merged.result(), whole.result())
    assert merged.scenarios == 4
    again = metrics.Evaluator.from_bytes(merged.to_bytes())
    assert again.result() == merged.result()
    merged.reset()
    assert merged.scenarios == 0
    with pytest.raises(redmotion.RedmotionError, match="different configs"):
        whole.merge(metrics.Evaluator(config="max_predictions: 3"))


def _cv_predictions(scenes, k=6):
    """Constant-velocity modes for every object to predict (test data, not library logic)."""
    steps = np.arange(15, 91, 5)
    out = []
    for s in scenes:
        tracks = s.tracks
        ids, trajs = [], []
        for ti in s.tracks_to_predict:
            t = tracks[ti]
            st = t.states[s.current_time_index]
            dt = (steps - s.current_time_index) / 10.0
            modes = []
            for q in range(k):
                f = [1.0, 0.0, 0.5, 0.75, 1.25, 1.5][q % 6]
                modes.append(np.stack([st[0] + f * st[7] * dt, st[1] + f * st[8] * dt], -1))
            ids.append(t.id)
            trajs.append(modes)
        out.append({
            "scenario_id": s.scenario_id,
            "object_ids": np.array(ids, np.int64),
            "trajectories": np.array(trajs, np.float32).reshape(len(ids), k, 16, 2),
            "scores": np.tile(np.array([0.4, 0.2, 0.15, 0.1, 0.1, 0.05][:k], np.float32), (len(ids), 1)),
        })
    return out


def test_evaluate_file_equals_evaluator_and_cli(synth_womd, tmp_path, cli):
    from conftest import run_cli

    scenes = list(womd.read(synth_womd))
    preds = _cv_predictions(scenes)
    sub = tmp_path / "cv.binproto"
    submission.write_womd(sub, preds, account_name="a@b.c", unique_method_name="cv",
                          authors=["x"], affiliation="y", num_model_parameters="0")
    report = metrics.evaluate(synth_womd, sub)
    ev = metrics.Evaluator()
    for s, p in zip(scenes, preds):
        ev.add(s, p["object_ids"], p["trajectories"], p["scores"])
    assert_same_report(ev.result(), report)
    out = tmp_path / "cli.json"
    run_cli(cli, "evaluate", "--scenarios", synth_womd, "--submission", sub, "--json", out)
    assert_same_report(json.loads(out.read_text()), report)
    assert report["counts"]["scenarios"] == 12


def test_evaluate_refuses_invalid_submissions(synth_womd, tmp_path):
    scenes = list(womd.read(synth_womd))
    preds = _cv_predictions(scenes)
    preds[0]["trajectories"][0, 0, 3, 0] = np.nan
    sub = tmp_path / "nan.binproto"
    submission.write_womd(sub, preds)
    with pytest.raises(redmotion.InvalidSubmissionError) as e:
        metrics.evaluate(synth_womd, sub)
    oid = int(preds[0]["object_ids"][0])
    assert any("not finite" in p and f"object {oid}" in p for p in e.value.problems), e.value.problems
    assert "--allow-invalid" not in str(e.value)
    report = metrics.evaluate(synth_womd, sub, allow_invalid=True)
    assert report["counts"]["scenarios"] == 12


def test_evaluate_womd_fixtures(shared):
    d = shared / "fixtures" / "womd-metrics"
    for case in ("real_cv", "real_scores_equal", "synth_all_mixture"):
        want = json.loads((d / f"{case}.json").read_text())
        files = [(d / f).resolve() for f in want["scenario_files"]]
        got = metrics.evaluate([str(f) for f in files], d / want["submission_file"], allow_invalid=True)
        for name in want["breakdown_names"]:
            for field, tol in (("min_ade", 1e-4), ("min_fde", 1e-4), ("miss_rate", 1e-5),
                               ("overlap_rate", 1e-5), ("map", 1e-5)):
                w, g = want["breakdowns"][name][field], got["breakdowns"][name][field]
                assert abs(w - g) <= tol + tol * abs(w), (case, name, field, g, w)


def test_evaluate_av2_fixtures(shared):
    d = shared / "fixtures" / "av2-metrics"
    for case in ("av2_real_cv", "av2_real_duplicates", "av2_real_equal_prob"):
        want = json.loads((d / f"{case}.json").read_text())
        got = metrics.evaluate([str((d / x).resolve()) for x in want["scenario_dirs"]],
                               d / want["submission_file"])
        assert got["num_scenarios"] == want["num_scenarios"]
        for key, w in want["mean"].items():
            assert abs(got["mean"][key] - w) <= 1e-9 + 1e-9 * abs(w), (case, key, got["mean"][key], w)


def _crc32c(data: bytes) -> int:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    c = 0xFFFFFFFF
    for b in data:
        c = table[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def _tfrecord(payload: bytes) -> bytes:
    """One TFRecord frame with correct masked CRC-32C checksums (so only the payload is bad)."""
    import struct

    def masked(c):
        return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF

    n = struct.pack("<Q", len(payload))
    return n + struct.pack("<I", masked(_crc32c(n))) + payload + struct.pack("<I", masked(_crc32c(payload)))


def test_corrupt_map_feature_is_rejected_by_every_reader_and_by_evaluate(tmp_path):
    """#18 item 2: a Scenario whose map feature the official parser rejects (a truncated varint
    inside `map_features`, frame CRCs intact) fails reading and evaluation, or is skipped."""
    good, other = redmotion.synth.generate(2, seed=21)
    bad_payload = other.to_bytes() + b"\x42\x03\xff\xff\xff"  # field 8 (map_features), broken
    shard = tmp_path / "gt.tfrecord"
    shard.write_bytes(_tfrecord(good.to_bytes()) + _tfrecord(bad_payload))
    with pytest.raises(redmotion.RedmotionError, match=r"record 1 .*map_features"):
        list(womd.read(shard))
    it = womd.read(shard, skip_corrupt=True)
    assert [s.scenario_id for s in it] == [good.scenario_id] and it.skipped == 1
    sub = tmp_path / "cv.binproto"
    submission.write_womd(sub, _cv_predictions([good, other]))
    for allow in (False, True):
        with pytest.raises(redmotion.RedmotionError, match="map_features"):
            metrics.evaluate(shard, sub, allow_invalid=allow)
    with pytest.raises(redmotion.RedmotionError, match="map_features"):
        submission.validate(shard, sub)
