"""Strict JSON output: every JSON the CLI prints or writes is valid JSON (RFC 8259), never a bare NaN.

Python's :mod:`json` writes ``NaN``/``Infinity`` by default, which strict readers (``jq``, browsers,
JavaScript's ``JSON.parse``) refuse. :func:`to_json_safe` turns every non-finite float into ``None``
(JSON ``null``) and numpy scalars and arrays into Python numbers and lists; :func:`dumps` and
:func:`dump` then serialise with ``allow_nan=False``, so a missed case is an error here, not a bad file.
"""
from __future__ import annotations

import json
import math

import numpy as np

__all__ = ["to_json_safe", "dumps", "dump"]


def to_json_safe(obj):
    """A copy of ``obj`` that :func:`json.dumps` accepts with ``allow_nan=False``.

    Parameters
    ----------
    obj : object
        dicts, lists, tuples, numbers (Python or numpy), numpy arrays, strings, bools, None.

    Returns
    -------
    object
        The same structure; non-finite floats are ``None``, numpy values are Python values, tuples and
        arrays are lists. Other objects pass unchanged (``json`` then decides).
    """
    if isinstance(obj, dict):
        return {k: to_json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def dumps(obj, **kw) -> str:
    """:func:`json.dumps` of :func:`to_json_safe` (``obj``), ``allow_nan=False``."""
    return json.dumps(to_json_safe(obj), allow_nan=False, **kw)


def dump(obj, fh, **kw) -> None:
    """:func:`json.dump` of :func:`to_json_safe` (``obj``) to ``fh``, ``allow_nan=False``."""
    json.dump(to_json_safe(obj), fh, allow_nan=False, **kw)
