"""WOMD ``Scenario`` and v1.0 ``tf.Example`` TFRecords: streaming readers and writers.

``read(paths)`` yields ``Scenario`` objects (``scenario_id``, ``timestamps_seconds``,
``current_time_index``, ``sdc_track_index``, ``tracks``, ``map_features``,
``dynamic_map_states``, ``tracks_to_predict``, ``to_arrays()``); ``read_examples(paths)`` yields
``Example`` objects (raw feature arrays, ``to_scenario()``). Both TFRecord CRCs are checked.
"""

from ._redmotion import Example, Scenario
from ._redmotion import list_shards
from ._redmotion import read_examples
from ._redmotion import read_womd as read
from ._redmotion import write_examples
from ._redmotion import write_womd as write

__all__ = ["read", "read_examples", "write", "write_examples", "list_shards", "Scenario", "Example"]
