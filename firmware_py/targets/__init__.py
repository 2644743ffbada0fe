"""Hardware targets of the DAC channel: one algorithm, several arithmetics.

Every target is a module with the interface of :mod:`firmware_py.dac`: ``init(target_image) -> state``,
``reset(state)``, ``step(state, y, v, adapt=True) -> u``, ``FAULT_INPUT``, ``FAULT_OUTPUT``; its state carries
``theta`` (float view), ``y_model``, ``track_err``, ``sat``, ``u``, ``u_raw``, ``faults``, ``input_rejects``,
``gp_bound_hits``, ``sat_freezes`` and ``overflow`` (:class:`fixedpoint.OverflowCounters` per signal).
Images come from :func:`firmware_py.design.target_image.build_target_image`.

============  ===========================================================================================
``f64``       reference step code, float64 (:mod:`.f64`)
``f32``       reference step code, float32 state and constants (:mod:`.f32`)
``fxW``       integer state, W-bit words (8..32), per-element Q formats from range analysis (:mod:`.fixed`)
``analog``    continuous circuit: integrators, filters, AD534 multipliers, +-10 V rails (:mod:`.analog`)
``record``    f64 reference that logs every signal for range analysis (:mod:`.record`)
``c-f32``     the ``f32`` step code compiled from C (``firmware_py/c/``, gcc; :mod:`.c_channel`)
``c-fx32``    the ``fx32`` step code compiled from C, bit-exact integers (:mod:`.c_channel`)
============  ===========================================================================================
"""
from __future__ import annotations

import importlib

__all__ = ["TARGETS", "channel_module", "register_channel_module", "parse_target"]

#: the named targets (``fxW`` accepts any W in 8..32)
TARGETS = ("f64", "f32", "fx32", "fx16", "analog")
_EXTRA = {}
#: targets whose step code is C (compiled on first use, :mod:`.c_build`); not in TARGETS (they need gcc)
_NATIVE = ("c-f32", "c-fx32")


def parse_target(target: str):
    """('float', dtype) | ('fixed', word_bits) | ('analog', None) | ('record', None); ValueError if unknown."""
    from ..design.target_image import parse_target as _p
    return _p(target)


def register_channel_module(name: str, module) -> None:
    """Make ``channel_module(name)`` return ``module`` (an object with init/reset/step)."""
    _EXTRA[str(name)] = module


def channel_module(target: str):
    """The channel step module of ``target`` ('f64', 'f32', 'fx32', 'fx16', 'fxW', 'analog', 'record', 'c-f32', 'c-fx32')."""
    if target in _EXTRA:
        return _EXTRA[target]
    if target in _NATIVE:
        from .c_channel import channel_module as _native_module
        return _native_module(target)
    kind, _ = parse_target(target)
    name = {"float": target, "fixed": "fixed", "analog": "analog", "record": "record"}[kind]
    return importlib.import_module(f"{__name__}.{name}")
