"""fixedpoint vs apytypes (bit-exact) and vs the pure-Python model, every mode.

Each test compares fixedpoint's raw int64 results with an independent path:
apytypes' exact arithmetic + ``cast`` (C++ core), or the Fraction/int model in
test_fixedpoint_oracle.py. Tolerance: zero (bit-exact), including overflow counts.
"""
from fractions import Fraction

import numpy as np
import pytest
from apytypes import APyFixedArray

import fixedpoint as fx
from fixedpoint import Overflow, QFormat, Rounding
from test_fixedpoint_oracle import (CASES, OVERFLOWS, ROUNDINGS, apy_cast, apy_from_doubles,
                                    assert_same, edge_raws, model_cast, model_overflow,
                                    model_round, raw_value, to_apy)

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
    got = fx.quantize(x, fmt, rounding, overflow, counter=c)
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
    got = fx.quantize(x, fmt, rounding, overflow)
    exp = [model_cast(Fraction(float(v)), fmt, rounding, overflow) for v in x]
    assert [int(g) for g in got] == exp


@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_quantize_nan_inf(overflow):
    fmt = QFormat(S, 16, 8)
    c = fx.new_counter()
    got = fx.quantize([np.nan, np.inf, -np.inf, 1.0], fmt, "nearest", overflow, counter=c)
    exp_inf = (fmt.max_raw, fmt.min_raw) if overflow is Overflow.SATURATE else (0, 0)
    assert list(got) == [0, exp_inf[0], exp_inf[1], 256]
    assert int(c[0]) == 3


# ---------------------------------------------------------------------------------------
# requantize and shifts

REQ_PAIRS = [(QFormat(S, 16, 15), QFormat(S, 8, 7)), (QFormat(S, 16, 15), QFormat(S, 16, 12)),
             (QFormat(S, 16, 12), QFormat(S, 16, 15)), (QFormat(S, 32, 31), QFormat(S, 16, 15)),
             (QFormat(S, 32, 16), QFormat(S, 16, 4)), (QFormat(S, 48, 40), QFormat(S, 32, 20)),
             (QFormat(S, 48, 20), QFormat(S, 48, 30)), (QFormat(S, 48, 40), QFormat(S, 16, 2)),
             (QFormat(S, 64, 60), QFormat(S, 32, 28)), (QFormat(S, 64, 0), QFormat(S, 64, 10)),
             (QFormat(S, 64, 10), QFormat(S, 8, -20)), (QFormat(S, 16, 4), QFormat(U, 8, 2)),
             (QFormat(U, 16, 8), QFormat(S, 8, 3)), (QFormat(S, 8, -2), QFormat(S, 16, 6)),
             (QFormat(S, 16, 15), QFormat(S, 16, 15)), (QFormat(S, 64, 3), QFormat(S, 64, 1))]


@pytest.mark.parametrize("pair", REQ_PAIRS, ids=lambda p: f"{p[0]}->{p[1]}")
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_requantize_matches_apytypes(pair, rounding, overflow):
    src, dst = pair
    x = edge_raws(src, rng_for("rq", src, dst))
    c = fx.new_counter()
    got = fx.requantize(x, src, dst, rounding, overflow, counter=c)
    assert_same(got, apy_cast(to_apy(x, src), dst, rounding, overflow), f"requantize {src}->{dst}")
    exp_n = sum(1 for r in x if not dst.min_raw <= model_round(
        raw_value(r, src) * Fraction(2) ** dst.frac_bits, rounding) <= dst.max_raw)
    assert int(c[0]) == exp_n


SHIFTS = [(QFormat(S, 8, 7), 1), (QFormat(S, 8, 3), 5), (QFormat(S, 16, 15), 3),
          (QFormat(S, 16, 0), 15), (QFormat(S, 32, 31), 7), (QFormat(S, 32, 8), 30),
          (QFormat(S, 48, 40), 9), (QFormat(S, 48, 0), 47), (QFormat(S, 64, 20), 13),
          (QFormat(S, 64, 0), 62), (QFormat(U, 16, 8), 4)]


@pytest.mark.parametrize("fmt,k", SHIFTS, ids=lambda v: str(v))
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_shifts_match_apytypes(fmt, k, rounding, overflow):
    x = edge_raws(fmt, rng_for("sh", fmt, k))
    ax = to_apy(x, fmt)
    got_r = fx.shift_right(x, fmt, k, rounding, overflow)
    assert_same(got_r, apy_cast(ax >> k, fmt, rounding, overflow), f"{fmt} >> {k}")
    c = fx.new_counter()
    got_l = fx.shift_left(x, fmt, k, overflow, counter=c)
    assert_same(got_l, apy_cast(ax << k, fmt, Rounding.FLOOR, overflow), f"{fmt} << {k}")
    assert int(c[0]) == sum(1 for r in x if not fmt.min_raw <= (int(r) << k) <= fmt.max_raw)


def test_shift_limits_raise_at_plan_time():
    with pytest.raises(ValueError):
        fx.Shifter(QFormat(S, 16, 0), -63)
    with pytest.raises(ValueError):
        fx.Requantizer(QFormat(S, 16, 100), QFormat(S, 16, 0))


# ---------------------------------------------------------------------------------------
# add / sub

ADD_CASES = [(QFormat(S, 16, 15), QFormat(S, 16, 15), QFormat(S, 16, 15)),
             (QFormat(S, 16, 12), QFormat(S, 16, 15), QFormat(S, 16, 13)),
             (QFormat(S, 32, 31), QFormat(S, 32, 31), QFormat(S, 32, 31)),
             (QFormat(S, 32, 16), QFormat(S, 16, 15), QFormat(S, 32, 20)),
             (QFormat(S, 48, 40), QFormat(S, 48, 40), QFormat(S, 48, 40)),
             (QFormat(S, 48, 30), QFormat(S, 48, 40), QFormat(S, 48, 35)),
             (QFormat(S, 8, 7), QFormat(U, 8, 4), QFormat(S, 8, 5)),
             (QFormat(S, 63, 0), QFormat(S, 63, 0), QFormat(S, 64, 0)),
             (QFormat(S, 16, 8), QFormat(S, 16, 8), QFormat(U, 16, 8))]


@pytest.mark.parametrize("fa,fb,fo", ADD_CASES, ids=str)
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_add_sub_match_apytypes(fa, fb, fo, rounding, overflow):
    rng = rng_for("add", fa, fb, fo)
    a = edge_raws(fa, rng)
    b = np.concatenate([edge_raws(fb, rng, n_random=0), rng.integers(
        fb.min_raw, fb.max_raw, size=a.size, endpoint=True, dtype=np.int64)])[:a.size]
    b = np.concatenate([b[: a.size // 2], b[a.size // 2:][::-1]])
    aa, ab = to_apy(a, fa), to_apy(b, fb)
    c = fx.new_counter()
    got = fx.add(a, fa, b, fb, fo, rounding, overflow, counter=c)
    assert_same(got, apy_cast(aa + ab, fo, rounding, overflow), f"add {fa}+{fb}->{fo}")
    exp_n = sum(1 for p, q in zip(a, b) if not fo.min_raw <= model_round(
        (raw_value(p, fa) + raw_value(q, fb)) * Fraction(2) ** fo.frac_bits, rounding) <= fo.max_raw)
    assert int(c[0]) == exp_n
    got = fx.sub(a, fa, b, fb, fo, rounding, overflow)
    assert_same(got, apy_cast(aa - ab, fo, rounding, overflow), f"sub {fa}-{fb}->{fo}")


def test_add_too_wide_raises_at_plan_time():
    with pytest.raises(ValueError, match="int64"):
        fx.Adder(QFormat(S, 64, 0), QFormat(S, 64, 0), QFormat(S, 64, 0))
    with pytest.raises(ValueError, match="int64"):
        fx.Adder(QFormat(S, 48, 20), QFormat(S, 48, 40), QFormat(S, 48, 30))


# ---------------------------------------------------------------------------------------
# mul

MUL_CASES = [(QFormat(S, 16, 15), QFormat(S, 16, 15), QFormat(S, 16, 15)),
             (QFormat(S, 16, 15), QFormat(S, 16, 15), QFormat(S, 32, 30)),
             (QFormat(S, 16, 12), QFormat(S, 16, 14), QFormat(S, 16, 13)),
             (QFormat(S, 32, 31), QFormat(S, 32, 31), QFormat(S, 32, 31)),
             (QFormat(S, 32, 16), QFormat(S, 16, 8), QFormat(S, 32, 20)),
             (QFormat(S, 48, 40), QFormat(S, 16, 15), QFormat(S, 48, 40)),
             (QFormat(S, 8, 7), QFormat(U, 8, 8), QFormat(S, 8, 7)),
             (QFormat(S, 8, 3), QFormat(S, 8, 3), QFormat(S, 8, -2)),
             (QFormat(S, 8, 4), QFormat(S, 8, 4), QFormat(S, 16, 10)),
             (QFormat(S, 16, 8), QFormat(S, 16, 8), QFormat(U, 16, 8))]


def mul_operands(fa, fb, fo, rng):
    a = edge_raws(fa, rng)
    b = rng.integers(fb.min_raw, fb.max_raw, size=a.size, endpoint=True, dtype=np.int64)
    # exact ties of both signs: odd a times +-2**(d-1) where d = dropped bits
    d = fa.frac_bits + fb.frac_bits - fo.frac_bits
    ta, tb = [], []
    if d > 0:
        t = 1 << (d - 1)
        for odd in (1, 3, 5, -1, -3, -5, 7, -7):
            for tv in (t, -t):
                if fa.min_raw <= odd <= fa.max_raw and fb.min_raw <= tv <= fb.max_raw:
                    ta.append(odd)
                    tb.append(tv)
    ext = [(fa.min_raw, fb.min_raw), (fa.min_raw, fb.max_raw), (fa.max_raw, fb.max_raw),
           (fa.max_raw, fb.min_raw), (fa.min_raw, -1 if fb.signed else 1), (1, 1), (0, fb.min_raw)]
    ea, eb = zip(*ext)
    a = np.concatenate([a, np.array(ta + list(ea), dtype=np.int64)])
    b = np.concatenate([b, np.array(tb + list(eb), dtype=np.int64)])
    return a, b


@pytest.mark.parametrize("fa,fb,fo", MUL_CASES, ids=str)
@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_mul_matches_apytypes(fa, fb, fo, rounding, overflow):
    a, b = mul_operands(fa, fb, fo, rng_for("mul", fa, fb, fo))
    c = fx.new_counter()
    got = fx.mul(a, fa, b, fb, fo, rounding, overflow, counter=c)
    assert_same(got, apy_cast(to_apy(a, fa) * to_apy(b, fb), fo, rounding, overflow),
                f"mul {fa}x{fb}->{fo}")
    exp = [model_cast(raw_value(p, fa) * raw_value(q, fb), fo, rounding, overflow)
           for p, q in zip(a, b)]
    assert [int(v) for v in got] == exp
    exp_n = sum(1 for p, q in zip(a, b) if not fo.min_raw <= model_round(
        raw_value(p, fa) * raw_value(q, fb) * Fraction(2) ** fo.frac_bits, rounding) <= fo.max_raw)
    assert int(c[0]) == exp_n


def test_q15_mul_min_times_min_and_cmsis_floor():
    q15 = QFormat(S, 16, 15)
    got = fx.mul([-32768, -32768, 3, -3], q15, [-32768, 32767, 16384, 16384], q15, q15, "floor")
    # CMSIS arm_mult_q15: (a*b) >> 15 then SSAT 16
    exp = [min(max((a * b) >> 15, -32768), 32767)
           for a, b in zip([-32768, -32768, 3, -3], [-32768, 32767, 16384, 16384])]
    assert list(got) == exp == [32767, -32767, 1, -2]


def test_mul_48x48_raises_at_plan_time():
    with pytest.raises(ValueError, match="int64"):
        fx.Multiplier(QFormat(S, 48, 40), QFormat(S, 48, 40), QFormat(S, 48, 40))
    fx.Multiplier(QFormat(S, 32, 31), QFormat(S, 32, 31), QFormat(S, 32, 31))   # fits: 2**62


# ---------------------------------------------------------------------------------------
# MAC

@pytest.mark.parametrize("rounding", ROUNDINGS)
@pytest.mark.parametrize("overflow", OVERFLOWS)
@pytest.mark.parametrize("fa,fx_,fo,m,n", [
    (QFormat(S, 16, 15), QFormat(S, 16, 15), QFormat(S, 16, 15), 40, 64),
    (QFormat(S, 16, 15), QFormat(S, 16, 15), QFormat(S, 16, 12), 1, 1000),
    (QFormat(S, 32, 31), QFormat(S, 16, 15), QFormat(S, 32, 31), 12, 8),
    (QFormat(S, 16, 10), QFormat(S, 32, 20), QFormat(S, 32, 16), 6, 100),
    (QFormat(S, 48, 40), QFormat(S, 8, 7), QFormat(S, 48, 44), 5, 16)], ids=str)
def test_mac_matches_apytypes(fa, fx_, fo, m, n, rounding, overflow):
    rng = rng_for("mac", fa, fx_, fo, m, n)
    A = rng.integers(fa.min_raw, fa.max_raw, size=(m, n), endpoint=True, dtype=np.int64)
    X = rng.integers(fx_.min_raw, fx_.max_raw, size=n, endpoint=True, dtype=np.int64)
    # worst cases: all-min row against all-min vector (max positive sum), and mixed extremes
    X[: n // 2] = fx_.min_raw
    A[0, :] = fa.min_raw
    if m > 1:
        A[1, :] = fa.max_raw
    if m > 2:
        A[2, :] = 0
        A[2, 0] = 1
    c = fx.new_counter()
    got = fx.mac(A, fa, X, fx_, fo, rounding=rounding, overflow=overflow, counter=c)
    prod = APyFixedArray([[int(v) for v in row] for row in A], int_bits=fa.int_bits,
                         frac_bits=fa.frac_bits) @ to_apy(X, fx_)
    assert_same(got, apy_cast(prod, fo, rounding, overflow), "mac")
    f_acc = fa.frac_bits + fx_.frac_bits
    sums = [sum(int(p) * int(q) for p, q in zip(row, X)) for row in A]
    exp_n = sum(1 for s in sums if not fo.min_raw <= model_round(
        Fraction(s) * Fraction(2) ** (fo.frac_bits - f_acc), rounding) <= fo.max_raw)
    assert int(c[0]) == exp_n
    # dot-product form of the first row
    got1 = fx.mac(A[1 % m], fa, X, fx_, fo, rounding=rounding, overflow=overflow)
    assert int(got1) == int(got[1 % m])


def test_mac_bias_and_accumulator_format():
    q15 = QFormat(S, 16, 15)
    bf = QFormat(S, 32, 20)
    plan = fx.Mac(q15, q15, q15, (3, 1000), (1000,), bias_fmt=bf)
    assert str(plan.acc_fmt) == "s43.30"      # 32-bit product + guard for 1000 terms and the s32.20 bias
    rng = np.random.default_rng(5)
    A = rng.integers(-32768, 32767, size=(3, 1000), endpoint=True, dtype=np.int64)
    X = rng.integers(-32768, 32767, size=1000, endpoint=True, dtype=np.int64)
    B = rng.integers(bf.min_raw, bf.max_raw, size=3, endpoint=True, dtype=np.int64)
    out = np.empty(3, np.int64)
    plan(A, X, out, bias=B)
    exp = apy_cast(APyFixedArray([[int(v) for v in r] for r in A], int_bits=1, frac_bits=15)
                   @ to_apy(X, q15) + to_apy(B, bf), q15, Rounding.NEAREST, Overflow.SATURATE)
    assert_same(out, exp, "mac+bias")
    assert str(fx.Mac(q15, q15, q15, (1000,), (1000,)).acc_fmt) == "s41.30"


def test_mac_guard_bits_policy():
    q31 = QFormat(S, 32, 31)
    with pytest.raises(ValueError, match="accumulator"):
        fx.Mac(q31, q31, q31, (4, 8), (8,))       # 64-bit product + 3 guard > 64
    q15 = QFormat(S, 16, 15)
    with pytest.raises(ValueError, match="guard"):
        fx.Mac(q15, q15, q15, (1, 16), (16,), guard_bits=0)
    # explicit wrap-around accumulator: s32.30 with 0 guard bits, checked with Python ints
    plan = fx.Mac(q15, q15, QFormat(S, 32, 30), (1, 16), (16,), guard_bits=0, acc_wrap=True,
                  rounding="floor", overflow="wrap")
    A = np.full((1, 16), -32768, np.int64)
    X = np.full(16, -32768, np.int64)
    out = np.empty(1, np.int64)
    plan(A, X, out)
    assert int(out[0]) == model_overflow(16 * 2 ** 30, QFormat(S, 32, 30), Overflow.WRAP)


# ---------------------------------------------------------------------------------------
# negate / abs / to_float

NEG_FORMATS = [QFormat(S, 8, 7), QFormat(S, 16, 3), QFormat(S, 32, 31), QFormat(S, 48, 0),
               QFormat(S, 64, 5), QFormat(U, 8, 4)]


@pytest.mark.parametrize("fmt", NEG_FORMATS, ids=str)
@pytest.mark.parametrize("overflow", OVERFLOWS)
def test_negate_abs_match_apytypes(fmt, overflow):
    x = edge_raws(fmt, rng_for("neg", fmt))
    ax = to_apy(x, fmt)
    c = fx.new_counter()
    assert_same(fx.negate(x, fmt, overflow, counter=c), apy_cast(-ax, fmt, Rounding.FLOOR, overflow),
                f"negate {fmt}")
    assert int(c[0]) == sum(1 for r in x if not fmt.min_raw <= -int(r) <= fmt.max_raw)
    assert_same(fx.absolute(x, fmt, overflow), apy_cast(abs(ax), fmt, Rounding.FLOOR, overflow),
                f"abs {fmt}")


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
    fx.quantize([2.0, -2.0, 0.1], q15, counter=cnt.slot("u"))
    fx.add(np.array([32767, 1]), q15, np.array([1, 1]), q15, q15, counter=cnt.slot("theta"))
    fx.add(np.array([32767, 1]), q15, np.array([1, 1]), q15, q15, overflow="wrap",
           counter=cnt.slot("theta"))
    assert cnt.as_dict() == {"u": 2, "theta": 2} and cnt.total() == 4 and cnt["u"] == 2
    cnt.reset()
    assert cnt.total() == 0
