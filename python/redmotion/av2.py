"""Argoverse 2 motion-forecasting scenarios (scenario parquet + log map JSON)."""

from ._redmotion import Scenario
from ._redmotion import list_av2_scenarios as list_scenarios
from ._redmotion import read_av2 as read
from ._redmotion import write_av2 as write

__all__ = ["read", "write", "list_scenarios", "Scenario"]
