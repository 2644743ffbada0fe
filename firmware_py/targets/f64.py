"""Target ``f64``: the reference channel in float64 (the image's integrator, ``exact`` by default)."""
import numpy as np

from .float_channel import FAULT_INPUT, FAULT_OUTPUT, init_dtype, reset, step  # noqa: F401

TARGET = "f64"


def init(image):
    """Allocate a float64 channel for ``image`` (TargetImage or ChannelImage)."""
    return init_dtype(image, np.float64)
