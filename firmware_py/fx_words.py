"""Fixed-point words of the integer-only firmware build (fx32): the arithmetic contract of its vehicle shell.

A value is an int32 *word* ``q`` with a fraction length ``f`` known statically (the value is ``q * 2**-f``).
These functions are the Python mirror of :file:`firmware_py/c/fw_fx.h`, operation for operation: int32 words,
int64 products and accumulators only (what a Cortex-M3's SMULL/SMLAL, 64-bit adds and shifts give), one
rounding rule, saturation instead of wrap-around:

- **rounding**: nearest, ties toward +inf (``(a >> s) + bit s-1 of a``), as the DAC channel's kernels;
- **saturation**: at ``[FX_MIN, FX_MAX] = [-(2**31 - 1), 2**31 - 1]`` (symmetric, so negation never overflows);
- **FX_NAN** ``= -2**31``: the one word no arithmetic produces; the boundary marks a non-finite input with it
  (the shell then rejects the frame as non-finite).

Only the boundary functions (:func:`fx_from_double`, :func:`fx_to_double`) know floats: they are the host side
(the in-process targets, the ctypes harness); the C build has no double anywhere. Python ints are exact, so each
function computes the C result exactly and asserts nothing at run time (step code: no exception).
"""
from __future__ import annotations

import math
import struct

__all__ = ["FX_NAN", "FX_MAX", "FX_MIN", "fx_sat", "fx_rshr", "fx_rescale", "fx_mul", "fx_div", "fx_isqrt64",
           "fx_from_double", "fx_to_double", "fx_to_f32_bits"]

FX_MAX = 2**31 - 1
FX_MIN = -(2**31 - 1)
FX_NAN = -(2**31)
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")


def fx_sat(v: int) -> int:
    """``v`` (an int64 value) saturated to the word range ``[FX_MIN, FX_MAX]``."""
    return FX_MAX if v > FX_MAX else (FX_MIN if v < FX_MIN else v)


def fx_rshr(a: int, s: int) -> int:
    """``a * 2**-s`` rounded to nearest, ties toward +inf, for an int64 ``a`` and ``s >= 0`` (s >= 64: 0)."""
    if s <= 0:
        return a
    if s >= 64:
        return 0
    return (a >> s) + ((a >> (s - 1)) & 1)


def fx_rescale(q: int, f_from: int, f_to: int) -> int:
    """Word ``q`` of fraction ``f_from`` as a word of fraction ``f_to``: rounded (fewer bits) or shifted left,
    saturated. FX_NAN stays FX_NAN."""
    if q == FX_NAN:
        return FX_NAN
    d = f_to - f_from
    if d >= 0:
        if q == 0:
            return 0
        if d >= 32:
            return FX_MAX if q > 0 else FX_MIN
        return fx_sat(q << d)           # |q| < 2**31, d <= 31: fits int64
    return fx_sat(fx_rshr(q, -d))


def fx_mul(a: int, b: int, s: int) -> int:
    """Word product: ``round(a * b * 2**-s)`` saturated (the int64 product is exact; ``s = fa + fb - f_out``)."""
    return fx_sat(fx_rshr(a * b, s))


def fx_div(num: int, den: int) -> int:
    """``num / den`` rounded to nearest, ties toward +inf, in int64: ``floor((2 num + den) / (2 den))`` with the
    signs made positive in the divisor. ``den == 0``: 0 (the caller checks first). The caller keeps
    ``|num| < 2**61`` and ``|den| < 2**61`` (no int64 overflow in ``2 num + den``)."""
    if den == 0:
        return 0
    if den < 0:
        num, den = -num, -den
    return (2 * num + den) // (2 * den)      # Python's // is floor; the C emulates floor on truncation


def fx_isqrt64(v: int) -> int:
    """``floor(sqrt(v))`` of a uint64 ``v`` (a value < 2**32)."""
    return math.isqrt(v) if v > 0 else 0


def fx_from_double(x: float, f: int) -> int:
    """The word nearest ``x * 2**f`` (ties toward +inf), saturated; FX_NAN for NaN and +-inf (host boundary)."""
    if not math.isfinite(x):
        return FX_NAN
    if abs(x) >= 2.0 ** (32 - f):         # beyond every word (and math.ldexp would raise OverflowError)
        return FX_MAX if x > 0 else FX_MIN
    v = math.ldexp(x, f)                  # exact (or an underflow to a value that rounds to 0)
    r = math.floor(v)
    if v - r >= 0.5:                      # v - floor(v) is exact
        r += 1
    return fx_sat(r)


def fx_to_double(q: int, f: int) -> float:
    """The value of word ``q`` of fraction ``f`` (exact); NaN for FX_NAN (host boundary)."""
    return math.nan if q == FX_NAN else math.ldexp(q, -f)


def fx_to_f32_bits(q: int, f: int) -> int:
    """IEEE-754 binary32 bits of ``q * 2**-f`` rounded to nearest even (``-62 <= f <= 62``: always a normal
    float or zero); 0x7FC00000 for FX_NAN. The wire's float telemetry of the fx32 build."""
    if q == FX_NAN:
        return 0x7FC00000
    return _U32.unpack(_F32.pack(math.ldexp(q, -f)))[0]    # the double is exact: one rounding, to nearest even
