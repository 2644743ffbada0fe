# Shared integer kernels: rounding right shifts, left shifts, saturate/wrap.
# hopfield-auv, fixedpoint package.
"""Internal kernels used by every plan (not public API).

A :class:`_Requant` is built once ("plan time") from the exact integer range of its
input, the shift ``d`` (input frac minus output frac) and the modes; it checks
everything then and, per call, only runs numpy ufuncs into preallocated buffers.
All range arithmetic at plan time uses Python ints, so it is exact.
"""
from __future__ import annotations

import numpy as np

from .qformat import INT64_MAX, INT64_MIN, Overflow, QFormat, Rounding

MAX_RIGHT_SHIFT = 62
MAX_LEFT_SHIFT = 62


def round_shift_int(x: int, d: int, rounding: Rounding) -> int:
    """Exact ``x / 2**d`` rounded (Python ints, d >= 0); plan-time helper."""
    if d <= 0:
        return x << (-d)
    q, r = x >> d, x & ((1 << d) - 1)
    half = 1 << (d - 1)
    if rounding is Rounding.FLOOR:
        return q
    if rounding is Rounding.ZERO:
        return q + (1 if (r and x < 0) else 0)
    if rounding is Rounding.NEAREST:
        return q + (1 if r >= half else 0)
    if rounding is Rounding.ROUND:
        return q + (1 if (r > half or (r == half and x >= 0)) else 0)
    return q + (1 if (r > half or (r == half and (q & 1))) else 0)  # convergent


def check_int64_range(lo: int, hi: int, what: str) -> None:
    """Raise ValueError at plan time when [lo, hi] does not fit int64."""
    if lo < INT64_MIN or hi > INT64_MAX:
        raise ValueError(f"{what}: exact intermediate range [{lo}, {hi}] does not fit int64 "
                         f"(needs {max(lo.bit_length(), hi.bit_length()) + 1} bits); "
                         "use narrower formats")


def _i(v: int) -> np.ndarray:
    return np.array(v, dtype=np.int64)


class _Requant:
    """Exact integer in [lo_in, hi_in] at frac f_in -> out_fmt (frac f_out).

    Parameters are validated here; :meth:`run` does no checks and no allocation.
    Scratch: ``t`` (int64), ``r`` (int64), ``b0``/``b1`` (bool), all of ``shape``.
    """

    def __init__(self, lo_in: int, hi_in: int, d: int, out_fmt: QFormat,
                 rounding: Rounding, overflow: Overflow, shape):
        check_int64_range(lo_in, hi_in, "requantize input")
        if d > MAX_RIGHT_SHIFT or -d > MAX_LEFT_SHIFT:
            raise ValueError(f"shift by {d} bits is beyond +-{MAX_RIGHT_SHIFT}; "
                             "formats differ too much in fraction length")
        self.d = d
        self.rounding = rounding
        self.overflow = overflow
        self.out_fmt = out_fmt
        self.lo, self.hi = out_fmt.min_raw, out_fmt.max_raw
        self.shape = tuple(shape)
        self.t = np.zeros(self.shape, np.int64)
        self.r = np.zeros(self.shape, np.int64)
        self.b0 = np.zeros(self.shape, np.bool_)
        self.b1 = np.zeros(self.shape, np.bool_)
        w = out_fmt.word_bits
        # wrap constants: signed -> ((t + off) & mask) - off ; unsigned -> t & mask
        self.w_mask = (1 << w) - 1 if w < 64 else -1
        self.w_off = (1 << (w - 1)) if out_fmt.signed else 0
        self.w_noop = out_fmt.signed and w == 64

        if d > 0:
            self.mask = (1 << d) - 1
            self.half = 1 << (d - 1)
            t_lo = round_shift_int(lo_in, d, rounding)
            t_hi = round_shift_int(hi_in, d, rounding)
            # add-based rounding needs x + half <= INT64_MAX for every input
            self.fast = rounding in (Rounding.FLOOR, Rounding.ZERO) or hi_in + self.half <= INT64_MAX
            self.pre = False
        elif d < 0:
            k = -d
            t_lo, t_hi = lo_in << k, hi_in << k
            # inputs inside [pre_lo, pre_hi] cannot overflow the output after << k
            self.pre_hi = self.hi >> k
            self.pre_lo = -((-self.lo) >> k)
            self.pre = True
            self.fast = True
        else:
            t_lo, t_hi = lo_in, hi_in
            self.pre = False
            self.fast = True
        self.t_lo, self.t_hi = t_lo, t_hi
        self.can_hi = t_hi > self.hi
        self.can_lo = t_lo < self.lo
        self.can_overflow = self.can_hi or self.can_lo
        # 0-d int64 constants: ufuncs then take no per-call scalar-conversion path
        i = _i
        self.c_d, self.c_63, self.c_1, self.c_0 = i(d), i(63), i(1), i(0)
        self.c_mask = i(getattr(self, "mask", 0))
        self.c_half = i(getattr(self, "half", 0))
        self.c_half_m1 = i(max(getattr(self, "half", 1) - 1, 0))
        self.c_k = i(max(-d, 0))
        self.c_pre_hi = i(getattr(self, "pre_hi", 0))
        self.c_pre_lo = i(getattr(self, "pre_lo", 0))
        self.c_hi, self.c_lo = i(self.hi), i(self.lo)
        self.c_w_off = i(self.w_off if w < 64 else 0)   # unused for s64 (no-op wrap)
        self.c_w_mask = i(self.w_mask)

    # -----------------------------------------------------------------------------------
    def _shift_right(self, x, t):
        """t = round(x / 2**d) per rounding mode (d > 0); t may not alias x."""
        rm = self.rounding
        if rm is Rounding.FLOOR:
            np.right_shift(x, self.c_d, out=t)
            return
        if rm is Rounding.ZERO:
            # negative x: add 2**d - 1 before the floor shift
            np.right_shift(x, self.c_63, out=t)
            np.bitwise_and(t, self.c_mask, out=t)
            np.add(t, x, out=t)
            np.right_shift(t, self.c_d, out=t)
            return
        if self.fast:
            if rm is Rounding.NEAREST:
                np.add(x, self.c_half, out=t)
            elif rm is Rounding.ROUND:
                np.right_shift(x, self.c_63, out=t)          # -1 for negatives: ties go down
                np.add(t, self.c_half, out=t)
                np.add(t, x, out=t)
            else:  # convergent: add half - 1 + (parity of floor)
                np.right_shift(x, self.c_d, out=t)
                np.bitwise_and(t, self.c_1, out=t)
                np.add(t, self.c_half_m1, out=t)
                np.add(t, x, out=t)
            np.right_shift(t, self.c_d, out=t)
            return
        # near-int64 inputs: floor, then correct by comparing the exact remainder
        r, b0, b1 = self.r, self.b0, self.b1
        np.bitwise_and(x, self.c_mask, out=r)
        np.right_shift(x, self.c_d, out=t)
        if rm is Rounding.NEAREST:
            np.greater_equal(r, self.c_half, out=b0)
            np.add(t, b0, out=t)
        elif rm is Rounding.ROUND:
            np.equal(r, self.c_half, out=b0)
            np.greater_equal(x, self.c_0, out=b1)
            np.logical_and(b0, b1, out=b0)
            np.greater(r, self.c_half, out=b1)
            np.logical_or(b0, b1, out=b0)
            np.add(t, b0, out=t)
        else:
            np.equal(r, self.c_half, out=b1)
            np.greater(r, self.c_half, out=b0)
            np.add(t, b0, out=t)                      # ties untouched, parity intact
            np.bitwise_and(t, self.c_1, out=r)
            np.multiply(r, b1, out=r)
            np.add(t, r, out=t)

    def _wrap(self, t, out):
        if self.w_noop:
            if t is not out:
                np.copyto(out, t)
        elif self.out_fmt.signed:
            np.add(t, self.c_w_off, out=out)
            np.bitwise_and(out, self.c_w_mask, out=out)
            np.subtract(out, self.c_w_off, out=out)
        else:
            np.bitwise_and(t, self.c_w_mask, out=out)

    def run(self, x, out, counter=None):
        """out = requantized x; counter[0] += overflowed elements. No allocation."""
        if self.pre:
            if not self.can_overflow:
                np.left_shift(x, self.c_k, out=out)
                return
            b0, b1 = self.b0, self.b1
            if self.can_hi:
                np.greater(x, self.c_pre_hi, out=b0)
            if self.can_lo:
                np.less(x, self.c_pre_lo, out=b1)
            if counter is not None:
                if self.can_hi:
                    counter[0] += np.count_nonzero(b0)
                if self.can_lo:
                    counter[0] += np.count_nonzero(b1)
            if self.overflow is Overflow.SATURATE:
                np.maximum(x, self.c_pre_lo, out=self.t)
                np.minimum(self.t, self.c_pre_hi, out=self.t)
                np.left_shift(self.t, self.c_k, out=out)
                if self.can_hi:
                    np.copyto(out, self.c_hi, where=b0)
                if self.can_lo:
                    np.copyto(out, self.c_lo, where=b1)
            else:
                np.left_shift(x, self.c_k, out=self.t)        # modular in int64, then wrap
                self._wrap(self.t, out)
            return

        if self.d > 0:
            t = self.t
            self._shift_right(x, t)
        else:
            t = x
        if not self.can_overflow:
            if t is not out:
                np.copyto(out, t)
            return
        if counter is not None:
            if self.can_hi:
                np.greater(t, self.c_hi, out=self.b0)
                counter[0] += np.count_nonzero(self.b0)
            if self.can_lo:
                np.less(t, self.c_lo, out=self.b0)
                counter[0] += np.count_nonzero(self.b0)
        if self.overflow is Overflow.SATURATE:
            if self.can_hi and self.can_lo:
                np.maximum(t, self.c_lo, out=out)
                np.minimum(out, self.c_hi, out=out)
            elif self.can_hi:
                np.minimum(t, self.c_hi, out=out)
            else:
                np.maximum(t, self.c_lo, out=out)
        else:
            self._wrap(t, out)
