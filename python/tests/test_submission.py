"""redmotion.submission: writing, reading back, validating; AV2 parquet."""

import numpy as np
import pytest

import redmotion
from redmotion import av2, metrics, submission, womd
from test_metrics import _cv_predictions

HEADER = dict(account_name="me@example.com", unique_method_name="cv", authors=["A. Author"],
              affiliation="Lab", num_model_parameters="0", uses_lidar_data=False)


@pytest.mark.parametrize("name", ["sub.binproto", "sub.tar.gz"])
def test_write_read_validate(synth_womd, tmp_path, name):
    scenes = list(womd.read(synth_womd))
    preds = _cv_predictions(scenes)
    path = tmp_path / name
    assert submission.write_womd(path, preds, **HEADER) == 12
    header, back = submission.read_womd(path)
    assert header["account_name"] == "me@example.com" and header["authors"] == ["A. Author"]
    assert header["submission_type"] == "motion_prediction"
    assert [b["scenario_id"] for b in back] == [p["scenario_id"] for p in preds]
    for b, p in zip(back, preds):
        np.testing.assert_array_equal(b["object_ids"], p["object_ids"])
        np.testing.assert_array_equal(b["trajectories"], p["trajectories"])
        np.testing.assert_array_equal(b["scores"], p["scores"])
    report = submission.validate(synth_womd, path)
    assert report["valid"], report["text"]
    assert report["scenarios_in_submission"] == 12


def test_validate_reports_every_problem(synth_womd, tmp_path):
    scenes = list(womd.read(synth_womd))
    preds = _cv_predictions(scenes)
    preds[1]["trajectories"][0, 2, 5, 1] = np.nan
    path = tmp_path / "bad.binproto"
    submission.write_womd(path, preds)  # no header fields at all
    report = submission.validate(synth_womd, path)
    assert not report["valid"]
    header = [p for p in report["problems"] if p["header"]]
    assert any("account_name" in p["message"] for p in header)
    assert any("num_model_parameters" in p["message"] for p in header)
    pred = [p for p in report["problems"] if not p["header"] and p["severity"] == "error"]
    assert pred and pred[0]["scenario_id"] == preds[1]["scenario_id"]
    assert pred[0]["object_id"] == int(preds[1]["object_ids"][0])


def test_write_rejects_bad_shapes(tmp_path):
    bad = [{"scenario_id": "x", "object_ids": np.array([1, 2]),
            "trajectories": np.zeros((2, 6, 16, 3)), "scores": np.zeros((2, 6))}]
    with pytest.raises(redmotion.RedmotionError, match="trajectories"):
        submission.write_womd(tmp_path / "x.binproto", bad)
    with pytest.raises(redmotion.RedmotionError, match="scenario_id"):
        submission.write_womd(tmp_path / "x.binproto", [{"object_ids": []}])
    with pytest.raises(redmotion.RedmotionError, match="submission_type"):
        submission.write_womd(tmp_path / "x.binproto", [], submission_type="joint")
    with pytest.raises((redmotion.RedmotionError, OSError)):
        submission.read_womd(tmp_path / "missing.binproto")


def test_av2_submission_round_trip_and_evaluate(synth_av2, tmp_path):
    scenes = list(av2.read(synth_av2))
    assert len(scenes) == 3 and all(s.source == "av2" for s in scenes)
    preds = []
    for s in scenes:
        focal = s.av2["focal_track_id"]
        track = next(t for t in s.tracks if t.av2 and t.av2["track_id"] == focal)
        assert track.valid.all()  # the focal track is observed at every step
        st = track.states[s.current_time_index]
        dt = np.arange(1, 61) / 10.0
        traj = np.stack([st[0] + st[7] * dt, st[1] + st[8] * dt], -1)
        modes = np.stack([traj * 1.0 + q for q in range(6)])[None]
        preds.append({"scenario_id": s.scenario_id, "track_ids": [focal],
                      "trajectories": modes, "probabilities": np.full((1, 6), 1 / 6)})
    path = tmp_path / "av2.parquet"
    assert submission.write_av2(path, preds) == 18
    rows = submission.read_av2(path)
    assert len(rows) == 18 and rows[0]["trajectory"].shape == (60, 2)
    np.testing.assert_allclose(rows[0]["trajectory"], preds[0]["trajectories"][0, 0])
    report = metrics.evaluate(synth_av2, path)
    assert report["num_scenarios"] == 3
    # Every mode is mode 0 shifted by (q, q) metres: the FDE-best mode's minFDE_6 is at most
    # minFDE_1, and the top-1 row (equal probabilities: the first) is mode 0.
    for s, p, per in zip(scenes, preds, report["per_scenario"]):
        track = next(t for t in s.tracks if t.av2 and t.av2["track_id"] == p["track_ids"][0])
        truth = np.stack([track.center_x, track.center_y], -1)[s.current_time_index + 1 :]
        fde0 = np.linalg.norm(p["trajectories"][0, 0, -1] - truth[-1])
        assert per["fde_per_row"][0] == pytest.approx(fde0, rel=1e-9)
        assert per["minFDE_6"] <= per["minFDE_1"] + 1e-12
