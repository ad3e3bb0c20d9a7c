"""The official motion metrics without TensorFlow.

``motion_metrics`` takes the arguments of ``waymo_open_dataset.metrics.ops.py_metrics_ops.
motion_metrics`` (numpy arrays instead of tensors) and returns its outputs plus soft mAP;
``breakdown_names`` is ``config_util_py.get_breakdown_names_from_motion_config``. ``evaluate``
scores a submission file (WOMD or AV2) as ``redmotion evaluate --json`` does; ``Evaluator``
accumulates inside a training loop and merges exactly across workers.
"""

from ._redmotion import Evaluator, breakdown_names, evaluate, motion_metrics, serialize_config

__all__ = ["motion_metrics", "breakdown_names", "evaluate", "Evaluator", "serialize_config"]
