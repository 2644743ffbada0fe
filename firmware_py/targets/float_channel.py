"""Float targets ``f64`` and ``f32``: the reference channel step code (:mod:`firmware_py.dac.channel`) in a dtype
(float32: single precision only, scalars included, :class:`~firmware_py.dac.channel.SingleChannelState`).

The state is the reference :class:`~firmware_py.dac.channel.ChannelState` (all arrays of the target dtype)
plus ``overflow``: an :class:`fixedpoint.OverflowCounters` over the channel's signals, always zero (IEEE
floats do not saturate; a non-finite value is caught by the channel's input/output checks and counted in
``input_rejects`` / ``output_rejects`` instead).
"""
from __future__ import annotations

import numpy as np

from fixedpoint import OverflowCounters

from ..dac import channel as _ch

__all__ = ["SIGNALS", "init_dtype", "reset", "step", "FAULT_INPUT", "FAULT_OUTPUT"]

FAULT_INPUT = _ch.FAULT_INPUT
FAULT_OUTPUT = _ch.FAULT_OUTPUT
#: signal names every target reports overflow counts for
SIGNALS = ("y", "v", "u", "w_y", "w_u", "xq_y", "xq_u", "m", "x", "T", "C", "gphi", "gx", "dtheta", "theta",
           "u_raw", "pv", "y_model", "M", "E", "L", "D", "b", "z", "yd")


def _channel_image(image):
    return getattr(image, "channel", image)


def init_dtype(image, dtype, compensated_tc: bool = False):
    """Allocate a float channel for a TargetImage (or a plain ChannelImage) in ``dtype``; ``compensated_tc``
    keeps T and C in double-word arithmetic (see :func:`firmware_py.dac.channel.init`)."""
    st = _ch.init(_channel_image(image), dtype=dtype, compensated_tc=compensated_tc)
    st.overflow = OverflowCounters(SIGNALS)
    st.target = "f64" if dtype == np.float64 else "f32"
    return st


def reset(state) -> None:
    """Reference reset; the (zero) overflow counters are cleared too."""
    _ch.reset(state)
    state.overflow.reset()


step = _ch.step
