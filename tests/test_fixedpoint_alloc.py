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

N_CALLS = 10_000
q15, s32, s48 = QFormat(True, 16, 15), QFormat(True, 32, 20), QFormat(True, 48, 40)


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
    plans = {
        "quantize": fx.Quantizer(q15, "nearest", "saturate", (n,)),
        "quantize_wrap": fx.Quantizer(q15, "round", "wrap", (n,)),
        "mul": fx.Multiplier(q15, q15, q15, "convergent", "saturate", (n,)),
        "add": fx.Adder(q15, s32, q15, "nearest", "saturate", (n,)),
        "mac": fx.Mac(q15, q15, q15, (8, n), (n,), rounding="nearest"),
        "shift48": fx.Shifter(s48, -7, "round", "saturate", (n,)),
        "requant48": fx.Requantizer(s48, q15, "zero", "wrap", (n,)),
        "negate": fx.Negator(q15, "saturate", (n,)),
    }
    return [
        ("quantize", lambda: plans["quantize"](xf, out, cq)),
        ("quantize_wrap", lambda: plans["quantize_wrap"](xf, out, cq)),
        ("mul", lambda: plans["mul"](a, b, out, cm)),
        ("add", lambda: plans["add"](a, b, out, cm)),
        ("mac", lambda: plans["mac"](A, b, out8, cm)),
        ("shift48", lambda: plans["shift48"](w, out, cm)),
        ("requant48", lambda: plans["requant48"](w, out, cm)),
        ("negate", lambda: plans["negate"](a, out, cm)),
        ("to_float", lambda: fx.to_float(a, q15, out=fout)),
        ("fn_quantize", lambda: fx.quantize(xf, q15, "nearest", "saturate", out=out, counter=cq)),
        ("fn_mul", lambda: fx.mul(a, q15, b, q15, q15, "nearest", "saturate", out=out, counter=cm)),
        ("fn_add", lambda: fx.add(a, q15, b, q15, q15, "floor", "wrap", out=out, counter=cm)),
        ("fn_mac", lambda: fx.mac(A, q15, b, q15, q15, out=out8, counter=cm)),
        ("fn_shift", lambda: fx.shift_right(a, q15, 3, "convergent", out=out)),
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
