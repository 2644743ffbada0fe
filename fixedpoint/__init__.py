# Fixed-point arithmetic for the fx32/fx16 firmware targets.
# hopfield-auv, fixedpoint package (imports numpy only).
"""Fixed-point arithmetic on int64 raw arrays: Q formats, exact quantization, the per-element
kernels of the fixed-point firmware targets, overflow counters and range analysis.

Values are stored as raw ``int64`` integers ``r`` meaning ``r * 2**-frac_bits`` in a
:class:`QFormat` (``"s16.12"`` == ``"Q3.12"``); the rounding and overflow mode names and
their MATLAB fimath / apytypes counterparts are tabled in :mod:`fixedpoint.qformat`.
Step code builds *plans* once (:class:`Quantizer`; :class:`fixedpoint.kernels.Terms`,
:class:`~fixedpoint.kernels.MatVec`, :class:`~fixedpoint.kernels.RoundSaturate`), which
fix formats, shifts and bounds at construction and then run without allocating.

Modules: :mod:`.qformat` (formats, mode names), :mod:`.quantize` (float -> raw, every
rounding mode, exact for every double), :mod:`.kernels` (exact int64 products, nearest
rounding, saturation; per-element fraction lengths), :mod:`.counters` (per-signal
overflow counts), :mod:`.range_analysis` (formats and analog scales from a reference run).
"""
from .counters import OverflowCounters, new_counter
from .qformat import INT64_MAX, INT64_MIN, Overflow, QFormat, Rounding, as_overflow, as_rounding
from .quantize import Quantizer, to_float
from .range_analysis import (AnalogScale, SignalRange, analog_scales, analyze_ranges,
                             propose_format, to_json_dict)

__all__ = [
    "QFormat", "Rounding", "Overflow", "as_rounding", "as_overflow", "INT64_MIN", "INT64_MAX",
    "Quantizer", "to_float", "OverflowCounters", "new_counter",
    "SignalRange", "AnalogScale", "propose_format", "analyze_ranges", "analog_scales", "to_json_dict",
]
