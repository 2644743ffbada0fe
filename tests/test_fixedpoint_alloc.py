"""The out= paths of fixedpoint allocate nothing: tracemalloc over 10 000 calls.

numpy reports its data buffers to tracemalloc, so a per-call array allocation
that is kept would show as growth; the bound (4 KiB over 10 000 calls) is far
below one leaked array or Python object per call.
"""
import tracemalloc

import numpy as np
import pytest

import fixedpoint as fx
from fixedpoint import QFormat
from fixedpoint.kernels import MatVec, RoundSaturate, Terms

N_CALLS = 10_000
q15 = QFormat(True, 16, 15)


def _calls():
    """(name, zero-arg callable) pairs, buffers preallocated here."""
    rng = np.random.default_rng(0)
    n = 32
    xf = rng.uniform(-1.5, 1.5, n)
    a = rng.integers(-32768, 32767, n, endpoint=True).astype(np.int64)
    b = rng.integers(-32768, 32767, n, endpoint=True).astype(np.int64)
    A = rng.integers(-32768, 32767, (8, n), endpoint=True).astype(np.int64)
    w = rng.integers(-2 ** 47, 2 ** 47 - 1, n).astype(np.int64)
    out, out8 = np.empty(n, np.int64), np.empty(8, np.int64)
    fout = np.empty(n)
    cnt = fx.OverflowCounters(["q", "m"])
    cq, cm = cnt.slot("q"), cnt.slot("m")
    f_el = rng.integers(4, 15, n)                   # per-element fraction lengths
    a_acc = a.copy()                                # RoundSaturate overwrites its input (and w)
    plans = {
        "quantize": fx.Quantizer(q15, "nearest", "saturate", (n,)),
        "quantize_wrap": fx.Quantizer(q15, "round", "wrap", (n,)),
        "terms": Terms(f_el, [(f_el, 15, 16, 16), (15, f_el, 16, 16)], 16, (n,)),
        "matvec": MatVec(np.full((8, n), 15), f_el, rng.integers(0, 20, 8), 16, 16, 16),
        "round_sat": RoundSaturate(40, f_el, 16, (n,)),
        "round_sat_left": RoundSaturate(2, f_el, 16, (n,)),
    }
    return [
        ("quantize", lambda: plans["quantize"](xf, out, cq)),
        ("quantize_wrap", lambda: plans["quantize_wrap"](xf, out, cq)),
        ("terms", lambda: plans["terms"]((a, b, b, a), out, cm)),
        ("matvec", lambda: plans["matvec"](A, b, out8, cm)),
        ("round_sat", lambda: plans["round_sat"](w, out, cm)),
        ("round_sat_left", lambda: plans["round_sat_left"](a_acc, out, cm)),
        ("to_float", lambda: fx.to_float(a, q15, out=fout)),
    ]


@pytest.mark.parametrize("name,call", _calls(), ids=lambda v: v if isinstance(v, str) else "")
def test_out_paths_do_not_allocate(name, call):
    for _ in range(50):
        call()                        # warm up: plan caches, numpy ufunc caches
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(N_CALLS):
            call()
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert after - before < 4096, f"{name}: {after - before} bytes retained over {N_CALLS} calls"


def test_tracemalloc_would_see_a_leak():
    """Control: a call that keeps one small array per call is detected by the same bound."""
    kept = []
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(N_CALLS):
            kept.append(np.empty(4, np.int64))
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert after - before > 4096
