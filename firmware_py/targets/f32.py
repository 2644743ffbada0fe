"""Target ``f32``: the reference channel code in single precision only (every array, scalar and operation).

Only float32 operations (an MCU with a single-precision FPU, a Cortex-M4F): the filters, the weight filter,
the Cholesky factorization and triangular solves of the implicit Hopfield step, the control law, saturation
and the reference-model output (:class:`firmware_py.dac.channel.SingleChannelState`), the same operations in
the same order as ``firmware_py/c/channel_f32.c`` (the ``c-f32`` target): the two give the same bits.

T and C of the weight filter (eq. 3-11) are accumulated as double-word float32 pairs: measured on the waypoint
mission, rounding the stored T and C to float32 every tick is what moves the vehicle (0.08 ft with the surge
channel alone), because the closed-loop regressor leaves T with eigenvalue ratios up to 2e11. The solve works
on A = I - h lam T, whose identity damps those weak directions: cond(A) is at most 2.7e4 (surge) over the
300 s mission, and the float32 solve's error (relative 4.4e-4 against a float64 solve of the same float32 data)
is of the order of what storing T's high word alone already gives (3.0e-4), so the solve needs no scaled or
refined form (``python benchmarks/bench_f32_solve.py``). Over that mission the vehicle stays within 0.016 ft of
f64 (0.017 ft when the solve and the scalars were double).
"""
import numpy as np

from .float_channel import FAULT_INPUT, FAULT_OUTPUT, init_dtype, reset, step  # noqa: F401

TARGET = "f32"


def init(image):
    """Allocate a float32 channel for ``image`` (TargetImage or ChannelImage)."""
    return init_dtype(image, np.float32, compensated_tc=True)
