"""Deterministic sine and cosine of the firmware, the Python mirror of :file:`firmware_py/c/fw_math.c`.

The C shells of the MCU builds cannot call libm's sin/cos (newlib's are not glibc's, which are what Python's
:mod:`math` calls), so the firmware has its own: range reduction by the nearest multiple k of pi/2
(Cody-Waite, pi/2 in three parts), minimax polynomials on [-pi/4, pi/4], the quadrant k mod 4; only + - *
and exact operations (floor, fmod, comparisons), no fused multiply-add. This module computes the same
operations in the same order, so it gives the C's bits:

- :func:`sincos_f32` (the f32 build, single precision): every operation is a double operation rounded to
  float32 (:func:`f32`), which *is* the float32 operation for + - * / and sqrt (double has more than
  2 x 24 + 2 bits); cephes sinf/cosf polynomials; ``|x| > 1e5`` is first reduced with fmod by 2 pi (rounded
  to float32).

The fx32 build is integer only: its sine and cosine are :func:`firmware_py.guidance.fx.sincos_q` (C
``gfx_sincos``).

A non-finite argument gives NaN (never an exception). Errors against :func:`math.sin`/:func:`math.cos`,
measured in tests/test_fw_math.py: sincos_f32 <= 2 ulp of float32 (and <= 2^-24 absolute) against the float32-rounded exact value, for float32
arguments |x| <= 1e4. Leaf module: imports only the standard library (step code, allocation-free apart from
Python floats).
"""
from __future__ import annotations

import math
from array import array

__all__ = ["f32", "sincos_f32", "sin_f32", "cos_f32"]

_A = array("f", [0.0])       # one C float: storing a Python float rounds it to nearest (overflow: inf)


def f32(x: float) -> float:
    """``x`` rounded to the nearest float32 (as a Python float): the C cast ``(float)x``."""
    _A[0] = x
    return _A[0]


# single precision: pi/2 = P1 + P2 + P3 (P1 8 significant bits: k P1 exact for |k| < 2^16)
_F_P1, _F_P2, _F_P3 = f32(1.5703125), f32(4.837512969970703125e-4), f32(7.54978995489188216e-8)
_F_2_PI, _F_TWO_PI = f32(0.636619772), f32(6.28318548)
_F_S1, _F_S2, _F_S3 = f32(-1.6666654611e-1), f32(8.3321608736e-3), f32(-1.9515295891e-4)
_F_C1, _F_C2, _F_C3 = f32(4.166664568298827e-2), f32(-1.388731625493765e-3), f32(2.443315711809948e-5)
_F_MAX_RED = 1e5


def sincos_f32(x: float) -> tuple[float, float]:
    """(sin x, cos x) in float32 arithmetic, bit for bit ``fw_sincosf`` (``x`` a float32 value)."""
    if not abs(x) <= _F_MAX_RED:
        if x - x != 0.0:                  # inf or NaN
            return x - x, x - x
        x = math.fmod(x, _F_TWO_PI)      # exact (a float32 result)
    a = _A
    a[0] = x * _F_2_PI
    a[0] = a[0] + 0.5
    k = float(math.floor(a[0]))
    a[0] = x - k * _F_P1                 # k P1 exact; each line: one float32 operation (or two, both rounded)
    r = a[0]
    a[0] = k * _F_P2
    a[0] = r - a[0]
    r = a[0]
    a[0] = k * _F_P3
    a[0] = r - a[0]
    r = a[0]
    a[0] = r * r
    z = a[0]
    a[0] = _F_S3 * z
    a[0] = a[0] + _F_S2
    a[0] = a[0] * z
    a[0] = a[0] + _F_S1
    p = a[0]
    a[0] = z * r
    a[0] = a[0] * p
    a[0] = r + a[0]
    sp = a[0]
    a[0] = _F_C3 * z
    a[0] = a[0] + _F_C2
    a[0] = a[0] * z
    a[0] = a[0] + _F_C1
    a[0] = a[0] * z
    a[0] = a[0] * z
    p = a[0]
    a[0] = 0.5 * z
    a[0] = p - a[0]
    a[0] = a[0] + 1.0
    cp = a[0]
    q = int(k) & 3
    if q == 0:
        return sp, cp
    if q == 1:
        return cp, -sp
    if q == 2:
        return -sp, -cp
    return -cp, sp


def sin_f32(x: float) -> float:
    """sin x in float32 arithmetic (``fw_sinf``)."""
    return sincos_f32(x)[0]


def cos_f32(x: float) -> float:
    """cos x in float32 arithmetic (``fw_cosf``)."""
    return sincos_f32(x)[1]
