# Integer-domain fixed-point ops on int64 raw arrays (plans + one-shot functions).
# hopfield-auv, fixedpoint package.
"""Vectorized fixed-point arithmetic on raw ``int64`` arrays.

Two layers:

* **Plans** (``Requantizer``, ``Shifter``, ``Adder``, ``Multiplier``, ``Mac``,
  ``Negator``, ``Absoluter``): built once from formats, modes and array shapes.
  All validation happens in the constructor (formats, exact intermediate ranges
  fitting int64, shift limits); ``plan(a, b, out, counter)`` then only runs numpy
  ufuncs into ``out`` and preallocated scratch, so it allocates nothing.  This is
  what step code holds in its state.
* **Functions** (``requantize``, ``add``, ``sub``, ``mul``, ``mac``, ``shift_left``,
  ``shift_right``, ``negate``, ``absolute``): look up (or build once and cache) the
  matching plan and call it; with ``out=`` they allocate nothing after the first call.

Every intermediate is exact: a product of formats a and b is held exactly
(frac = fa + fb) and rounding/overflow are applied once, when converting to the
result format, like MATLAB's FullPrecision product mode followed by a cast, and
like apytypes' exact arithmetic followed by ``.cast``.  If an exact intermediate
cannot fit int64 (e.g. 48-bit x 48-bit products), the plan raises ``ValueError``
at construction; nothing is checked inside the call.
"""
from __future__ import annotations

import math

import numpy as np

from ._core import MAX_LEFT_SHIFT, _Requant, check_int64_range
from .qformat import INT64_MAX, Overflow, QFormat, Rounding, as_overflow, as_rounding
from .quantize import Quantizer

__all__ = ["Requantizer", "Shifter", "Adder", "Multiplier", "Mac", "Negator", "Absoluter",
           "quantize", "requantize", "shift_left", "shift_right", "add", "sub", "mul",
           "mac", "negate", "absolute", "clear_plan_cache"]


def _signed_bits(lo: int, hi: int) -> int:
    """Width of the smallest signed integer holding [lo, hi]."""
    return 1 + max(hi.bit_length() if hi > 0 else 0, (-lo - 1).bit_length() if lo < 0 else 0)


def _corner_products(a: QFormat, b: QFormat):
    c = [x * y for x in (a.min_raw, a.max_raw) for y in (b.min_raw, b.max_raw)]
    return min(c), max(c)


class Requantizer:
    """Plan: convert raw values from ``in_fmt`` to ``out_fmt`` (format cast).

    Parameters
    ----------
    in_fmt, out_fmt : QFormat
        Source and result formats; fraction lengths may differ by at most 62 bits.
    rounding : Rounding or str
        Applied when out frac < in frac (bits dropped); default ``"nearest"``.
    overflow : Overflow or str
        Saturate to or wrap into ``out_fmt``'s range; default ``"saturate"``.
    shape : tuple of int
        Array shape of calls.

    Notes
    -----
    Rounding on the exact input, then one saturation/wrap at ``out_fmt``. Left
    shifts (more frac bits) are range-checked before shifting, so they saturate
    exactly even where the shifted value would not fit int64.
    """

    def __init__(self, in_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
                 overflow="saturate", shape=()):
        self.in_fmt, self.out_fmt = in_fmt, out_fmt
        self.core = _Requant(in_fmt.min_raw, in_fmt.max_raw, in_fmt.frac_bits - out_fmt.frac_bits,
                             out_fmt, as_rounding(rounding), as_overflow(overflow), shape)

    def __call__(self, x, out, counter=None):
        """Write ``x`` (in_fmt) re-quantized to ``out_fmt`` into ``out``; return ``out``.

        Parameters
        ----------
        x : numpy.ndarray
            int64 raw input (may be ``out``).
        out : numpy.ndarray
            int64 output buffer.
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        self.core.run(x, out, counter)
        return out


class Shifter:
    """Plan: arithmetic shift by ``shift`` bits (left if > 0, right if < 0) with rounding.

    Parameters
    ----------
    fmt : QFormat
        Input format.
    shift : int
        Multiply by 2**shift; |shift| <= 62.
    rounding : Rounding or str
        Rounding of dropped bits for right shifts (``"floor"`` is C's ``>>``).
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt`` (left shifts can overflow).
    shape : tuple of int
        Array shape of calls.
    out_fmt : QFormat, optional
        Result format; defaults to ``fmt``.

    Notes
    -----
    Result raw = round(raw * 2**shift) re-expressed in ``out_fmt``, saturated/wrapped once.
    """

    def __init__(self, fmt: QFormat, shift: int, rounding="nearest", overflow="saturate",
                 shape=(), out_fmt: "QFormat | None" = None):
        out_fmt = fmt if out_fmt is None else out_fmt
        self.in_fmt, self.out_fmt, self.shift = fmt, out_fmt, int(shift)
        d = fmt.frac_bits - out_fmt.frac_bits - self.shift
        self.core = _Requant(fmt.min_raw, fmt.max_raw, d, out_fmt,
                             as_rounding(rounding), as_overflow(overflow), shape)

    def __call__(self, x, out, counter=None):
        """Write the shifted ``x`` into ``out``; return ``out``.

        Parameters
        ----------
        x : numpy.ndarray
            int64 raw input.
        out : numpy.ndarray
            int64 output buffer (may be ``x``).
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        self.core.run(x, out, counter)
        return out


class Adder:
    """Plan: ``a + b`` (or ``a - b``) of two formats, re-quantized to ``out_fmt``.

    Parameters
    ----------
    a_fmt, b_fmt : QFormat
        Operand formats; operands are aligned to the larger fraction length (exact).
    out_fmt : QFormat
        Result format.
    rounding : Rounding or str
        Used only when ``out_fmt`` has fewer fraction bits than the aligned sum.
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt``.
    shape : tuple of int
        Array shape of calls.
    subtract : bool
        Compute ``a - b``.

    Notes
    -----
    The exact sum needs max(int bits) + 1 + max(frac bits) bits; construction raises
    ``ValueError`` if that exceeds int64. Saturation/wrap happens once, at ``out_fmt``.
    """

    def __init__(self, a_fmt: QFormat, b_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
                 overflow="saturate", shape=(), subtract: bool = False):
        self.a_fmt, self.b_fmt, self.out_fmt, self.subtract = a_fmt, b_fmt, out_fmt, subtract
        f = max(a_fmt.frac_bits, b_fmt.frac_bits)
        self.sa, self.sb = f - a_fmt.frac_bits, f - b_fmt.frac_bits
        if max(self.sa, self.sb) > MAX_LEFT_SHIFT:
            raise ValueError("operand fraction lengths differ by more than 62 bits")
        alo, ahi = a_fmt.min_raw << self.sa, a_fmt.max_raw << self.sa
        blo, bhi = b_fmt.min_raw << self.sb, b_fmt.max_raw << self.sb
        check_int64_range(alo, ahi, "aligned operand a")
        check_int64_range(blo, bhi, "aligned operand b")
        lo, hi = (alo - bhi, ahi - blo) if subtract else (alo + blo, ahi + bhi)
        check_int64_range(lo, hi, "exact sum")
        self.s = np.zeros(tuple(shape), np.int64)
        self.s2 = np.zeros(tuple(shape), np.int64)
        self.core = _Requant(lo, hi, f - out_fmt.frac_bits, out_fmt,
                             as_rounding(rounding), as_overflow(overflow), shape)
        self._op = np.subtract if subtract else np.add
        self.c_sa, self.c_sb = np.array(self.sa, np.int64), np.array(self.sb, np.int64)

    def __call__(self, a, b, out, counter=None):
        """Write ``a +/- b`` in ``out_fmt`` into ``out``; return ``out``.

        Parameters
        ----------
        a, b : numpy.ndarray
            int64 raw operands (broadcastable to ``shape``).
        out : numpy.ndarray
            int64 output buffer (may alias an operand).
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        s = self.s
        if self.sa == 0 and self.sb == 0:
            self._op(a, b, out=s)
        elif self.sb == 0:
            np.left_shift(a, self.c_sa, out=s)
            self._op(s, b, out=s)
        elif self.sa == 0:
            np.left_shift(b, self.c_sb, out=self.s2)
            self._op(a, self.s2, out=s)
        else:
            np.left_shift(a, self.c_sa, out=s)
            np.left_shift(b, self.c_sb, out=self.s2)
            self._op(s, self.s2, out=s)
        self.core.run(s, out, counter)
        return out


class Multiplier:
    """Plan: elementwise ``a * b`` re-quantized to ``out_fmt``.

    Parameters
    ----------
    a_fmt, b_fmt : QFormat
        Operand formats; the exact product has frac = fa + fb and must fit int64
        (e.g. 32 x 32 bits fits, 48 x 48 does not and raises ``ValueError`` here).
    out_fmt : QFormat
        Result format.
    rounding : Rounding or str
        Rounding of the dropped product bits (``"floor"`` = CMSIS ``arm_mult_q15``).
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt`` (q15 x q15 -> q15 saturates only (-1)*(-1)).
    shape : tuple of int
        Array shape of calls.

    Notes
    -----
    Exact product, one rounding, one saturation/wrap at ``out_fmt``.
    """

    def __init__(self, a_fmt: QFormat, b_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
                 overflow="saturate", shape=()):
        self.a_fmt, self.b_fmt, self.out_fmt = a_fmt, b_fmt, out_fmt
        lo, hi = _corner_products(a_fmt, b_fmt)
        check_int64_range(lo, hi, f"product {a_fmt} x {b_fmt}")
        self.p = np.zeros(tuple(shape), np.int64)
        self.core = _Requant(lo, hi, a_fmt.frac_bits + b_fmt.frac_bits - out_fmt.frac_bits,
                             out_fmt, as_rounding(rounding), as_overflow(overflow), shape)

    def __call__(self, a, b, out, counter=None):
        """Write ``a * b`` in ``out_fmt`` into ``out``; return ``out``.

        Parameters
        ----------
        a, b : numpy.ndarray
            int64 raw operands (broadcastable to ``shape``).
        out : numpy.ndarray
            int64 output buffer (may alias an operand).
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        np.multiply(a, b, out=self.p)
        self.core.run(self.p, out, counter)
        return out


class Mac:
    """Plan: multiply-accumulate ``A @ x (+ bias)`` with an explicit accumulator.

    Parameters
    ----------
    a_fmt, x_fmt : QFormat
        Formats of the matrix/vector ``A`` and of ``x``.
    out_fmt : QFormat
        Result format.
    a_shape, x_shape : tuple of int
        ``(n,)`` and ``(n,)`` for a dot product, ``(m, n)`` and ``(n,)`` for matrix-vector
        (any shapes ``np.matmul`` accepts).
    guard_bits : int, optional
        Accumulator guard bits above the exact product width; default: the fewest
        that hold n worst-case products plus the bias exactly (<= ceil(log2(n)),
        +1 with a bias).
    rounding : Rounding or str
        Rounding when the accumulator (frac = fa + fx) is narrowed to ``out_fmt``.
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt``.
    bias_fmt : QFormat, optional
        Format of an optional ``bias`` added into the accumulator (needs
        frac <= fa + fx); it widens the accumulator range accordingly.
    acc_wrap : bool
        If the guard bits cannot hold n worst-case products, construction raises
        ``ValueError`` unless ``acc_wrap=True``, in which case the accumulator wraps
        modulo 2**acc_bits like a hardware accumulator (those wraps are not counted).

    Notes
    -----
    Accumulator: signed, ``acc_bits = product_bits + guard_bits`` (8..64), frac = fa + fx,
    where product_bits is the signed width of the exact product range; e.g. q15 x q15
    -> s32.30 products, 1000 terms -> 9 guard bits -> s41.30 accumulator. Products and
    sums are exact (no rounding inside); the only rounding and saturation happen once,
    accumulator -> ``out_fmt``. Attribute ``acc_fmt`` holds the accumulator QFormat.
    """

    def __init__(self, a_fmt: QFormat, x_fmt: QFormat, out_fmt: QFormat, a_shape, x_shape,
                 guard_bits: "int | None" = None, rounding="nearest", overflow="saturate",
                 bias_fmt: "QFormat | None" = None, acc_wrap: bool = False):
        a_shape, x_shape = tuple(a_shape), tuple(x_shape)
        n = a_shape[-1]
        if len(x_shape) == 1:
            if x_shape[0] != n:
                raise ValueError(f"inner dimensions differ: {a_shape} @ {x_shape}")
        elif x_shape[-2] != n:
            raise ValueError(f"inner dimensions differ: {a_shape} @ {x_shape}")
        out_shape = np.matmul(np.zeros(a_shape, np.int8), np.zeros(x_shape, np.int8)).shape
        self.a_fmt, self.x_fmt, self.out_fmt, self.n_terms = a_fmt, x_fmt, out_fmt, n
        self.out_shape = out_shape
        plo, phi = _corner_products(a_fmt, x_fmt)
        check_int64_range(plo, phi, f"product {a_fmt} x {x_fmt}")
        prod_bits = _signed_bits(plo, phi)
        f_acc = a_fmt.frac_bits + x_fmt.frac_bits
        lo, hi = n * plo, n * phi
        self.bias_shift = None
        if bias_fmt is not None:
            self.bias_shift = f_acc - bias_fmt.frac_bits
            if not 0 <= self.bias_shift <= MAX_LEFT_SHIFT:
                raise ValueError(f"bias frac {bias_fmt.frac_bits} must be <= accumulator frac {f_acc}")
            lo += bias_fmt.min_raw << self.bias_shift
            hi += bias_fmt.max_raw << self.bias_shift
        if guard_bits is None:
            guard_bits = max(0, _signed_bits(lo, hi) - prod_bits)
        self.guard_bits = int(guard_bits)
        acc_bits = max(8, prod_bits + self.guard_bits)
        if acc_bits > 64:
            raise ValueError(f"accumulator of {acc_bits} bits (product {prod_bits} + guard "
                             f"{self.guard_bits}) exceeds 64 bits; use narrower formats or fewer terms")
        self.acc_fmt = QFormat(True, acc_bits, f_acc)
        self.acc_wrap = False
        if lo < self.acc_fmt.min_raw or hi > self.acc_fmt.max_raw:
            if not acc_wrap:
                raise ValueError(f"accumulator {self.acc_fmt} cannot hold the worst case "
                                 f"[{lo}, {hi}] of {n} terms; add guard bits or pass acc_wrap=True")
            self.acc_wrap = True
            lo, hi = self.acc_fmt.min_raw, self.acc_fmt.max_raw
        self.acc = np.zeros(out_shape, np.int64)
        self.tmp = np.zeros(out_shape, np.int64)
        w = acc_bits
        self._w_off, self._w_mask = (1 << (w - 1)), ((1 << w) - 1 if w < 64 else -1)
        self.c_w_off = np.array(self._w_off if w < 64 else 0, np.int64)   # s64 acc: no wrap step
        self.c_w_mask = np.array(self._w_mask, np.int64)
        self.c_bias_shift = np.array(self.bias_shift or 0, np.int64)
        self.core = _Requant(lo, hi, f_acc - out_fmt.frac_bits, out_fmt,
                             as_rounding(rounding), as_overflow(overflow), out_shape)

    def __call__(self, a, x, out, counter=None, bias=None):
        """Write ``A @ x (+ bias)`` in ``out_fmt`` into ``out``; return ``out``.

        Parameters
        ----------
        a, x : numpy.ndarray
            int64 raw operands of the planned shapes (C-contiguous is fastest).
        out : numpy.ndarray
            int64 output buffer of ``out_shape``.
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped output elements.
        bias : numpy.ndarray, optional
            int64 raw values in ``bias_fmt`` (only if the plan has one).

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        acc = self.acc
        np.matmul(a, x, out=acc)
        if bias is not None:
            np.left_shift(bias, self.c_bias_shift, out=self.tmp)
            np.add(acc, self.tmp, out=acc)
        if self.acc_wrap and self._w_mask != -1:
            np.add(acc, self.c_w_off, out=acc)
            np.bitwise_and(acc, self.c_w_mask, out=acc)
            np.subtract(acc, self.c_w_off, out=acc)
        self.core.run(acc, out, counter)
        return out


class Negator:
    """Plan: ``-x`` in the same format.

    Parameters
    ----------
    fmt : QFormat
        Format of input and result.
    overflow : Overflow or str
        Signed: only ``min_raw`` overflows (-> ``max_raw`` or wraps to itself).
        Unsigned: every nonzero value overflows (-> 0, or 2**w - x under wrap).
    shape : tuple of int
        Array shape of calls.

    Notes
    -----
    No rounding (exact); one saturation/wrap at ``fmt``.
    """

    def __init__(self, fmt: QFormat, overflow="saturate", shape=()):
        self.fmt = fmt
        self.overflow = as_overflow(overflow)
        self.t = np.zeros(tuple(shape), np.int64)
        self.c_min, self.c_max = np.array(fmt.min_raw, np.int64), np.array(fmt.max_raw, np.int64)
        self.core = _Requant(-fmt.max_raw, -fmt.min_raw if fmt.word_bits < 64 else INT64_MAX,
                             0, fmt, Rounding.FLOOR, self.overflow, shape)
        self.b = np.zeros(tuple(shape), np.bool_)

    def __call__(self, x, out, counter=None):
        """Write ``-x`` into ``out``; return ``out``.

        Parameters
        ----------
        x : numpy.ndarray
            int64 raw input.
        out : numpy.ndarray
            int64 output buffer (may be ``x``).
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        if self.fmt.signed and self.fmt.word_bits == 64:
            # -(-2**63) is not an int64: handle min_raw explicitly
            np.equal(x, self.c_min, out=self.b)
            if counter is not None:
                counter[0] += np.count_nonzero(self.b)
            np.negative(x, out=out)                     # min_raw wraps to itself
            if self.overflow is Overflow.SATURATE:
                np.copyto(out, self.c_max, where=self.b)
            return out
        np.negative(x, out=self.t)
        self.core.run(self.t, out, counter)
        return out


class Absoluter:
    """Plan: ``|x|`` in the same format.

    Parameters
    ----------
    fmt : QFormat
        Format of input and result.
    overflow : Overflow or str
        Signed: ``|min_raw|`` saturates to ``max_raw`` (wrap: stays ``min_raw``).
        Unsigned: identity.
    shape : tuple of int
        Array shape of calls.

    Notes
    -----
    No rounding (exact); at most one element value (``min_raw``) overflows.
    """

    def __init__(self, fmt: QFormat, overflow="saturate", shape=()):
        self.fmt = fmt
        self.overflow = as_overflow(overflow)
        self.b = np.zeros(tuple(shape), np.bool_)
        self.c_min, self.c_max = np.array(fmt.min_raw, np.int64), np.array(fmt.max_raw, np.int64)

    def __call__(self, x, out, counter=None):
        """Write ``|x|`` into ``out``; return ``out``.

        Parameters
        ----------
        x : numpy.ndarray
            int64 raw input.
        out : numpy.ndarray
            int64 output buffer (may be ``x``).
        counter : numpy.ndarray, optional
            counter[0] += number of saturated/wrapped elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        if not self.fmt.signed:
            if out is not x:
                np.copyto(out, x)
            return out
        np.equal(x, self.c_min, out=self.b)
        if counter is not None:
            counter[0] += np.count_nonzero(self.b)
        np.absolute(x, out=out)
        # |min_raw| = 2**(w-1) (or wraps to itself for w = 64): saturate or wrap back
        if self.overflow is Overflow.SATURATE:
            np.copyto(out, self.c_max, where=self.b)
        else:
            np.copyto(out, self.c_min, where=self.b)
        return out


# ---------------------------------------------------------------------------------------
# One-shot functions: cached plans, so repeated calls with out= do not allocate.

_PLANS: dict = {}
_MAX_PLANS = 512


def clear_plan_cache() -> None:
    """Drop all cached plans used by the one-shot functions (frees their scratch)."""
    _PLANS.clear()


def _plan(key, factory):
    p = _PLANS.get(key)
    if p is None:
        if len(_PLANS) >= _MAX_PLANS:
            _PLANS.clear()
        p = _PLANS[key] = factory()
    return p


def _i64(a):
    return np.asarray(a, dtype=np.int64)


def _out(out, shape, dtype=np.int64):
    return np.empty(shape, dtype) if out is None else out


def quantize(x, fmt: QFormat, rounding="nearest", overflow="saturate", out=None, counter=None):
    """Quantize floats to raw int64 in ``fmt``.

    Parameters
    ----------
    x : array_like of float
        Values (converted to float64).
    fmt : QFormat
        Target format.
    rounding : Rounding or str
        ``floor``, ``zero``, ``nearest`` (ties +inf, default), ``round`` (ties away) or
        ``convergent`` (ties even); exact for every double.
    overflow : Overflow or str
        ``saturate`` (default) clamps to [min_raw, max_raw]; ``wrap`` is modulo 2**word.
    out : numpy.ndarray, optional
        int64 buffer; no allocation (after the first call) when given.
    counter : numpy.ndarray, optional
        counter[0] += elements that saturated, wrapped or were NaN (NaN -> 0).

    Returns
    -------
    numpy.ndarray
        Raw int64 values.
    """
    x = np.asarray(x, dtype=np.float64)
    r, o = as_rounding(rounding), as_overflow(overflow)
    p = _plan(("q", fmt, r, o, x.shape), lambda: Quantizer(fmt, r, o, x.shape))
    return p(x, _out(out, x.shape), counter)


def requantize(raw, in_fmt: QFormat, out_fmt: QFormat, rounding="nearest", overflow="saturate",
               out=None, counter=None):
    """Convert raw values from ``in_fmt`` to ``out_fmt`` (see :class:`Requantizer`).

    Parameters
    ----------
    raw : array_like of int
        int64 raw input in ``in_fmt``.
    in_fmt, out_fmt : QFormat
        Source and result formats (fraction lengths within 62 bits of each other).
    rounding : Rounding or str
        Rounding of dropped fraction bits.
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may be ``raw``).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Raw values in ``out_fmt``.
    """
    raw = _i64(raw)
    r, o = as_rounding(rounding), as_overflow(overflow)
    p = _plan(("rq", in_fmt, out_fmt, r, o, raw.shape),
              lambda: Requantizer(in_fmt, out_fmt, r, o, raw.shape))
    return p(raw, _out(out, raw.shape), counter)


def shift_left(raw, fmt: QFormat, bits: int, overflow="saturate", out=None, counter=None,
               out_fmt: "QFormat | None" = None):
    """Arithmetic shift left (multiply by 2**bits) with saturation or wrap.

    Parameters
    ----------
    raw : array_like of int
        int64 raw input in ``fmt``.
    fmt : QFormat
        Input format.
    bits : int
        Shift amount, 0..62.
    overflow : Overflow or str
        Saturate or wrap at ``out_fmt`` (default ``fmt``).
    out : numpy.ndarray, optional
        int64 output buffer (may be ``raw``).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.
    out_fmt : QFormat, optional
        Result format, default ``fmt``.

    Returns
    -------
    numpy.ndarray
        Shifted raw values. Exact; no rounding.
    """
    raw = _i64(raw)
    o = as_overflow(overflow)
    p = _plan(("sh", fmt, int(bits), Rounding.FLOOR, o, raw.shape, out_fmt),
              lambda: Shifter(fmt, int(bits), Rounding.FLOOR, o, raw.shape, out_fmt))
    return p(raw, _out(out, raw.shape), counter)


def shift_right(raw, fmt: QFormat, bits: int, rounding="floor", overflow="saturate", out=None,
                counter=None, out_fmt: "QFormat | None" = None):
    """Arithmetic shift right (divide by 2**bits) with rounding.

    Parameters
    ----------
    raw : array_like of int
        int64 raw input in ``fmt``.
    fmt : QFormat
        Input format.
    bits : int
        Shift amount, 0..62.
    rounding : Rounding or str
        Default ``"floor"`` (C ``>>`` on two's complement); any mode allowed.
    overflow : Overflow or str
        Only relevant with a narrower ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may be ``raw``).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.
    out_fmt : QFormat, optional
        Result format, default ``fmt``.

    Returns
    -------
    numpy.ndarray
        Shifted raw values.
    """
    raw = _i64(raw)
    r, o = as_rounding(rounding), as_overflow(overflow)
    p = _plan(("sh", fmt, -int(bits), r, o, raw.shape, out_fmt),
              lambda: Shifter(fmt, -int(bits), r, o, raw.shape, out_fmt))
    return p(raw, _out(out, raw.shape), counter)


def _binary(kind, a, a_fmt, b, b_fmt, out_fmt, rounding, overflow, out, counter):
    a, b = _i64(a), _i64(b)
    shape = np.broadcast_shapes(a.shape, b.shape)
    r, o = as_rounding(rounding), as_overflow(overflow)
    key = (kind, a_fmt, b_fmt, out_fmt, r, o, shape)
    if kind == "mul":
        p = _plan(key, lambda: Multiplier(a_fmt, b_fmt, out_fmt, r, o, shape))
    else:
        p = _plan(key, lambda: Adder(a_fmt, b_fmt, out_fmt, r, o, shape, subtract=kind == "sub"))
    return p(a, b, _out(out, shape), counter)


def add(a, a_fmt: QFormat, b, b_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
        overflow="saturate", out=None, counter=None):
    """Saturating or wrapping ``a + b`` (see :class:`Adder`).

    Parameters
    ----------
    a, b : array_like of int
        int64 raw operands in ``a_fmt`` / ``b_fmt`` (broadcastable).
    a_fmt, b_fmt, out_fmt : QFormat
        Operand and result formats; the exact sum must fit int64.
    rounding : Rounding or str
        Used when ``out_fmt`` has fewer fraction bits than the operands.
    overflow : Overflow or str
        Saturate or wrap once, at ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may alias an operand).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Raw sum in ``out_fmt``.
    """
    return _binary("add", a, a_fmt, b, b_fmt, out_fmt, rounding, overflow, out, counter)


def sub(a, a_fmt: QFormat, b, b_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
        overflow="saturate", out=None, counter=None):
    """Saturating or wrapping ``a - b`` (see :class:`Adder`).

    Parameters
    ----------
    a, b : array_like of int
        int64 raw operands in ``a_fmt`` / ``b_fmt`` (broadcastable).
    a_fmt, b_fmt, out_fmt : QFormat
        Operand and result formats; the exact difference must fit int64.
    rounding : Rounding or str
        Used when ``out_fmt`` has fewer fraction bits than the operands.
    overflow : Overflow or str
        Saturate or wrap once, at ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may alias an operand).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Raw difference in ``out_fmt``.
    """
    return _binary("sub", a, a_fmt, b, b_fmt, out_fmt, rounding, overflow, out, counter)


def mul(a, a_fmt: QFormat, b, b_fmt: QFormat, out_fmt: QFormat, rounding="nearest",
        overflow="saturate", out=None, counter=None):
    """Elementwise product re-quantized to ``out_fmt`` (see :class:`Multiplier`).

    Parameters
    ----------
    a, b : array_like of int
        int64 raw operands in ``a_fmt`` / ``b_fmt`` (broadcastable).
    a_fmt, b_fmt, out_fmt : QFormat
        Operand and result formats; the exact product (frac fa + fb) must fit int64.
    rounding : Rounding or str
        Rounding of dropped product bits.
    overflow : Overflow or str
        Saturate or wrap once, at ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may alias an operand).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Raw product in ``out_fmt``.
    """
    return _binary("mul", a, a_fmt, b, b_fmt, out_fmt, rounding, overflow, out, counter)


def mac(a, a_fmt: QFormat, x, x_fmt: QFormat, out_fmt: QFormat, guard_bits=None,
        rounding="nearest", overflow="saturate", out=None, counter=None, bias=None,
        bias_fmt: "QFormat | None" = None, acc_wrap: bool = False):
    """Multiply-accumulate ``a @ x (+ bias)`` through an exact accumulator (see :class:`Mac`).

    Parameters
    ----------
    a, x : array_like of int
        int64 raw operands: (n,) . (n,) or (m, n) @ (n,) etc.
    a_fmt, x_fmt, out_fmt : QFormat
        Operand and result formats.
    guard_bits : int, optional
        Accumulator guard bits (default: fewest for an exact sum, <= ceil(log2(n))).
    rounding : Rounding or str
        Rounding from the accumulator (frac fa + fx) to ``out_fmt``.
    overflow : Overflow or str
        Saturate or wrap once, at ``out_fmt``.
    out : numpy.ndarray, optional
        int64 output buffer.
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped output elements.
    bias : array_like of int, optional
        Raw values in ``bias_fmt`` added into the accumulator.
    bias_fmt : QFormat, optional
        Format of ``bias``.
    acc_wrap : bool
        Allow a too-narrow accumulator to wrap instead of raising.

    Returns
    -------
    numpy.ndarray
        Raw result in ``out_fmt``.
    """
    a, x = _i64(a), _i64(x)
    r, o = as_rounding(rounding), as_overflow(overflow)
    key = ("mac", a_fmt, x_fmt, out_fmt, a.shape, x.shape, guard_bits, r, o, bias_fmt, acc_wrap)
    p = _plan(key, lambda: Mac(a_fmt, x_fmt, out_fmt, a.shape, x.shape, guard_bits, r, o,
                               bias_fmt, acc_wrap))
    if bias is not None:
        bias = _i64(bias)
    return p(a, x, _out(out, p.out_shape), counter, bias)


def negate(raw, fmt: QFormat, overflow="saturate", out=None, counter=None):
    """``-x`` in the same format, saturating ``-min_raw`` (see :class:`Negator`).

    Parameters
    ----------
    raw : array_like of int
        int64 raw input in ``fmt``.
    fmt : QFormat
        Format of input and result.
    overflow : Overflow or str
        Saturate or wrap at ``fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may be ``raw``).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Negated raw values.
    """
    raw = _i64(raw)
    o = as_overflow(overflow)
    p = _plan(("neg", fmt, o, raw.shape), lambda: Negator(fmt, o, raw.shape))
    return p(raw, _out(out, raw.shape), counter)


def absolute(raw, fmt: QFormat, overflow="saturate", out=None, counter=None):
    """``|x|`` in the same format, saturating ``|min_raw|`` (see :class:`Absoluter`).

    Parameters
    ----------
    raw : array_like of int
        int64 raw input in ``fmt``.
    fmt : QFormat
        Format of input and result.
    overflow : Overflow or str
        Saturate or wrap at ``fmt``.
    out : numpy.ndarray, optional
        int64 output buffer (may be ``raw``).
    counter : numpy.ndarray, optional
        counter[0] += saturated/wrapped elements.

    Returns
    -------
    numpy.ndarray
        Absolute raw values.
    """
    raw = _i64(raw)
    o = as_overflow(overflow)
    p = _plan(("abs", fmt, o, raw.shape), lambda: Absoluter(fmt, o, raw.shape))
    return p(raw, _out(out, raw.shape), counter)
