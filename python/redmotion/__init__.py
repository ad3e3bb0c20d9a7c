"""redmotion: WOMD and Argoverse 2 without TensorFlow.

Readers and writers of WOMD ``Scenario`` and v1.0 ``tf.Example`` TFRecords and of AV2 scenario
folders, the official WOMD motion metrics (``metrics.motion_metrics`` is a drop-in for the
``py_metrics_ops.motion_metrics`` op, with soft mAP), challenge submissions and their validator,
and the RedMotion model inputs. Every number comes from the redmotion Rust crates, the same code
as the ``redmotion`` command line tool.

Modules: ``womd``, ``av2``, ``metrics``, ``submission``, ``features``, ``data``, ``synth``.
"""

from . import av2, data, features, metrics, submission, synth, womd
from ._redmotion import (
    MAP_FEATURE_TYPES,
    STATE_FIELDS,
    Example,
    InvalidSubmissionError,
    MapFeature,
    RedmotionError,
    Scenario,
    Track,
    __version__,
)

__all__ = [
    "womd",
    "av2",
    "metrics",
    "submission",
    "features",
    "data",
    "synth",
    "Scenario",
    "Track",
    "MapFeature",
    "Example",
    "RedmotionError",
    "InvalidSubmissionError",
    "STATE_FIELDS",
    "MAP_FEATURE_TYPES",
    "__version__",
]
