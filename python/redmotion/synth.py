"""The synthetic world in WOMD and AV2 form, so that everything runs without a download."""

from ._redmotion import synth_generate as generate
from ._redmotion import synth_write as write

__all__ = ["generate", "write"]
