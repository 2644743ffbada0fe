"""Target ``f32``: the reference channel code with every state array and constant in float32.

Only float32 operations (an MCU with a single-precision FPU). T and C of the weight filter (eq. 3-11) are
accumulated as double-word float32 pairs: measured on the waypoint mission, rounding the stored T and C to
float32 every tick is what moves the vehicle (0.08 ft with the surge channel alone), because the closed-loop
regressor leaves T with eigenvalue ratios up to 1e7; the estimator, filters and control law stay plain float32.

The outputs the vehicle shell shares with the channel (``u``, ``u_raw``, ``y_model``, ``track_err`` and the
returned control) are float32 values, as the C channel's float members and ``float cf32_step(...)``.
"""
import numpy as np

from ..fw_math import f32
from .float_channel import FAULT_INPUT, FAULT_OUTPUT, init_dtype  # noqa: F401
from .float_channel import reset as _reset
from .float_channel import step as _step

TARGET = "f32"


def init(image):
    """Allocate a float32 channel for ``image`` (TargetImage or ChannelImage)."""
    st = init_dtype(image, np.float32, compensated_tc=True)
    _round_outputs(st)
    return st


def _round_outputs(state) -> None:
    state.u = f32(state.u)
    state.u_raw = f32(state.u_raw)
    state.y_model = f32(state.y_model)
    state.track_err = f32(state.track_err)


def reset(state) -> None:
    """Reference reset; the (zero) overflow counters are cleared too; the shared outputs in float32."""
    _reset(state)
    _round_outputs(state)


def step(state, y: float, v: float, adapt: bool = True) -> float:
    """One step of the float32 channel (:func:`firmware_py.dac.channel.step`) on y, v rounded to float32 (the C
    channel's float arguments); returns u as a float32 value."""
    _step(state, f32(y), f32(v), adapt)
    _round_outputs(state)
    return state.u
