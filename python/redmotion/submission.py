"""Challenge submissions: WOMD ``.binproto`` / ``.tar.gz`` and AV2 parquet, and the validator."""

from ._redmotion import read_av2_submission_file as read_av2
from ._redmotion import read_womd_submission as read_womd
from ._redmotion import validate
from ._redmotion import write_av2_submission_file as write_av2
from ._redmotion import write_womd_submission as write_womd

__all__ = ["write_womd", "read_womd", "write_av2", "read_av2", "validate"]
