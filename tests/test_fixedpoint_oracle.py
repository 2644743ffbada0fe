"""Oracles for the fixedpoint tests: apytypes (primary) and a pure-Python int model.

Also checks that the two oracles agree with each other, so a disagreement with
fixedpoint cannot come from a misused oracle.
"""
from fractions import Fraction
import math

import numpy as np
import pytest
from apytypes import APyFixedArray, OverflowMode, QuantizationMode

from fixedpoint import Overflow, QFormat, Quantizer, Rounding

APY_Q = {Rounding.FLOOR: QuantizationMode.TRN, Rounding.ZERO: QuantizationMode.TRN_ZERO,
         Rounding.NEAREST: QuantizationMode.RND, Rounding.ROUND: QuantizationMode.RND_INF,
         Rounding.CONVERGENT: QuantizationMode.RND_CONV}
APY_O = {Overflow.SATURATE: OverflowMode.SAT, Overflow.WRAP: OverflowMode.WRAP}
ROUNDINGS = list(Rounding)
OVERFLOWS = list(Overflow)

CASES = {"n": 0}   # element comparisons against apytypes, reported by the module fixture


# ---------------------------------------------------------------- pure-Python model
def model_round(v: Fraction, mode: Rounding) -> int:
    """Exact rational -> integer per rounding mode (Python ints, unbounded)."""
    fl = math.floor(v)
    rem = v - fl
    half = Fraction(1, 2)
    up = {Rounding.FLOOR: False,
          Rounding.ZERO: rem != 0 and v < 0,
          Rounding.NEAREST: rem >= half,
          Rounding.ROUND: rem > half or (rem == half and v > 0),
          Rounding.CONVERGENT: rem > half or (rem == half and fl % 2 == 1)}[mode]
    return fl + int(up)


def model_overflow(v: int, fmt: QFormat, mode: Overflow) -> int:
    """Saturate or wrap an unbounded int into fmt's raw range."""
    lo, hi = fmt.min_raw, fmt.max_raw
    if mode is Overflow.SATURATE:
        return min(max(v, lo), hi)
    return (v - lo) % (1 << fmt.word_bits) + lo


def model_cast(value: Fraction, fmt: QFormat, rounding: Rounding, overflow: Overflow) -> int:
    """Exact value -> raw int of fmt."""
    return model_overflow(model_round(value * Fraction(2) ** fmt.frac_bits, rounding), fmt, overflow)


def raw_value(raw: int, fmt: QFormat) -> Fraction:
    return Fraction(int(raw)) * Fraction(2) ** (-fmt.frac_bits)


def quantize(x, fmt: QFormat, rounding="nearest", overflow="saturate", counter=None) -> np.ndarray:
    """One-shot :class:`fixedpoint.Quantizer` (a fresh plan per call) of ``x`` as float64."""
    x = np.asarray(x, dtype=np.float64)
    return Quantizer(fmt, rounding, overflow, x.shape)(x, np.empty(x.shape, np.int64), counter)


# ---------------------------------------------------------------- apytypes helpers
def to_apy(raw, fmt: QFormat) -> APyFixedArray:
    """Raw ints of fmt as an exact APyFixedArray (unsigned gets one extra int bit)."""
    ib = fmt.int_bits + (0 if fmt.signed else 1)
    return APyFixedArray([int(v) for v in np.ravel(raw)], int_bits=ib, frac_bits=fmt.frac_bits)


def apy_cast(arr: APyFixedArray, fmt: QFormat, rounding: Rounding, overflow: Overflow) -> np.ndarray:
    """Cast with apytypes and return signed raw ints of fmt (an object array of ints).

    apytypes formats are two's complement; unsigned targets are handled by rounding
    with apytypes into a wide format, then saturating or wrapping to [0, 2**w).
    """
    if fmt.signed:
        # Two casts: round into a wide format, then saturate/wrap. apytypes 0.5.1 does not
        # saturate a one-step cast of a 64-bit source to a 64-bit target with more frac
        # bits (s64.0 -> s64.10 SAT wraps instead), found by these tests.
        wide = arr.cast(int_bits=fmt.int_bits + 400, frac_bits=fmt.frac_bits,
                        quantization=APY_Q[rounding], overflow=OverflowMode.SAT)
        c = wide.cast(int_bits=fmt.int_bits, frac_bits=fmt.frac_bits,
                      quantization=QuantizationMode.TRN, overflow=APY_O[overflow])
        w = fmt.word_bits
        bits = [int(b) for b in c.to_bits()]
        vals = [b - (1 << w) if b >= (1 << (w - 1)) else b for b in bits]
    else:
        wide = arr.cast(int_bits=fmt.int_bits + 400, frac_bits=fmt.frac_bits,
                        quantization=APY_Q[rounding], overflow=OverflowMode.SAT)
        wb = fmt.word_bits + 400
        bits = [int(b) for b in wide.to_bits()]
        vals = [model_overflow(b - (1 << wb) if b >= (1 << (wb - 1)) else b, fmt, overflow)
                for b in bits]
    return np.array(vals, dtype=object)


def apy_from_doubles(x, guard: int) -> APyFixedArray:
    """Exact APyFixedArray of doubles that lie on the 2**-guard grid."""
    pats = []
    for v in np.ravel(x):
        fr = Fraction(float(v)) * Fraction(2) ** guard
        assert fr.denominator == 1, f"{v!r} not on the 2**-{guard} grid"
        pats.append(int(fr))
    bits = max(max(abs(p) for p in pats).bit_length() + 2, 8)
    return APyFixedArray(pats, int_bits=bits - guard, frac_bits=guard)


def assert_same(ours, oracle, what=""):
    ours = [int(v) for v in np.ravel(ours)]
    oracle = [int(v) for v in np.ravel(oracle)]
    assert len(ours) == len(oracle)
    bad = [i for i, (a, b) in enumerate(zip(ours, oracle)) if a != b]
    assert not bad, f"{what}: {len(bad)} mismatches, first at {bad[0]}: ours {ours[bad[0]]} oracle {oracle[bad[0]]}"
    CASES["n"] += len(ours)


def edge_raws(fmt: QFormat, rng, n_random=200) -> np.ndarray:
    lo, hi = fmt.min_raw, fmt.max_raw
    e = {lo, lo + 1, lo + 2, hi, hi - 1, hi - 2, 0, 1, 2, 3}
    if fmt.signed:
        e |= {-1, -2, -3}
    for k in range(1, fmt.word_bits - 1, 3):
        for v in ((1 << k), (1 << k) + 1, (1 << k) - 1, -(1 << k), -(1 << k) + 1):
            if lo <= v <= hi:
                e.add(v)
    r = rng.integers(lo, hi, size=n_random, endpoint=True, dtype=np.int64)
    return np.concatenate([np.array(sorted(e), dtype=np.int64), r])


# ---------------------------------------------------------------- oracle self-check
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_oracles_agree(rounding, overflow):
    """apytypes cast and the Fraction model agree on ties, +-lsb and overflow."""
    src = QFormat(True, 20, 6)
    dst_s, dst_u = QFormat(True, 8, 2), QFormat(False, 8, 1)
    raws = np.arange(src.min_raw, src.max_raw + 1, 1021, dtype=np.int64)
    raws = np.concatenate([raws, np.arange(-300, 300, dtype=np.int64)])
    for dst in (dst_s, dst_u):
        got = apy_cast(to_apy(raws, src), dst, rounding, overflow)
        exp = [model_cast(raw_value(r, src), dst, rounding, overflow) for r in raws]
        assert [int(v) for v in got] == exp
