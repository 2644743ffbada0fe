"""fixedpoint.kernels (the fixed-point targets' per-element kernels) vs apytypes, bit-exact.

The oracle forms every product exactly in apytypes, casts it to the kernel's accumulator fraction
(``RND``: nearest, ties toward +inf), sums exactly, and casts the sum to the output format (``RND``,
``SAT``) through test_fixedpoint_oracle.apy_cast; saturation counts come from the unsaturated sum. When
an element of a plan has more output than accumulator fraction bits, the plan clamps every accumulator
first (see RoundSaturate's notes); the oracle models that clamp in Python ints.
Hypothesis (derandomized) draws word lengths, per-element fraction lengths (so both the right-shift
and the left-shift paths of RoundSaturate run) and raws up to the word bounds; deterministic cases add
the worst-case operands that force the accumulator fraction down (no int64 overflow, ever) and the
broadcast shapes the firmware uses.
"""
import numpy as np
from hypothesis import given, settings, strategies as st

from fixedpoint import Overflow, QFormat, Rounding
from fixedpoint.kernels import GUARD_FRAC, MatVec, RoundSaturate, Terms, word_bounds
from test_fixedpoint_oracle import apy_cast, assert_same, to_apy

PROP = settings(max_examples=120, deadline=None, derandomize=True)
FRACS = st.integers(-8, 40)


def _apy(raw: int, frac: int):
    """One raw integer at fraction ``frac`` as an exact 1-element APyFixedArray."""
    return to_apy([int(raw)], QFormat(True, 64, int(frac)))


def _round_to(value, frac: int) -> int:
    """Raw integer of an exact apytypes value rounded by apytypes (nearest, ties +inf) to ``frac``.

    Every value rounded here lies inside +-2**62 at ``frac``, so the 64-bit cast never clips.
    """
    return int(apy_cast(value, QFormat(True, 64, int(frac)), Rounding.NEAREST, Overflow.SATURATE)[0])


def _finish(acc_raw: int, f_acc: int, f_out: int, w: int, any_l: bool):
    """(output raw, saturated?) of an exact accumulator raw at ``f_acc``: nearest to ``f_out``, saturate at w.

    When any element of the plan shifts left (``any_l``), every accumulator is first clamped to
    ``[-(-lo >> l), hi >> l]`` at its own fraction (``l = max(f_out - f_acc, 0)``), as RoundSaturate
    documents; then rounded and saturated at the word bounds.
    """
    lo, hi = word_bounds(w)
    sat = False
    if any_l:
        l = max(int(f_out) - int(f_acc), 0)
        pre_lo, pre_hi = -(-lo >> l), hi >> l
        sat = not pre_lo <= acc_raw <= pre_hi
        acc_raw = min(max(acc_raw, pre_lo), pre_hi)
    wide = _round_to(_apy(acc_raw, f_acc), f_out)
    return min(max(wide, lo), hi), sat or not lo <= wide <= hi


def _oracle_sum(products, f_acc: int, f_out: int, w: int, any_l: bool):
    """products: exact apytypes values of one element, each rounded to f_acc, summed; (raw, saturated?)."""
    return _finish(sum(_round_to(p, f_acc) for p in products), f_acc, f_out, w, any_l)


def _raws(w: int, n: int):
    lo, hi = word_bounds(w)
    return st.lists(st.integers(lo, hi), min_size=n, max_size=n)


# ---------------------------------------------------------------------------------------- RoundSaturate
@PROP
@given(data=st.data(), w=st.integers(8, 32), n=st.integers(1, 6))
def test_round_saturate_matches_apytypes(data, w, n):
    f_acc = np.array(data.draw(st.lists(FRACS, min_size=n, max_size=n)))
    f_out = np.array([data.draw(st.integers(int(f) - 30, int(f) + 30)) for f in f_acc])
    acc = np.array(data.draw(st.lists(st.integers(-(1 << 62) + 1, (1 << 62) - 1), min_size=n, max_size=n)),
                   np.int64)
    any_l = bool((f_out > f_acc).any())
    exp = [_finish(int(a), fa, fo, w, any_l) for a, fa, fo in zip(acc, f_acc, f_out)]
    c = np.zeros(1, np.int64)
    plan = RoundSaturate(f_acc, f_out, w, (n,))
    assert plan.any_l == any_l
    out = plan(acc.copy(), np.empty(n, np.int64), c)
    assert_same(out, [e[0] for e in exp], "RoundSaturate")
    assert int(c[0]) == sum(e[1] for e in exp)


# ---------------------------------------------------------------------------------------- Terms
@st.composite
def terms_case(draw):
    w, n, k = draw(st.integers(8, 32)), draw(st.integers(1, 4)), draw(st.integers(1, 3))
    f_out = draw(st.lists(FRACS, min_size=n, max_size=n))
    terms, ops = [], []
    for _ in range(k):
        wa, wb = draw(st.integers(2, 32)), draw(st.integers(2, 32))
        fa, fb = (draw(st.lists(FRACS, min_size=n, max_size=n)) for _ in range(2))
        terms.append((np.array(fa), np.array(fb), wa, wb))
        ops += [np.array(draw(_raws(wa, n)), np.int64), np.array(draw(_raws(wb, n)), np.int64)]
    return w, n, np.array(f_out), terms, ops


def _check_terms(w, shape, f_out, terms, ops):
    plan = Terms(f_out, terms, w, shape)
    c = np.zeros(1, np.int64)
    out = plan(tuple(ops), np.empty(shape, np.int64), c)
    fo = np.broadcast_to(f_out, shape)
    exp, n_sat = [], 0
    for idx in np.ndindex(*shape):
        prods = []
        for t, (fa, fb, _, _) in enumerate(terms):
            a, b = np.broadcast_to(ops[2 * t], shape)[idx], np.broadcast_to(ops[2 * t + 1], shape)[idx]
            prods.append(_apy(a, np.broadcast_to(fa, shape)[idx]) * _apy(b, np.broadcast_to(fb, shape)[idx]))
        raw, sat = _oracle_sum(prods, plan.f_acc[idx], fo[idx], w, plan.fin.any_l)
        exp.append(raw)
        n_sat += sat
    assert_same(out, exp, "Terms")
    assert int(c[0]) == n_sat
    assert (plan.f_acc <= fo + GUARD_FRAC).all()


@PROP
@given(case=terms_case())
def test_terms_match_apytypes(case):
    w, n, f_out, terms, ops = case
    _check_terms(w, (n,), f_out, terms, ops)


def test_terms_broadcast_and_worst_case():
    """The firmware's (npar, npar) broadcast (T update) and min*min operands that force f_acc down."""
    rng = np.random.default_rng(5)
    w, m = 32, 3
    f_T = rng.integers(20, 30, (m, m))
    f_g, f_phi = rng.integers(10, 20, m), rng.integers(10, 20, m)
    terms = [(rng.integers(25, 31, (m, m)), f_T, w, w), (f_g[:, None], f_phi[None, :], w, w)]
    lo, hi = word_bounds(w)
    ops = [rng.integers(lo, hi, (m, m), endpoint=True), rng.integers(lo, hi, (m, m), endpoint=True),
           rng.integers(lo, hi, (m, 1), endpoint=True), rng.integers(lo, hi, (1, m), endpoint=True)]
    _check_terms(w, (m, m), f_T, terms, ops)
    # worst case: three s32 x s32 terms of min*min at equal fractions: f_acc must drop below f_out
    terms = [(np.zeros(2, int), np.zeros(2, int), 32, 32)] * 3
    ops = [np.full(2, lo, np.int64)] * 6
    _check_terms(32, (2,), np.zeros(2, int), terms, ops)
    assert (Terms(np.zeros(2, int), terms, 32, (2,)).f_acc < 0).all()
    # constant-one operand (word 2, frac 0), as the Euler update theta + c1 * d uses
    _check_terms(16, (2,), np.array([12, 3]), [(np.array([12, 3]), 0, 16, 2), (np.array([14, 9]), 7, 16, 16)],
                 [np.array([32767, -32768]), np.ones(2, np.int64), np.array([-32768, 1234]), np.array([-32768, 99])])


# ---------------------------------------------------------------------------------------- MatVec
@st.composite
def matvec_case(draw):
    m, n = draw(st.integers(1, 4)), draw(st.integers(1, 6))
    w_a, w_x, w = draw(st.integers(8, 32)), draw(st.integers(8, 32)), draw(st.integers(8, 32))
    f_a = np.array([draw(st.lists(FRACS, min_size=n, max_size=n)) for _ in range(m)])
    f_x = np.array(draw(st.lists(FRACS, min_size=n, max_size=n)))
    f_out = np.array(draw(st.lists(FRACS, min_size=m, max_size=m)))
    a = np.array([draw(_raws(w_a, n)) for _ in range(m)], np.int64)
    x = np.array(draw(_raws(w_x, n)), np.int64)
    return f_a, f_x, f_out, w_a, w_x, w, a, x


def _check_matvec(f_a, f_x, f_out, w_a, w_x, w, a, x):
    m, n = a.shape
    plan = MatVec(f_a, f_x, f_out, w_a, w_x, w)
    c = np.zeros(1, np.int64)
    out = plan(a, x, np.empty(m, np.int64), c)
    exp = [_oracle_sum([_apy(a[i, j], f_a[i, j]) * _apy(x[j], f_x[j]) for j in range(n)], plan.f_acc[i],
                       f_out[i], w, plan.fin.any_l) for i in range(m)]
    assert_same(out, [e[0] for e in exp], "MatVec")
    assert int(c[0]) == sum(e[1] for e in exp)


@PROP
@given(case=matvec_case())
def test_matvec_matches_apytypes(case):
    _check_matvec(*case)


def test_matvec_worst_case_never_overflows_int64():
    """64 columns of s32 min*min (and min*max) products: the row accumulators lower f_acc, stay exact."""
    m, n = 2, 64
    lo, hi = word_bounds(32)
    a = np.full((m, n), lo, np.int64)
    x = np.full(n, lo, np.int64)
    a[1, :] = hi                                    # row 1: min * max, the most negative products
    f_a, f_x, f_out = np.zeros((m, n), int), np.zeros(n, int), np.array([0, 5])
    assert (MatVec(f_a, f_x, f_out, 32, 32, 32).f_acc < 0).all()
    _check_matvec(f_a, f_x, f_out, 32, 32, 32, a, x)
    _check_matvec(f_a + 40, f_x + 3, f_out + 50, 32, 32, 32, a, x)
