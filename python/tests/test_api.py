"""The package's surface: every public name documented, signatures visible to help() and IDEs."""

import inspect
import pathlib

import redmotion


MODULES = ["womd", "av2", "metrics", "submission", "features", "data", "synth"]


def test_every_public_function_has_a_docstring_and_signature():
    for name in MODULES:
        mod = getattr(redmotion, name)
        assert mod.__doc__, name
        for attr in mod.__all__:
            obj = getattr(mod, attr)
            assert obj.__doc__, f"{name}.{attr} has no docstring"
            if callable(obj) and not isinstance(obj, type):
                sig = inspect.signature(obj)  # from the native __text_signature__
                assert sig.parameters is not None


def test_op_signature_matches_the_official_op():
    sig = inspect.signature(redmotion.metrics.motion_metrics)
    assert list(sig.parameters) == [
        "prediction_trajectory", "prediction_score", "ground_truth_trajectory",
        "ground_truth_is_valid", "prediction_ground_truth_indices",
        "prediction_ground_truth_indices_mask", "object_type", "object_id", "scenario_id", "config",
    ]


def test_stubs_ship_with_the_package():
    pkg = pathlib.Path(redmotion.__file__).parent
    assert (pkg / "py.typed").exists()
    stub = (pkg / "_redmotion.pyi").read_text()
    for name in ("def read_womd", "def motion_metrics", "class Evaluator", "class Scenario",
                 "def write_womd_submission", "def variant_b"):
        assert name in stub, name
