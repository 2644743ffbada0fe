"""Argument types shared by the CLI commands (argparse ``type=`` callables)."""
from __future__ import annotations

import math

__all__ = ["positive_float", "nonnegative_float"]


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse reports 'invalid positive number value')."""
    v = float(text)
    if not (math.isfinite(v) and v > 0):
        raise ValueError
    return v


positive_float.__name__ = "positive number"


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    v = float(text)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError
    return v


nonnegative_float.__name__ = "non-negative number"
