"""Benchmark: the fixed-point targets' kernels (fixedpoint.kernels) vs apytypes, q15 multiply-accumulate.

Two workloads on 1e6 elements, both libraries measured in the same run, the same arithmetic as the fx
targets run per tick (exact int64 products, nearest rounding ties toward +inf, saturation at the word):

* ``elementwise``: y[i] = sat_q15(round(c[i] + a[i] * b[i])), a, b in q15 (s16.15), c in s32.30 (the
  product's format), by a two-term :class:`fixedpoint.kernels.Terms` (c times a constant one); apytypes
  ``(c + a * b).cast(RND, SAT)``.
* ``dot``: one row of length 1e6 by :class:`fixedpoint.kernels.MatVec` into q15; apytypes ``a @ b``
  cast the same way.

Timed: the arithmetic only, on operands already in each library's type (best of several repeats);
results checked bit-exact against apytypes. Prints one JSON object.

Run: ``python benchmarks/bench_fixedpoint_kernels.py``
"""
import json
import platform
import sys
import time

import numpy as np

from fixedpoint.kernels import MatVec, Terms

N = 1_000_000
REPEATS = 7


def best_ms(fn, repeats=REPEATS):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _apy_q15(arr):
    bits = arr.to_bits(numpy=True).astype(np.int64)
    return np.where(bits >= 2 ** 15, bits - 2 ** 16, bits)


def main():
    import apytypes
    from apytypes import APyFixedArray, OverflowMode, QuantizationMode

    t_start = time.perf_counter()
    rng = np.random.default_rng(12345)
    a = rng.integers(-32768, 32767, N, endpoint=True, dtype=np.int64)
    b = rng.integers(-32768, 32767, N, endpoint=True, dtype=np.int64)
    c = rng.integers(-(2 ** 28), 2 ** 28, N, dtype=np.int64)      # s32.30 contents (+-0.25)
    a[:4] = b[:4] = -32768                                          # (-1)*(-1) saturates
    one = np.ones(N, np.int64)
    cast = dict(int_bits=1, frac_bits=15, quantization=QuantizationMode.RND, overflow=OverflowMode.SAT)

    # ---------------- elementwise
    mac = Terms(15, [(30, 0, 32, 2), (15, 15, 16, 16)], 16, (N,))
    ours, cnt = np.empty(N, np.int64), np.zeros(1, np.int64)
    t_ours = best_ms(lambda: mac((c, one, a, b), ours, cnt))
    A_, B_ = APyFixedArray(a, int_bits=1, frac_bits=15), APyFixedArray(b, int_bits=1, frac_bits=15)
    C_ = APyFixedArray(c, int_bits=2, frac_bits=30)
    res = {}

    def apy_elem():
        res["y"] = (C_ + A_ * B_).cast(**cast)

    t_apy = best_ms(apy_elem)

    # ---------------- dot
    dot = MatVec(np.full((1, N), 15), np.full(N, 15), [15], 16, 16, 16)
    a2, dout = a.reshape(1, N), np.empty(1, np.int64)
    t_ours_dot = best_ms(lambda: dot(a2, b, dout, cnt))

    def apy_dot():
        res["d"] = (A_ @ B_).cast(**cast)

    t_apy_dot = best_ms(apy_dot)
    apy_d = int(np.asarray(res["d"].to_bits(), dtype=object).ravel()[0])
    apy_d = apy_d - 2 ** 16 if apy_d >= 2 ** 15 else apy_d

    out = {
        "benchmark": "fixedpoint.kernels saturating q15 MAC",
        "elements": N,
        "elementwise": {
            "formats": {"a": "s16.15", "b": "s16.15", "c": "s32.30", "acc frac": int(mac.f_acc[0]),
                        "out": "s16.15"},
            "rounding": "nearest (ties toward +inf)", "overflow": "saturate",
            "fixedpoint_ms": round(t_ours, 3),
            "apytypes_ms": round(t_apy, 3),
            "ratio_apytypes_over_fixedpoint": round(t_apy / t_ours, 2),
            "bit_exact_vs_apytypes": bool(np.array_equal(ours, _apy_q15(res["y"]))),
            "saturated_elements": int(np.count_nonzero(ours == 32767) + np.count_nonzero(ours == -32768)),
        },
        "dot": {
            "formats": {"a": "s16.15", "b": "s16.15", "acc frac": int(dot.f_acc[0]), "out": "s16.15"},
            "fixedpoint_ms": round(t_ours_dot, 3),
            "apytypes_ms": round(t_apy_dot, 3),
            "ratio_apytypes_over_fixedpoint": round(t_apy_dot / t_ours_dot, 2),
            "bit_exact_vs_apytypes": int(dout[0]) == apy_d,
        },
        "timing": f"best of {REPEATS}, arithmetic only, operands pre-built",
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "apytypes": apytypes.__version__},
        "machine": platform.machine(),
        "run_time_s": None,
    }
    out["run_time_s"] = round(time.perf_counter() - t_start, 1)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
