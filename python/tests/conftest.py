"""Shared fixtures of the Python tests.

Tests that need ``../shared`` (the real scenarios and the reference fixtures) skip with a
printed notice when it is missing, and fail when ``CI=true``, as the Rust tests do. Everything
else runs on synthetic data the package generates itself.
"""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

import redmotion

REPO = pathlib.Path(__file__).resolve().parents[2]


def _ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def shared() -> pathlib.Path:
    root = pathlib.Path(os.environ.get("REDMOTION_SHARED", REPO.parent / "shared"))
    if not (root / "fixtures").is_dir():
        msg = f"{root} is missing (the shared fixtures); set REDMOTION_SHARED"
        if _ci():
            pytest.fail(msg + " -- CI=true, so this is a failure")
        print(f"notice: skipping, {msg}", file=sys.stderr)
        pytest.skip(msg)
    return root


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    """The `redmotion` binary of this checkout (built by `cargo test --workspace --release`)."""
    path = pathlib.Path(os.environ.get("REDMOTION_BIN", REPO / "target" / "release" / "redmotion"))
    if not path.exists():
        found = shutil.which("redmotion")
        if found is None:
            msg = f"{path} not built (run `cargo build --release -p redmotion`)"
            if _ci():
                pytest.fail(msg)
            pytest.skip(msg)
        path = pathlib.Path(found)
    return path


def run_cli(cli: pathlib.Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(cli), *map(str, args)], check=True, capture_output=True, text=True)


@pytest.fixture(scope="session")
def synth_womd(tmp_path_factory) -> pathlib.Path:
    """12 synthetic WOMD scenes in 3 shards of 4."""
    out = tmp_path_factory.mktemp("synth_womd")
    redmotion.synth.write(out, 12, seed=7, format="womd", shard_size=4)
    return out


@pytest.fixture(scope="session")
def synth_av2(tmp_path_factory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("synth_av2")
    redmotion.synth.write(out, 3, seed=3, format="av2")
    return out


def read_safetensors(path) -> dict:
    """A minimal safetensors reader for the tests (header JSON + raw little-endian data)."""
    import json

    import numpy as np

    raw = pathlib.Path(path).read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8 : 8 + n])
    body = raw[8 + n :]
    dtypes = {"F16": np.float16, "F32": np.float32, "F64": np.float64, "I32": np.int32,
              "I64": np.int64, "BOOL": np.bool_, "U8": np.uint8}
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        a, b = info["data_offsets"]
        out[name] = np.frombuffer(body[a:b], dtype=dtypes[info["dtype"]]).reshape(info["shape"])
    return out
