"""Target ``f32``: the reference channel code with every state array and constant in float32.

Only float32 operations (an MCU with a single-precision FPU). T and C of the weight filter (eq. 3-11) are
accumulated as double-word float32 pairs: measured on the waypoint mission, rounding the stored T and C to
float32 every tick is what moves the vehicle (0.08 ft with the surge channel alone), because the closed-loop
regressor leaves T with eigenvalue ratios up to 1e7; the estimator, filters and control law stay plain float32.
"""
import numpy as np

from .float_channel import FAULT_INPUT, FAULT_OUTPUT, init_dtype, reset, step  # noqa: F401

TARGET = "f32"


def init(image):
    """Allocate a float32 channel for ``image`` (TargetImage or ChannelImage)."""
    return init_dtype(image, np.float32, compensated_tc=True)
