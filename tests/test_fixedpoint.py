"""fixedpoint quantization, to_float, formats and counters vs apytypes (bit-exact) and the pure-Python model.

Each test compares fixedpoint's raw int64 results with an independent path:
apytypes' exact arithmetic + ``cast`` (C++ core), or the Fraction/int model in
test_fixedpoint_oracle.py. Tolerance: zero (bit-exact), including overflow counts.
"""
from fractions import Fraction

import numpy as np
import pytest

import fixedpoint as fx
from fixedpoint import Overflow, QFormat, Rounding
from fixedpoint.kernels import RoundSaturate
from test_fixedpoint_oracle import (CASES, OVERFLOWS, ROUNDINGS, apy_cast, apy_from_doubles,
                                    assert_same, edge_raws, model_cast, model_round, quantize,
                                    raw_value)

S, U = True, False


@pytest.fixture(scope="module", autouse=True)
def report_cases():
    yield
    print(f"\n[fixedpoint] element comparisons vs apytypes in this module: {CASES['n']}")


def rng_for(*key):
    return np.random.default_rng(abs(hash(tuple(str(k) for k in key))) % (2 ** 32))


# ---------------------------------------------------------------------------------------
# quantize from float

Q_FORMATS = [QFormat(S, 8, 7), QFormat(S, 8, -2), QFormat(S, 8, 10), QFormat(U, 8, 4),
             QFormat(S, 16, 15), QFormat(S, 16, 12), QFormat(S, 16, 0), QFormat(U, 16, 16),
             QFormat(S, 32, 31), QFormat(S, 32, 16), QFormat(S, 48, 40), QFormat(S, 48, 20),
             QFormat(S, 64, 60), QFormat(S, 64, 0), QFormat(U, 63, 30)]
_QINPUTS = {}


def quantize_inputs(fmt: QFormat):
    """Doubles on the 2**-(f+40) grid: ties of both signs, +-1 lsb, bounds, random, huge."""
    if fmt in _QINPUTS:
        return _QINPUTS[fmt]
    g = fmt.frac_bits + 40
    lsb = fmt.lsb
    eps = 2.0 ** -g
    rng = np.random.default_rng(fmt.word_bits * 1000 + fmt.frac_bits + 7)
    v = [0.0, -0.0, lsb, -lsb, lsb / 2, -lsb / 2, lsb / 2 + eps, -lsb / 2 - eps, lsb / 2 - eps,
         -lsb / 2 + eps, 1.5 * lsb, -1.5 * lsb, 2.5 * lsb, -2.5 * lsb, fmt.max_value,
         fmt.min_value, fmt.max_value + lsb / 2, fmt.min_value - lsb / 2,
         fmt.max_value + lsb, fmt.min_value - lsb, 1e30, -1e30, 3.0, -3.0, 0.5, -0.5]
    # exact ties k + 1/2 at random raw positions (both signs), and near-ties
    k = rng.integers(fmt.min_raw // 2, fmt.max_raw // 2, size=60, endpoint=True).astype(np.float64)
    v += list((k + 0.5) * lsb) + list((k + 0.5) * lsb + eps) + list((k + 0.5) * lsb - eps)
    span = 1.5 * max(abs(fmt.min_value), fmt.max_value)
    v += list(rng.uniform(-span, span, 150))
    v += list(rng.uniform(-8 * lsb, 8 * lsb, 60))
    x = np.array(v, dtype=np.float64)
    x = np.ldexp(np.round(np.ldexp(x, g)), -g)      # snap onto the exact grid
    _QINPUTS[fmt] = (x, apy_from_doubles(x, g))
    return _QINPUTS[fmt]


@pytest.mark.parametrize("fmt", Q_FORMATS, ids=str)
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_quantize_matches_apytypes(fmt, rounding, overflow):
    x, ax = quantize_inputs(fmt)
    c = fx.new_counter()
    got = quantize(x, fmt, rounding, overflow, counter=c)
    assert got.dtype == np.int64
    assert_same(got, apy_cast(ax, fmt, rounding, overflow), f"quantize {fmt} {rounding} {overflow}")
    n_over = sum(1 for v in x if not fmt.min_raw
                 <= model_round(Fraction(float(v)) * Fraction(2) ** fmt.frac_bits, rounding)
                 <= fmt.max_raw)
    assert int(c[0]) == n_over


SPECIAL = [5e-324, -5e-324, 2.2250738585072014e-308, -2.2250738585072014e-308, 1e-300, -1e-300,
           1e308, -1e308, np.nextafter(0.5, 0), -np.nextafter(0.5, 0), np.nextafter(0.5, 1),
           -np.nextafter(0.5, 1), 0.5 - 2.0 ** -54, -(0.5 - 2.0 ** -54), 2.0 ** 52 + 1,
           -(2.0 ** 52 + 1), 2.0 ** 53, 2.0 ** 62 + 2.0 ** 10, -(2.0 ** 63), 2.0 ** 63, 1.0, -1.0]


@pytest.mark.parametrize("fmt", [QFormat(S, 16, 0), QFormat(S, 16, -10), QFormat(S, 16, 15),
                                 QFormat(S, 64, 0), QFormat(S, 64, -1), QFormat(U, 8, -3),
                                 QFormat(S, 32, 200), QFormat(S, 64, 11)], ids=str)
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_quantize_special_doubles_match_model(fmt, rounding, overflow):
    """Subnormals, near-0.5 values and huge doubles vs the exact Fraction model."""
    x = np.array(SPECIAL)
    got = quantize(x, fmt, rounding, overflow)
    exp = [model_cast(Fraction(float(v)), fmt, rounding, overflow) for v in x]
    assert [int(g) for g in got] == exp


@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_quantize_nan_inf(overflow):
    fmt = QFormat(S, 16, 8)
    c = fx.new_counter()
    got = quantize([np.nan, np.inf, -np.inf, 1.0], fmt, "nearest", overflow, counter=c)
    exp_inf = (fmt.max_raw, fmt.min_raw) if overflow is Overflow.SATURATE else (0, 0)
    assert list(got) == [0, exp_inf[0], exp_inf[1], 256]
    assert int(c[0]) == 3


# ---------------------------------------------------------------------------------------
# to_float


@pytest.mark.parametrize("fmt", [QFormat(S, 16, 15), QFormat(S, 32, -4), QFormat(S, 48, 40),
                                 QFormat(S, 64, 60), QFormat(U, 63, 3)], ids=str)
def test_to_float_is_exact_or_correctly_rounded(fmt):
    x = edge_raws(fmt, rng_for("tf", fmt))
    got = fx.to_float(x, fmt)
    assert got.dtype == np.float64
    assert [float(v) for v in got] == [float(raw_value(r, fmt)) for r in x]


# ---------------------------------------------------------------------------------------
# formats, counters

def test_qformat_strings_and_bounds():
    f = QFormat(True, 16, 12)
    assert str(f) == "s16.12" and f.q_notation == "Q3.12" and f.int_bits == 4
    assert (f.min_raw, f.max_raw, f.lsb) == (-32768, 32767, 2.0 ** -12)
    assert QFormat.parse("Q3.12") == f == QFormat.parse("s16.12") == QFormat.from_dict(f.to_dict())
    u = QFormat(False, 16, 12)
    assert str(u) == "u16.12" and u.q_notation == "UQ4.12" and QFormat.parse("UQ4.12") == u
    assert (u.min_raw, u.max_raw) == (0, 65535)
    assert QFormat(True, 8, 10).q_notation == "Q-3.10" and QFormat(True, 8, -2).max_value == 508.0
    for bad in [(True, 7, 0), (True, 65, 0), (False, 64, 0), (True, 16, 600)]:
        with pytest.raises(ValueError):
            QFormat(*bad)
    assert fx.as_rounding("RND_INF") is Rounding.ROUND and fx.as_rounding("Fix") is Rounding.ZERO
    assert fx.as_rounding("Convergent") is Rounding.CONVERGENT
    with pytest.raises(ValueError):
        fx.as_rounding("ceil")


def test_per_signal_counters():
    cnt = fx.OverflowCounters(["u", "theta"])
    q15 = QFormat(S, 16, 15)
    quantize([2.0, -2.0, 0.1], q15, counter=cnt.slot("u"))
    # 2**15 at frac 15 -> frac 15, word 16: one saturation per call
    RoundSaturate(15, 15, 16, (2,))(np.array([32768, 1]), np.empty(2, np.int64), cnt.slot("theta"))
    RoundSaturate(15, 15, 16, (2,))(np.array([-32769, 1]), np.empty(2, np.int64), cnt.slot("theta"))
    assert cnt.as_dict() == {"u": 2, "theta": 2} and cnt.total() == 4 and cnt["u"] == 2
    cnt.reset()
    assert cnt.total() == 0
