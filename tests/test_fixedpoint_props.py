"""Hypothesis properties of fixedpoint against the exact Python-int/Fraction model.

Deterministic (derandomize=True). Properties of quantization: error bounds per
rounding mode, saturation never leaves the range, wrap equals modular arithmetic.
The kernels' properties (against apytypes) are in test_fixedpoint_kernels.py.
"""
from fractions import Fraction

import numpy as np
from hypothesis import given, settings, strategies as st

import fixedpoint as fx
from fixedpoint import Overflow, QFormat, Rounding
from test_fixedpoint_oracle import model_cast, quantize

PROP = settings(max_examples=150, deadline=None, derandomize=True)


@st.composite
def formats(draw, max_word=64, fracs=(-8, 70)):
    signed = draw(st.booleans())
    w = draw(st.integers(8, max_word if signed else min(max_word, 63)))
    f = draw(st.integers(*fracs))
    return QFormat(signed, w, f)


floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@PROP
@given(fmt=formats(max_word=53), data=st.data(), rounding=st.sampled_from(list(Rounding)))
def test_quantize_error_bound_in_range(fmt, data, rounding):
    """In-range x: |to_float(q(x)) - x| <= lsb/2 (nearest modes) or < lsb (floor/zero)."""
    lo, hi = fmt.min_value, fmt.max_value
    x = np.array(data.draw(st.lists(st.floats(lo, hi), min_size=1, max_size=20)))
    c = fx.new_counter()
    back = fx.to_float(quantize(x, fmt, rounding, counter=c), fmt)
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
    q = quantize(x, fmt, rounding, "saturate")
    assert ((q >= fmt.min_raw) & (q <= fmt.max_raw)).all()
    for v, r in zip(x, q):
        if np.isfinite(v):
            assert int(r) == model_cast(Fraction(float(v)), fmt, rounding, Overflow.SATURATE)


@PROP
@given(fmt=formats(), x=st.lists(floats, min_size=1, max_size=20),
       rounding=st.sampled_from(list(Rounding)))
def test_wrap_quantize_is_modular(fmt, x, rounding):
    q = quantize(np.array(x), fmt, rounding, "wrap")
    for v, r in zip(x, q):
        assert int(r) == model_cast(Fraction(v), fmt, rounding, Overflow.WRAP)
        assert (int(r) - model_cast(Fraction(v), QFormat(True, 64, fmt.frac_bits), rounding,
                                    Overflow.WRAP)) % (1 << fmt.word_bits) == 0
