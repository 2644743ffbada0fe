# Per-element Q-format kernels of the fixed-point firmware targets (fxW, c-fxW).
# hopfield-auv, fixedpoint package.
"""Per-element Q-format kernels: exact int64 products, nearest rounding, saturation at the word.

These are the kernels the fixed-point channel targets (:mod:`firmware_py.targets.fixed`, and through their
parameter blocks the C build ``channel_fx32.c``) run every tick.

Why per element: one DAC channel's regressor mixes quantities three orders of magnitude apart (surge:
w_u ~ 500 RPM next to y ~ 2 ft/s), so one format per vector would waste ~10 bits on the small entries.
Every signal element therefore has its own fraction length (from range analysis, one :class:`QFormat` per
element) while all signals share the target's word length ``w`` (<= 32), so all saturation bounds are the
same ``[-2**(w-1), 2**(w-1) - 1]`` (:func:`word_bounds`). Semantics:

* products are exact in int64 (two words of <= 32 bits);
* each product is aligned to an accumulator fraction ``f_acc`` (``GUARD_FRAC`` bits below the output LSB,
  fewer where the worst-case sum would reach 2**62) with ``nearest`` rounding (ties toward +inf: add half
  an LSB, arithmetic shift right; MATLAB ``Nearest``, apytypes ``RND``);
* the sum is rounded once more (nearest) to the output fraction and saturated (never wrapped) once, at the
  output word (:class:`RoundSaturate`), each saturated element counted in ``counter[0]``.

All shift amounts, bounds and guard bits are fixed when a kernel is built (design/``init`` time); a call
runs numpy ufuncs into preallocated buffers only (no allocation, no Python-level loop over elements).
The plan attributes ``sh``, ``half`` and ``fin`` (``r``, ``l``, ``half``, ``pre_lo``, ``pre_hi``, ``any_l``)
are the parameter block :mod:`firmware_py.targets.c_channel` copies for the C build: keep their names.
"""
from __future__ import annotations

import numpy as np

__all__ = ["GUARD_FRAC", "word_bounds", "RoundSaturate", "Terms", "MatVec"]

#: extra fraction bits the accumulators keep below the output LSB (before the final rounding)
GUARD_FRAC = 16
_ACC_LIMIT = 1 << 62          # accumulators stay strictly inside +-2**62


def word_bounds(w: int):
    """Raw bounds of a signed word.

    Parameters
    ----------
    w : int
        Word length in bits.

    Returns
    -------
    tuple of int
        ``(lo, hi) == (-2**(w-1), 2**(w-1) - 1)``.
    """
    return -(1 << (w - 1)), (1 << (w - 1)) - 1


def _i(a):
    return np.ascontiguousarray(np.asarray(a, dtype=np.int64))


class RoundSaturate:
    """Plan: accumulator (fraction ``f_acc``) -> output (fraction ``f_out``, word ``w``), per element.

    Parameters
    ----------
    f_acc : array_like of int
        Fraction length of each accumulator element (broadcastable to ``shape``).
    f_out : array_like of int
        Fraction length of each output element (broadcastable to ``shape``).
    w : int
        Output word length (<= 32); signed.
    shape : tuple of int
        Shape of the arrays passed to :meth:`__call__`.

    Notes
    -----
    Per element, ``r = max(f_acc - f_out, 0)`` and ``l = max(f_out - f_acc, 0)``. When no element has
    ``l > 0``: nearest rounding (add half an LSB, arithmetic shift right by ``r``), then saturation at the
    word bounds ``[lo, hi]``. When any element has ``l > 0`` (``any_l``), every element's input is first
    clamped to ``[pre_lo, pre_hi] = [-(-lo >> l), hi >> l]`` at its own accumulator fraction (so the left
    shift cannot overflow) and shifted left by ``l``, then rounded and saturated as above. Two
    consequences, which the fx targets and the C build ``channel_fx32.c`` share bit for bit: a clamped
    left-shift element becomes ``pre_hi << l`` (``hi - (2**l - 1)``, not ``hi``) or ``lo``; and in such
    a plan an element with ``l == 0`` is clamped to ``[lo, hi]`` *before* its right shift, i.e. at
    ``hi * 2**-f_acc`` instead of ``hi * 2**-f_out``. Each saturated element is counted once; nothing
    wraps. Inputs must lie strictly inside +-2**62 (the accumulators of :class:`Terms` and
    :class:`MatVec` do, by construction).
    """

    def __init__(self, f_acc, f_out, w, shape):
        f_acc = np.broadcast_to(np.asarray(f_acc, np.int64), shape)
        f_out = np.broadcast_to(np.asarray(f_out, np.int64), shape)
        d = f_acc - f_out
        self.r = _i(np.maximum(d, 0))
        self.l = _i(np.maximum(-d, 0))
        self.any_l = bool(np.any(self.l > 0))
        self.half = _i(np.where(self.r > 0, np.left_shift(1, np.maximum(self.r - 1, 0)), 0))
        lo, hi = word_bounds(w)
        self.lo, self.hi = np.array(lo, np.int64), np.array(hi, np.int64)
        # inputs inside [pre_lo, pre_hi] do not overflow after the left shift
        self.pre_hi = _i(np.right_shift(hi, self.l))
        self.pre_lo = _i(-np.right_shift(-lo, self.l))
        self.b = np.zeros(shape, np.bool_)

    def __call__(self, acc, out, counter):
        """Round and saturate ``acc`` into ``out``.

        Parameters
        ----------
        acc : numpy.ndarray
            int64 accumulator raws of ``shape``; used as scratch (overwritten).
        out : numpy.ndarray
            int64 output buffer of ``shape`` (may be ``acc``).
        counter : numpy.ndarray
            int64 counter; element 0 += number of saturated elements.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        b = self.b
        if self.any_l:
            np.greater(acc, self.pre_hi, out=b)
            counter[0] += np.count_nonzero(b)
            np.less(acc, self.pre_lo, out=b)
            counter[0] += np.count_nonzero(b)
            np.clip(acc, self.pre_lo, self.pre_hi, out=acc)
            np.left_shift(acc, self.l, out=acc)
        np.add(acc, self.half, out=acc)
        np.right_shift(acc, self.r, out=acc)
        np.greater(acc, self.hi, out=b)
        counter[0] += np.count_nonzero(b)
        np.less(acc, self.lo, out=b)
        counter[0] += np.count_nonzero(b)
        np.clip(acc, self.lo, self.hi, out=out)
        return out


class Terms:
    """Plan: ``out = sat_w(round(sum_t a_t * b_t))``, elementwise with broadcasting, per-element fractions.

    Parameters
    ----------
    f_out : array_like of int
        Fraction length of each output element (shape ``shape``).
    terms : list of (f_a, f_b, w_a, w_b)
        Fraction-length arrays (broadcastable to ``shape``) and word lengths of each term's operands.
    w : int
        Output word length (<= 32).
    shape : tuple of int
        Shape of the output (and of the broadcast operands).

    Notes
    -----
    Formats: operands raw int64 at fractions f_a, f_b; each exact product (frac f_a + f_b) is shifted right
    with nearest rounding to the accumulator fraction ``f_acc = min(f_out + GUARD_FRAC, min_t(f_a + f_b))``,
    reduced further until the worst-case sum of the terms stays below 2**62 (no int64 overflow, ever).
    Rounding: nearest at each term's alignment and once more at the output. Saturation: once, at the
    output word. ``f_acc`` is kept as an attribute.
    """

    def __init__(self, f_out, terms, w, shape):
        shape = tuple(shape)
        self.shape = shape
        f_out = np.broadcast_to(np.asarray(f_out, np.int64), shape)
        fp = [np.broadcast_to(np.asarray(fa, np.int64) + np.asarray(fb, np.int64), shape) for fa, fb, _, _ in terms]
        f_acc = np.minimum(f_out + GUARD_FRAC, np.min(np.stack(fp), axis=0))
        # worst case: each term 2**(wa-1) * 2**(wb-1) raw >> shift
        while True:
            tot = np.zeros(shape, dtype=object)
            for (fa, fb, wa, wb), f in zip(terms, fp):
                sh = (f - f_acc).astype(object)
                tot = tot + np.vectorize(lambda s, wa=wa, wb=wb: ((1 << (wa + wb - 2)) >> int(s)) + 1)(sh)
            bad = np.vectorize(lambda v: v >= _ACC_LIMIT)(tot)
            if not np.any(bad):
                break
            f_acc = f_acc - bad.astype(np.int64)
        self.f_acc = _i(f_acc)
        self.sh = [_i(f - f_acc) for f in fp]
        self.half = [_i(np.where(s > 0, np.left_shift(1, np.maximum(s - 1, 0)), 0)) for s in self.sh]
        self.acc = np.zeros(shape, np.int64)
        self.p = np.zeros(shape, np.int64)
        self.fin = RoundSaturate(f_acc, f_out, w, shape)
        self.n = len(terms)

    def __call__(self, operands, out, counter):
        """Evaluate the sum of products into ``out``.

        Parameters
        ----------
        operands : tuple of numpy.ndarray
            ``(a0, b0, a1, b1, ...)``: int64 raw arrays broadcastable to ``shape``, within their words.
        out, counter : numpy.ndarray
            int64 output of ``shape`` (returned) and counter (``counter[0]`` += saturated elements).
        """
        acc, p = self.acc, self.p
        for t in range(self.n):
            dst = acc if t == 0 else p
            np.multiply(operands[2 * t], operands[2 * t + 1], out=dst)
            np.add(dst, self.half[t], out=dst)
            np.right_shift(dst, self.sh[t], out=dst)
            if t:
                np.add(acc, p, out=acc)
        self.fin(acc, out, counter)
        return out


class MatVec:
    """Plan: ``out = sat_w(round(A @ x))``, per-element fractions of A (m, n), x (n,) and out (m,).

    Parameters
    ----------
    f_a : array_like of int, shape (m, n)
        Fraction length of each element of A.
    f_x : array_like of int, shape (n,)
        Fraction length of each element of x.
    f_out : array_like of int, shape (m,)
        Fraction length of each output element.
    w_a, w_x, w : int
        Word lengths of A, x and the output (<= 32 each).

    Notes
    -----
    Formats: products A_ij x_j exact (frac f_a + f_x), shifted right with nearest rounding to the row's
    accumulator fraction ``f_acc_i = min(f_out_i + GUARD_FRAC, min_j(f_a_ij + f_x_j))``, lowered until n
    worst-case products sum below 2**62. Rounding: nearest per product alignment and at the output.
    Saturation: once, at the output word; never wraps. ``f_acc`` is kept as an attribute.
    """

    def __init__(self, f_a, f_x, f_out, w_a, w_x, w):
        f_a = np.asarray(f_a, np.int64)
        m, n = f_a.shape
        f_x = np.asarray(f_x, np.int64).reshape(n)
        f_out = np.asarray(f_out, np.int64).reshape(m)
        fp = f_a + f_x[None, :]
        f_acc = np.minimum(f_out + GUARD_FRAC, fp.min(axis=1))
        while True:
            ok = True
            for i in range(m):
                s = sum(((1 << (w_a + w_x - 2)) >> int(fp[i, j] - f_acc[i])) + 1 for j in range(n))
                if s >= _ACC_LIMIT:
                    f_acc[i] -= 1
                    ok = False
            if ok:
                break
        self.f_acc = _i(f_acc)
        self.sh = _i(fp - f_acc[:, None])
        self.half = _i(np.where(self.sh > 0, np.left_shift(1, np.maximum(self.sh - 1, 0)), 0))
        self.p = np.zeros((m, n), np.int64)
        self.acc = np.zeros(m, np.int64)
        self.fin = RoundSaturate(f_acc, f_out, w, (m,))

    def __call__(self, a, x, out, counter):
        """Evaluate ``A @ x`` into ``out``.

        Parameters
        ----------
        a, x : numpy.ndarray
            int64 raws of A (m, n) and x (n,), within the words ``w_a`` and ``w_x``.
        out, counter : numpy.ndarray
            int64 output (m,), returned (may alias ``x``'s storage), and counter (``counter[0]`` +=
            saturated elements).
        """
        p = self.p
        np.multiply(a, x, out=p)
        np.add(p, self.half, out=p)
        np.right_shift(p, self.sh, out=p)
        np.sum(p, axis=1, out=self.acc)
        self.fin(self.acc, out, counter)
        return out
