"""Target ``f32``: the reference channel code with every state array and constant in float32."""
import numpy as np

from .float_channel import FAULT_INPUT, FAULT_OUTPUT, init_dtype, reset, step  # noqa: F401

TARGET = "f32"


def init(image):
    """Allocate a float32 channel for ``image`` (TargetImage or ChannelImage)."""
    return init_dtype(image, np.float32)
