"""Type stubs of the native module (the Rust bindings). The public names are re-exported by
``redmotion.womd``, ``.av2``, ``.metrics``, ``.submission``, ``.features``, ``.synth``."""

import os
from typing import Any, Dict, Iterable, Iterator, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, "os.PathLike[str]"]
Paths = Union[PathLike, Sequence[PathLike]]
ConfigArg = Union[None, bytes, str, Any]
ArrayLike = npt.ArrayLike

STATE_FIELDS: List[str]
"""The per-step state fields of ``Track.states`` and ``to_arrays()["states"]``."""
MAP_FEATURE_TYPES: List[str]
"""Names of the codes in ``to_arrays()["map_feature_type"]``."""

class RedmotionError(ValueError):
    """Bad input: the message names the file, record, scenario, object or field."""

class InvalidSubmissionError(RedmotionError):
    """A submission with errors in its predictions."""
    problems: List[str]

class Track:
    """One track of a scenario."""
    @property
    def id(self) -> int: ...
    @property
    def object_type(self) -> int:
        """0 unset, 1 vehicle, 2 pedestrian, 3 cyclist, 4 other."""
    @property
    def object_type_name(self) -> str: ...
    @property
    def states(self) -> npt.NDArray[np.float64]:
        """[steps, 9], fields of STATE_FIELDS."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]: ...
    @property
    def center_x(self) -> npt.NDArray[np.float64]: ...
    @property
    def center_y(self) -> npt.NDArray[np.float64]: ...
    @property
    def center_z(self) -> npt.NDArray[np.float64]: ...
    @property
    def length(self) -> npt.NDArray[np.float64]: ...
    @property
    def width(self) -> npt.NDArray[np.float64]: ...
    @property
    def height(self) -> npt.NDArray[np.float64]: ...
    @property
    def heading(self) -> npt.NDArray[np.float64]: ...
    @property
    def velocity_x(self) -> npt.NDArray[np.float64]: ...
    @property
    def velocity_y(self) -> npt.NDArray[np.float64]: ...
    @property
    def av2(self) -> Optional[Dict[str, Any]]:
        """AV2 track facts (track_id, object_type, category) or None."""

class MapFeature:
    """One static map feature."""
    @property
    def id(self) -> int: ...
    @property
    def type(self) -> str:
        """One of MAP_FEATURE_TYPES."""
    @property
    def polyline(self) -> npt.NDArray[np.float64]:
        """[points, 3]."""
    @property
    def attributes(self) -> Dict[str, Any]:
        """Every field of the feature, keyed by its variant name."""

class Scenario:
    """One scenario (WOMD Scenario, tf.Example, AV2 or synthetic scene)."""
    @property
    def scenario_id(self) -> str: ...
    @property
    def source(self) -> str:
        """"womd_scenario", "womd_tf_example", "av2" or "synthetic"."""
    @property
    def timestamps_seconds(self) -> npt.NDArray[np.float64]: ...
    @property
    def current_time_index(self) -> int: ...
    @property
    def sdc_track_index(self) -> Optional[int]: ...
    @property
    def objects_of_interest(self) -> List[int]: ...
    @property
    def tracks_to_predict(self) -> npt.NDArray[np.int64]:
        """Indices into ``tracks``."""
    @property
    def tracks_to_predict_difficulty(self) -> npt.NDArray[np.int64]: ...
    @property
    def tracks(self) -> List[Track]: ...
    @property
    def map_features(self) -> List[MapFeature]: ...
    @property
    def dynamic_map_states(self) -> List[List[Dict[str, Any]]]:
        """Per step: dicts with ``lane``, ``state``, ``stop_point``."""
    @property
    def av2(self) -> Optional[Dict[str, Any]]: ...
    def to_arrays(self, dtype: str = "float32") -> Dict[str, Any]:
        """Dense tensors: object_id [A], object_type [A], states [A, T, 9], valid [A, T],
        timestamps_seconds [T], current_time_index, sdc_track_index, tracks_to_predict [P],
        tracks_to_predict_difficulty [P], objects_of_interest [O], map_feature_id [F],
        map_feature_type [F], map_polyline_offsets [F + 1], map_points [N, 3],
        traffic_light_lane_id / _state / _valid [T, L], traffic_light_stop_point [T, L, 3]."""
    def to_bytes(self) -> bytes:
        """The serialized WOMD Scenario proto."""
    @staticmethod
    def from_bytes(data: bytes) -> "Scenario": ...

class Example:
    """One WOMD v1.0 tf.Example scene."""
    def __init__(self, features: Dict[str, Any]) -> None: ...
    @property
    def scenario_id(self) -> str: ...
    @property
    def features(self) -> Dict[str, Union[npt.NDArray[Any], List[bytes]]]: ...
    def to_scenario(self) -> Scenario: ...
    def to_bytes(self) -> bytes: ...

class ScenarioIterator(Iterator[Scenario]):
    def __iter__(self) -> "ScenarioIterator": ...
    def __next__(self) -> Scenario: ...
    @property
    def skipped(self) -> int: ...
    @property
    def files(self) -> List["os.PathLike[str]"]: ...

class ExampleIterator(Iterator[Example]):
    def __iter__(self) -> "ExampleIterator": ...
    def __next__(self) -> Example: ...
    @property
    def skipped(self) -> int: ...
    @property
    def files(self) -> List["os.PathLike[str]"]: ...

def read_womd(paths: Paths, skip_corrupt: bool = False, shard_index: int = 0,
              num_shards: int = 1, threads: Optional[int] = None) -> ScenarioIterator:
    """Streams the Scenario records of WOMD TFRecord files (files, directories, globs).

    ``shard_index``/``num_shards`` read one part, split exactly as the CLI's ``--shard I/N``:
    contiguous blocks of files, or every n-th record of every file when there are fewer files
    than parts."""
def read_examples(paths: Paths, skip_corrupt: bool = False, shard_index: int = 0,
                  num_shards: int = 1, threads: Optional[int] = None) -> ExampleIterator:
    """Streams the tf.Example records of WOMD v1.0 TFRecord files."""
def read_av2(paths: Paths, shard_index: int = 0, num_shards: int = 1,
             threads: Optional[int] = None) -> ScenarioIterator:
    """Streams AV2 scenarios (scenario folders, parquet files, or folders above them); the
    folders are split into contiguous parts as the CLI's ``--shard I/N`` splits them."""
def list_shards(paths: Paths) -> List["os.PathLike[str]"]: ...
def list_av2_scenarios(paths: Paths) -> List["os.PathLike[str]"]: ...
def write_womd(path: PathLike, scenarios: Iterable[Scenario]) -> int: ...
def write_examples(path: PathLike, examples: Iterable[Example]) -> int: ...
def write_av2(out_dir: PathLike, scenario: Scenario) -> "os.PathLike[str]": ...

class MotionMetrics(NamedTuple):
    """The op's five outputs plus soft mAP, float32 [breakdowns]; -1 without objects."""
    min_ade: npt.NDArray[np.float32]
    min_fde: npt.NDArray[np.float32]
    miss_rate: npt.NDArray[np.float32]
    overlap_rate: npt.NDArray[np.float32]
    mean_average_precision: npt.NDArray[np.float32]
    soft_mean_average_precision: npt.NDArray[np.float32]

def motion_metrics(prediction_trajectory: ArrayLike, prediction_score: ArrayLike,
                   ground_truth_trajectory: ArrayLike, ground_truth_is_valid: ArrayLike,
                   prediction_ground_truth_indices: ArrayLike,
                   prediction_ground_truth_indices_mask: ArrayLike, object_type: ArrayLike,
                   object_id: Optional[ArrayLike] = None, scenario_id: Optional[ArrayLike] = None,
                   config: ConfigArg = None) -> MotionMetrics:
    """Drop-in for py_metrics_ops.motion_metrics (numpy in, numpy out, no TensorFlow)."""
def breakdown_names(config: ConfigArg = None) -> List[str]:
    """config_util_py.get_breakdown_names_from_motion_config."""
def serialize_config(config: ConfigArg = None) -> bytes: ...
def evaluate(scenarios: Paths, submission: PathLike, format: Optional[str] = None,
             config: ConfigArg = None, allow_invalid: bool = False) -> Dict[str, Any]:
    """The dict of `redmotion evaluate --json` (WOMD or AV2)."""

class Evaluator:
    """Mergeable, picklable WOMD metrics for training loops and data-parallel workers."""
    def __init__(self, config: ConfigArg = None) -> None: ...
    def add(self, scenario: Scenario, object_ids: ArrayLike, trajectories: ArrayLike,
            scores: ArrayLike) -> None: ...
    def add_batch(self, prediction_trajectory: ArrayLike, prediction_score: ArrayLike,
                  ground_truth_trajectory: ArrayLike, ground_truth_is_valid: ArrayLike,
                  prediction_ground_truth_indices: ArrayLike,
                  prediction_ground_truth_indices_mask: ArrayLike, object_type: ArrayLike,
                  object_id: Optional[ArrayLike] = None,
                  scenario_id: Optional[ArrayLike] = None) -> None: ...
    def merge(self, other: "Evaluator") -> None: ...
    def result(self) -> Dict[str, Any]: ...
    def op_result(self) -> MotionMetrics: ...
    @property
    def scenarios(self) -> int: ...
    def reset(self) -> None: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(data: bytes) -> "Evaluator": ...

def write_womd_submission(path: PathLike, predictions: Iterable[Dict[str, Any]], *,
                          account_name: str = "", unique_method_name: str = "",
                          authors: Sequence[str] = (), affiliation: str = "",
                          description: str = "", method_link: str = "",
                          uses_lidar_data: bool = False, uses_camera_data: bool = False,
                          uses_public_model_pretraining: bool = False,
                          public_model_names: Sequence[str] = (),
                          num_model_parameters: str = "",
                          submission_type: str = "motion_prediction", shards: int = 1) -> int: ...
def read_womd_submission(path: PathLike) -> Tuple[Dict[str, Any], List[Dict[str, Any]]]: ...
def write_av2_submission_file(path: PathLike, predictions: Iterable[Dict[str, Any]]) -> int: ...
def read_av2_submission_file(path: PathLike) -> List[Dict[str, Any]]: ...
def validate(scenarios: Paths, submission: PathLike, config: ConfigArg = None) -> Dict[str, Any]: ...

def variant_a(scenario: Scenario, augment_seed: Optional[int] = None) -> Dict[int, Dict[str, npt.NDArray[Any]]]: ...
def variant_b(scenario: Scenario) -> Dict[str, Dict[str, npt.NDArray[Any]]]: ...

def synth_generate(count: int, seed: int = 0, format: str = "womd", start: int = 0) -> List[Scenario]: ...
def synth_write(out_dir: PathLike, count: int, seed: int = 0, format: str = "womd",
                shard_size: int = 100) -> List["os.PathLike[str]"]: ...
