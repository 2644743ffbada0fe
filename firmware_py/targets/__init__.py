"""Hardware targets of the DAC channel: one algorithm, several arithmetics.

Every target is a module with the interface of :mod:`firmware_py.dac`: ``init(target_image) -> state``,
``reset(state)``, ``step(state, y, v, adapt=True) -> u``, ``FAULT_INPUT``, ``FAULT_OUTPUT``; its state carries
``theta`` (float view), ``y_model``, ``track_err``, ``sat``, ``u``, ``u_raw``, ``faults``, ``input_rejects``,
``gp_bound_hits``, ``sat_freezes`` and ``overflow`` (:class:`fixedpoint.OverflowCounters` per signal).
Images come from :func:`firmware_py.design.target_image.build_target_image`.

``f64``       reference step code, float64 (:mod:`.f64`)
``f32``       reference step code, float32 state and constants (:mod:`.f32`)
``fxW``       integer state, W-bit words (8..32), per-element Q formats from range analysis (:mod:`.fixed`)
``analog``    continuous circuit: integrators, filters, AD534 multipliers, +-10 V rails (:mod:`.analog`)
``record``    f64 reference that logs every signal for range analysis (:mod:`.record`)
``c-f32``     the ``f32`` step code compiled from C (``firmware_py/c/``, gcc; :mod:`.c_channel`)
``c-fx32``    the ``fx32`` step code compiled from C, bit-exact integers (:mod:`.c_channel`)
============  ===========================================================================================
=======
The targets are the records of :data:`.registry.TARGETS` (``fxW`` accepts any W in 8..32); the table below is
generated from them at import, so it cannot drift from the registry.
"""
from __future__ import annotations

import importlib

from .registry import TARGETS, Target, get_target, target_names

__all__ = ["TARGETS", "Target", "get_target", "target_names", "channel_module"]


def _target_table() -> str:
    rows = [(f"``{t.name}``", f"{t.summary} (:mod:`.{t.channel_module}`)") for t in TARGETS.values()]
    w = max(len(a) for a, _ in rows)
    rule = "=" * w + "  " + "=" * max(len(b) for _, b in rows)
    return "\n".join([rule] + [f"{a:<{w}}  {b}" for a, b in rows] + [rule]) + "\n"


__doc__ = (__doc__ or "") + "\n" + _target_table()     # python -OO strips docstrings


def channel_module(target):
    """The channel step module of ``target`` (a name or a :class:`Target`), from ``Target.channel_module``.

    A native target's module (:mod:`.c_channel`) holds the compiled builds and gives each its module object.
    """
    t = get_target(target)
    mod = importlib.import_module(f"{__name__}.{t.channel_module}")
    return mod.channel_module(t.name) if t.native else mod
