# Fixed-point arithmetic for the fx32/fx16 firmware targets.
# hopfield-auv, fixedpoint package (imports numpy only).
"""Fixed-point arithmetic on int64 raw arrays: Q formats, exact quantization,
saturating/wrapping ops with overflow counters, and range analysis.

Values are stored as raw ``int64`` integers ``r`` meaning ``r * 2**-frac_bits`` in a
:class:`QFormat` (``"s16.12"`` == ``"Q3.12"``).  Step code builds *plans* once
(``Quantizer``, ``Requantizer``, ``Shifter``, ``Adder``, ``Multiplier``, ``Mac``,
``Negator``, ``Absoluter``), which validate formats at construction and then run
without allocating; the one-shot functions (``quantize``, ``add``, ``mul``, ``mac``,
...) cache plans and are convenient elsewhere.

Mode names (exact semantics; names used by other tools):

==============  =========================  ===================  =============
name here       behaviour                  MATLAB fimath        apytypes
==============  =========================  ===================  =============
``floor``       toward -inf (truncate)     ``Floor``            ``TRN``
``zero``        toward zero                ``Zero`` (``Fix``)   ``TRN_ZERO``
``nearest``     nearest, ties toward +inf  ``Nearest``          ``RND``
``round``       nearest, ties away from 0  ``Round``            ``RND_INF``
``convergent``  nearest, ties to even      ``Convergent``       ``RND_CONV``
``saturate``    clamp to [min, max]        OverflowAction       ``SAT``
                                           ``Saturate``
``wrap``        modulo 2**word_bits        OverflowAction       ``WRAP``
                                           ``Wrap``
==============  =========================  ===================  =============

apytypes' ``int_bits`` includes the sign bit, like :attr:`QFormat.int_bits`.
Every intermediate (aligned sums, products, MAC accumulators) is exact in int64;
rounding and overflow are applied once, at the result format. Formats whose exact
intermediates would not fit int64 (e.g. a 48 x 48-bit product) are rejected when
the plan is built, never inside a call.
"""
from .counters import OverflowCounters, new_counter
from .ops import (Absoluter, Adder, Mac, Multiplier, Negator, Requantizer, Shifter, absolute,
                  add, clear_plan_cache, mac, mul, negate, quantize, requantize, shift_left,
                  shift_right, sub)
from .qformat import INT64_MAX, INT64_MIN, Overflow, QFormat, Rounding, as_overflow, as_rounding
from .quantize import Quantizer, to_float
from .range_analysis import (AnalogScale, SignalRange, analog_scales, analyze_ranges,
                             propose_format, to_json_dict)

__all__ = [
    "QFormat", "Rounding", "Overflow", "as_rounding", "as_overflow", "INT64_MIN", "INT64_MAX",
    "Quantizer", "Requantizer", "Shifter", "Adder", "Multiplier", "Mac", "Negator", "Absoluter",
    "quantize", "to_float", "requantize", "shift_left", "shift_right", "add", "sub", "mul",
    "mac", "negate", "absolute", "clear_plan_cache", "OverflowCounters", "new_counter",
    "SignalRange", "AnalogScale", "propose_format", "analyze_ranges", "analog_scales", "to_json_dict",
]
