"""RedMotion model inputs as dicts of numpy arrays, under the reference fixtures' names."""

from ._redmotion import variant_a, variant_b

__all__ = ["variant_a", "variant_b"]
