"""Python-side throughput beside the CLI's, on a synthetic world (no download).

    python python/benchmarks/bench.py [--scenes 400] [--shards 8] [--runs 5] [--cli target/release/redmotion]

Prints medians over --runs (Python and CLI runs alternate) of: scenarios/s read into Scenario objects (womd.read), and with
every scene converted to dense numpy arrays (to_arrays); the same read by `redmotion inspect`;
objects/s evaluated by metrics.evaluate and by `redmotion evaluate`; objects/s of the drop-in
motion_metrics on op-shaped batches; peak resident memory of this process and of the CLI.
The issue's reference point, TensorFlow + the official protos, is not installed here: run the
same read with them where they are (tf.data.TFRecordDataset + scenario_pb2.Scenario.FromString
+ the numpy conversion of to_arrays) to compare.
"""

import argparse
import os
import pathlib
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import redmotion
from redmotion import metrics, submission, synth, womd


def timed(fn, runs):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def timed_pair(fa, fb, runs):
    """Median seconds of `fa` and `fb`, run alternately, so that the VM's drift hits both alike."""
    ta, tb = [], []
    for _ in range(runs):
        for f, t in ((fa, ta), (fb, tb)):
            t0 = time.perf_counter()
            f()
            t.append(time.perf_counter() - t0)
    return statistics.median(ta), statistics.median(tb)


def cli_peak_mib(cmd):
    """Peak RSS of one CLI run, measured from a small fresh Python process (a child forked from
    this one would count this process's pages too)."""
    probe = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
             "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", probe, *cmd], check=True, capture_output=True, text=True)
    return int(out.stdout.strip()) / 1024


def cv_predictions(scenes):
    steps = np.arange(15, 91, 5)
    preds = []
    for s in scenes:
        ids, trajs = [], []
        tracks = s.tracks
        for ti in s.tracks_to_predict:
            st = tracks[ti].states[s.current_time_index]
            dt = (steps - s.current_time_index) / 10.0
            modes = [np.stack([st[0] + f * st[7] * dt, st[1] + f * st[8] * dt], -1)
                     for f in (1.0, 0.0, 0.5, 0.75, 1.25, 1.5)]
            ids.append(tracks[ti].id)
            trajs.append(modes)
        preds.append({"scenario_id": s.scenario_id, "object_ids": np.array(ids),
                      "trajectories": np.array(trajs, np.float32).reshape(len(ids), 6, 16, 2),
                      "scores": np.tile(np.float32([.4, .2, .15, .1, .1, .05]), (len(ids), 1))})
    return preds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=400)
    ap.add_argument("--shards", type=int, default=8)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cli", default=str(pathlib.Path(__file__).resolve().parents[2] / "target/release/redmotion"))
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"redmotion {redmotion.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        data = pathlib.Path(tmp) / "womd"
        synth.write(data, args.scenes, seed=1, shard_size=max(1, args.scenes // args.shards))
        size = sum(f.stat().st_size for f in data.glob("synthetic*"))
        print(f"data: {args.scenes} synthetic scenes in {args.shards} shards, {size / 1e6:.1f} MB")

        n = sum(1 for _ in womd.read(data))
        inspect_cmd = [args.cli, "inspect", str(data)]
        t_read, t_cli = timed_pair(lambda: sum(1 for _ in womd.read(data)),
                                   lambda: subprocess.run(inspect_cmd, check=True, capture_output=True),
                                   args.runs)
        t_arr, _ = timed(lambda: sum(len(s.to_arrays()["states"]) for s in womd.read(data)), args.runs)
        print(f"read     python womd.read            {n / t_read:9.1f} scenarios/s  ({t_read:.3f} s)")
        print(f"read     python read + to_arrays()   {n / t_arr:9.1f} scenarios/s  ({t_arr:.3f} s)")
        print(f"read     cli `redmotion inspect`     {n / t_cli:9.1f} scenarios/s  ({t_cli:.3f} s, "
              f"process start included)")

        scenes = list(womd.read(data))
        preds = cv_predictions(scenes)
        objects = sum(len(p["object_ids"]) for p in preds)
        sub = pathlib.Path(tmp) / "cv.binproto"
        submission.write_womd(sub, preds, account_name="bench", unique_method_name="cv",
                              authors=["bench"], affiliation="bench", num_model_parameters="0")
        eval_cmd = [args.cli, "evaluate", "--scenarios", str(data), "--submission", str(sub)]
        t_eval, t_cli_eval = timed_pair(lambda: metrics.evaluate(data, sub),
                                        lambda: subprocess.run(eval_cmd, check=True, capture_output=True),
                                        args.runs)
        print(f"evaluate python metrics.evaluate     {objects / t_eval:9.1f} objects/s    ({t_eval:.3f} s, "
              f"{objects} objects, validation included)")
        print(f"evaluate cli `redmotion evaluate`    {objects / t_cli_eval:9.1f} objects/s    ({t_cli_eval:.3f} s)")

        # The drop-in op on batches shaped like MTR's evaluation (B scenes x 8 objects x 6 modes).
        ev = metrics.Evaluator()
        t_batch, _ = timed(lambda: [ev.add(s, p["object_ids"], p["trajectories"], p["scores"])
                                    for s, p in zip(scenes, preds)], args.runs)
        print(f"evaluate python Evaluator.add        {objects / t_batch:9.1f} objects/s")
        rng = np.random.default_rng(0)
        b, m, a = 64, 8, 32
        op = dict(prediction_trajectory=rng.normal(size=(b, m, 6, 1, 16, 2)).astype(np.float32),
                  prediction_score=rng.random((b, m, 6), dtype=np.float32),
                  ground_truth_trajectory=rng.normal(size=(b, a, 91, 7)).astype(np.float32),
                  ground_truth_is_valid=np.ones((b, a, 91), bool),
                  prediction_ground_truth_indices=np.tile(np.arange(m)[None, :, None], (b, 1, 1)),
                  prediction_ground_truth_indices_mask=np.ones((b, m, 1), bool),
                  object_type=rng.integers(1, 4, size=(b, a)))
        t_op, _ = timed(lambda: metrics.motion_metrics(**op), args.runs)
        print(f"op       python motion_metrics       {b * m / t_op:9.1f} objects/s    (B={b}, M={m}, A={a})")
        cli_inspect, cli_eval = cli_peak_mib(inspect_cmd), cli_peak_mib(eval_cmd)

    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS: this Python process {me:.0f} MiB (all of the above); CLI inspect {cli_inspect:.0f} MiB, "
          f"CLI evaluate {cli_eval:.0f} MiB")


if __name__ == "__main__":
    main()
