"""Hypothesis properties of fixedpoint against the exact Python-int/Fraction model.

Deterministic (derandomize=True). Properties: quantize error bounds per rounding
mode, saturation never leaves the range, wrap equals modular arithmetic, and
requantize/mul/add equal the model for random formats.
"""
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import fixedpoint as fx
from fixedpoint import Overflow, QFormat, Rounding
from test_fixedpoint_oracle import model_cast, model_overflow, raw_value

PROP = settings(max_examples=150, deadline=None, derandomize=True)


@st.composite
def formats(draw, max_word=64, fracs=(-8, 70)):
    signed = draw(st.booleans())
    w = draw(st.integers(8, max_word if signed else min(max_word, 63)))
    f = draw(st.integers(*fracs))
    return QFormat(signed, w, f)


@st.composite
def raws(draw, fmt, n=(1, 20)):
    return np.array(draw(st.lists(st.integers(fmt.min_raw, fmt.max_raw), min_size=n[0],
                                  max_size=n[1])), dtype=np.int64)


floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@PROP
@given(fmt=formats(max_word=53), data=st.data(), rounding=st.sampled_from(list(Rounding)))
def test_quantize_error_bound_in_range(fmt, data, rounding):
    """In-range x: |to_float(q(x)) - x| <= lsb/2 (nearest modes) or < lsb (floor/zero)."""
    lo, hi = fmt.min_value, fmt.max_value
    x = np.array(data.draw(st.lists(st.floats(lo, hi), min_size=1, max_size=20)))
    c = fx.new_counter()
    back = fx.to_float(fx.quantize(x, fmt, rounding, counter=c), fmt)
    assert int(c[0]) == 0 or rounding in (Rounding.NEAREST, Rounding.ROUND, Rounding.CONVERGENT)
    ok = c[0] == 0
    err = [Fraction(float(b)) - Fraction(float(v)) for b, v in zip(back, x)]
    lsb = Fraction(2) ** -fmt.frac_bits
    for e, v, b in zip(err, x, back):
        if rounding is Rounding.FLOOR:
            assert -lsb < e <= 0
        elif rounding is Rounding.ZERO:
            assert abs(e) < lsb and abs(float(b)) <= abs(float(v))
        elif ok:
            assert abs(e) <= lsb / 2


@PROP
@given(fmt=formats(), x=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1,
                                 max_size=20), rounding=st.sampled_from(list(Rounding)))
def test_saturate_never_leaves_range_and_matches_model(fmt, x, rounding):
    x = np.array(x, dtype=np.float64)
    q = fx.quantize(x, fmt, rounding, "saturate")
    assert ((q >= fmt.min_raw) & (q <= fmt.max_raw)).all()
    for v, r in zip(x, q):
        if np.isfinite(v):
            assert int(r) == model_cast(Fraction(float(v)), fmt, rounding, Overflow.SATURATE)


@PROP
@given(fmt=formats(), x=st.lists(floats, min_size=1, max_size=20),
       rounding=st.sampled_from(list(Rounding)))
def test_wrap_quantize_is_modular(fmt, x, rounding):
    q = fx.quantize(np.array(x), fmt, rounding, "wrap")
    for v, r in zip(x, q):
        assert int(r) == model_cast(Fraction(v), fmt, rounding, Overflow.WRAP)
        assert (int(r) - model_cast(Fraction(v), QFormat(True, 64, fmt.frac_bits), rounding,
                                    Overflow.WRAP)) % (1 << fmt.word_bits) == 0


@PROP
@given(data=st.data(), src=formats(), dst=formats(),
       rounding=st.sampled_from(list(Rounding)), overflow=st.sampled_from(list(Overflow)))
def test_requantize_equals_model(data, src, dst, rounding, overflow):
    if abs(src.frac_bits - dst.frac_bits) > 62:
        return
    x = data.draw(raws(src))
    got = fx.requantize(x, src, dst, rounding, overflow)
    assert [int(g) for g in got] == [model_cast(raw_value(r, src), dst, rounding, overflow) for r in x]
    if overflow is Overflow.SATURATE:
        assert ((got >= dst.min_raw) & (got <= dst.max_raw)).all()


@PROP
@given(data=st.data(), fa=formats(max_word=32, fracs=(-4, 40)), fb=formats(max_word=32, fracs=(-4, 40)),
       fo=formats(fracs=(-4, 40)), rounding=st.sampled_from(list(Rounding)),
       overflow=st.sampled_from(list(Overflow)))
def test_mul_and_add_equal_model(data, fa, fb, fo, rounding, overflow):
    a = data.draw(raws(fa, (5, 5)))
    b = data.draw(raws(fb, (5, 5)))
    corners = [p * q for p in (fa.min_raw, fa.max_raw) for q in (fb.min_raw, fb.max_raw)]
    if max(corners) > fx.INT64_MAX:
        with pytest.raises(ValueError, match="int64"):
            fx.Multiplier(fa, fb, fo, rounding, overflow, shape=(5,))
    elif abs(fa.frac_bits + fb.frac_bits - fo.frac_bits) <= 62:
        got = fx.mul(a, fa, b, fb, fo, rounding, overflow)
        assert [int(g) for g in got] == [model_cast(raw_value(p, fa) * raw_value(q, fb), fo, rounding,
                                                    overflow) for p, q in zip(a, b)]
    try:
        plan = fx.Adder(fa, fb, fo, rounding, overflow, shape=(5,))
    except ValueError:
        return      # exact aligned sum would not fit int64: rejected at plan time, fine
    got = plan(a, b, np.empty(5, np.int64))
    assert [int(g) for g in got] == [model_cast(raw_value(p, fa) + raw_value(q, fb), fo, rounding,
                                                overflow) for p, q in zip(a, b)]


@PROP
@given(fmt=formats(), data=st.data())
def test_wrap_add_is_modular_same_format(fmt, data):
    if fmt.word_bits == 64 and fmt.signed:
        return      # the exact sum of two s64 would need 65 bits
    a, b = data.draw(raws(fmt, (8, 8))), data.draw(raws(fmt, (8, 8)))
    got = fx.add(a, fmt, b, fmt, fmt, overflow="wrap")
    for p, q, g in zip(a, b, got):
        assert int(g) == model_overflow(int(p) + int(q), fmt, Overflow.WRAP)
        assert (int(g) - int(p) - int(q)) % (1 << fmt.word_bits) == 0
