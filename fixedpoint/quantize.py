# Float <-> raw conversion, exact for every double.
# hopfield-auv, fixedpoint package.
"""Quantization from float64 and conversion back.

Scaling by ``2**frac_bits`` uses ``np.ldexp``, which is exact for normal results;
rounding then works on the exactly scaled double, so ties are detected exactly
(``floor(y)`` and ``y - floor(y)`` are exact wherever a tie can occur).  Floor with
negative fraction lengths floors before scaling (``floor(floor(x) / 2**k)`` ==
``floor(x / 2**k)``) so tiny negative inputs never underflow to -0.  NaN becomes 0
and counts as an overflow; +-inf saturate (or become 0 under wrap, counted).
"""
from __future__ import annotations

import numpy as np

from .qformat import Overflow, QFormat, Rounding, as_overflow, as_rounding

__all__ = ["Quantizer", "to_float"]

_TWO32 = 4294967296.0
_BIG = 2.0 ** 120


def _largest_double_le(v: int) -> float:
    f = float(v)
    if int(f) > v:
        f = float(np.nextafter(f, -np.inf))
    return f


class Quantizer:
    """Plan: float64 array -> raw int64 in ``fmt`` (validated once, no allocation per call).

    Parameters
    ----------
    fmt : QFormat
        Target format.
    rounding : Rounding or str
        Rounding of ``x * 2**frac_bits`` to an integer (default ``"nearest"``, ties to +inf).
    overflow : Overflow or str
        ``"saturate"`` clamps to [min_raw, max_raw]; ``"wrap"`` reduces modulo 2**word_bits.
    shape : tuple of int
        Shape of the arrays passed to :meth:`__call__` (scratch is preallocated for it).

    Notes
    -----
    Exact for every finite double. Saturation happens after rounding, at the format
    bounds; NaN -> 0 and +-inf -> bound (wrap: 0), all counted as overflows.
    """

    def __init__(self, fmt: QFormat, rounding="nearest", overflow="saturate", shape=()):
        self.fmt = fmt
        self.rounding = as_rounding(rounding)
        self.overflow = as_overflow(overflow)
        self.shape = tuple(shape)
        self.f0 = np.zeros(self.shape, np.float64)
        self.f1 = np.zeros(self.shape, np.float64)
        self.i0 = np.zeros(self.shape, np.int64)
        self.i1 = np.zeros(self.shape, np.int64)
        self.b0 = np.zeros(self.shape, np.bool_)
        self.b1 = np.zeros(self.shape, np.bool_)
        self.lo, self.hi = fmt.min_raw, fmt.max_raw
        self.lo_f = float(self.lo)                    # -2**(w-1) and 0 are exact doubles
        self.hi_f = _largest_double_le(self.hi)
        self.hi_exact = int(self.hi_f) == self.hi
        self.x_big = float(np.ldexp(1.0, max(120 - fmt.frac_bits, -1000)))
        w = fmt.word_bits
        self.w_mask = (1 << w) - 1 if w < 64 else -1
        self.w_off = (1 << (w - 1)) if fmt.signed else 0
        # 0-d constants so per-call ufuncs skip Python-scalar conversion
        f64, i64 = (lambda v: np.array(v, np.float64)), (lambda v: np.array(v, np.int64))
        self.c_f = i64(fmt.frac_bits)
        self.c_xbig, self.c_mxbig = f64(self.x_big), f64(-self.x_big)
        self.c_big, self.c_mbig = f64(_BIG), f64(-_BIG)
        self.c_half, self.c_zero = f64(0.5), f64(0.0)
        self.c_hi_f, self.c_lo_f = f64(self.hi_f), f64(self.lo_f)
        self.c_hi = i64(self.hi)
        self.c_two32, self.c_32, self.c_m32 = f64(_TWO32), i64(32), i64(-32)
        self.c_32i = i64(32)
        self.c_w_off, self.c_w_mask = i64(self.w_off if w < 64 else 0), i64(self.w_mask)

    def _round(self, x, y):
        f, rm = self.fmt.frac_bits, self.rounding
        if rm is Rounding.FLOOR and f < 0:
            np.floor(x, out=y)
            np.ldexp(y, self.c_f, out=y)
            np.floor(y, out=y)
            return
        if f > 0:
            # bound |x| so ldexp cannot overflow (no warnings); the bound saturates anyway
            np.maximum(x, self.c_mxbig, out=y)
            np.minimum(y, self.c_xbig, out=y)
            np.ldexp(y, self.c_f, out=y)
        else:
            np.ldexp(x, self.c_f, out=y)
        if rm is Rounding.NEAREST or rm is Rounding.ROUND:
            # keep inf out of y - floor(y); any |y| >= 2**117 is an integer == 0 mod 2**64
            np.maximum(y, self.c_mbig, out=y)
            np.minimum(y, self.c_big, out=y)
        if rm is Rounding.FLOOR:
            np.floor(y, out=y)
        elif rm is Rounding.ZERO:
            np.trunc(y, out=y)
        elif rm is Rounding.CONVERGENT:
            np.rint(y, out=y)                         # IEEE round-half-even, exact
        elif rm is Rounding.NEAREST:
            fl = self.f1
            np.floor(y, out=fl)
            np.subtract(y, fl, out=y)                 # exact except y in (-0.5, 0), harmless
            np.greater_equal(y, self.c_half, out=self.b0)
            np.add(fl, self.b0, out=y)
        else:  # ROUND: work on |y| (remainder exact), restore sign from x
            fl = self.f1
            np.absolute(y, out=y)
            np.floor(y, out=fl)
            np.subtract(y, fl, out=y)
            np.greater_equal(y, self.c_half, out=self.b0)
            np.add(fl, self.b0, out=y)
            np.copysign(y, x, out=y)

    def __call__(self, x, out, counter=None):
        """Quantize ``x`` (float64, ``shape``) into ``out`` (int64); count overflows.

        Parameters
        ----------
        x : numpy.ndarray
            float64 input.
        out : numpy.ndarray
            int64 output buffer of the same shape (may not alias scratch).
        counter : numpy.ndarray, optional
            int64 counter; element 0 += number of saturated/wrapped/NaN elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        y, b0, b1 = self.f0, self.b0, self.b1
        self._round(x, y)
        np.isnan(y, out=b0)
        if counter is not None:
            counter[0] += np.count_nonzero(b0)
        np.copyto(y, self.c_zero, where=b0)
        np.greater(y, self.c_hi_f, out=b0)
        np.less(y, self.c_lo_f, out=b1)
        if counter is not None:
            counter[0] += np.count_nonzero(b0) + np.count_nonzero(b1)
        if self.overflow is Overflow.SATURATE:
            np.maximum(y, self.c_lo_f, out=y)
            np.minimum(y, self.c_hi_f, out=y)
            np.copyto(out, y, casting="unsafe")
            if not self.hi_exact:
                np.copyto(out, self.c_hi, where=b0)
            return out
        # wrap: y is an exact integer double; reduce it modulo 2**64 in two 32-bit halves
        np.isinf(y, out=b1)
        np.copyto(y, self.c_zero, where=b1)
        lo32 = self.f1
        np.fmod(y, self.c_two32, out=lo32)
        np.less(lo32, self.c_zero, out=b1)
        np.add(lo32, self.c_two32, out=lo32, where=b1)     # lo32 in [0, 2**32)
        np.subtract(y, lo32, out=y)                   # exact multiple of 2**32
        np.ldexp(y, self.c_m32, out=y)
        np.fmod(y, self.c_two32, out=y)                     # high half, |.| < 2**32
        i0, i1 = self.i0, self.i1
        np.copyto(i0, y, casting="unsafe")
        np.left_shift(i0, self.c_32i, out=i0)
        np.copyto(i1, lo32, casting="unsafe")
        np.add(i0, i1, out=i0)                        # == value mod 2**64 as int64
        w = self.fmt.word_bits
        if self.fmt.signed and w == 64:
            np.copyto(out, i0)
        elif self.fmt.signed:
            np.add(i0, self.c_w_off, out=out)
            np.bitwise_and(out, self.c_w_mask, out=out)
            np.subtract(out, self.c_w_off, out=out)
        else:
            np.bitwise_and(i0, self.c_w_mask, out=out)
        return out


def to_float(raw, fmt: QFormat, out=None):
    """Convert raw integers in ``fmt`` to float64: ``raw * 2**-frac_bits``.

    Parameters
    ----------
    raw : array_like of int
        Raw values (int64).
    fmt : QFormat
        Their format.
    out : numpy.ndarray, optional
        float64 buffer; no allocation when given.

    Returns
    -------
    numpy.ndarray
        Values. Exact when |raw| <= 2**53 (always for words <= 53 bits); wider raws
        round to nearest-even in the int->float step. Nothing saturates.
    """
    return np.ldexp(raw, -fmt.frac_bits, out=out)
