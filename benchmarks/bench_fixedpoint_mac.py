"""Benchmark: saturating q15 multiply-accumulate, fixedpoint vs apytypes vs fxpmath.

Two workloads on 1e6 elements, all three libraries measured in the same run:

* ``elementwise``: y[i] = sat_q15(round_conv(acc[i] + a[i] * b[i])) with a, b in q15
  (s16.15), acc in s40.30 (exact 32-bit product + 8 guard bits), result s16.15,
  convergent rounding (fxpmath has no ties-to-+inf mode, so all use ties-to-even).
  This is the per-sample filter/state MAC of the firmware step.
* ``dot``: one dot product of length 1e6 into an exact accumulator (32-bit product
  + the fewest guard bits for 1e6 worst-case terms: s51.30), saturated to q15.

Timed: the arithmetic only, on operands already in each library's type (best of
several repeats). fxpmath's elementwise path is slow, so it runs on 1e5 elements
and its time is scaled x10 (``fxpmath_scaled_from`` says so). Results are checked
bit-exact against apytypes (and fxpmath on its subset). Prints one JSON object.

Run: ``python benchmarks/bench_fixedpoint_mac.py``
"""
import json
import platform
import sys
import time

import numpy as np

import fixedpoint as fx
from fixedpoint import QFormat

N = 1_000_000
N_FXP = 100_000
REPEATS = 7


def best_ms(fn, repeats=REPEATS):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main():
    import apytypes
    import fxpmath
    from apytypes import APyFixedArray, OverflowMode, QuantizationMode
    from fxpmath import Fxp

    t_start = time.perf_counter()
    rng = np.random.default_rng(12345)
    q15, acc_f = QFormat(True, 16, 15), QFormat(True, 40, 30)
    a = rng.integers(-32768, 32767, N, endpoint=True, dtype=np.int64)
    b = rng.integers(-32768, 32767, N, endpoint=True, dtype=np.int64)
    c = rng.integers(-(2 ** 28), 2 ** 28, N, dtype=np.int64)      # accumulator contents, s40.30 (+-0.25)
    a[:4] = b[:4] = -32768                                          # (-1)*(-1) saturates

    # ---------------- elementwise: fixedpoint (plans, preallocated buffers)
    mul = fx.Multiplier(q15, q15, acc_f, "convergent", "saturate", (N,))   # exact, no rounding
    addq = fx.Adder(acc_f, acc_f, q15, "convergent", "saturate", (N,))
    prod, ours = np.empty(N, np.int64), np.empty(N, np.int64)
    cnt = fx.new_counter()

    def ours_elem():
        mul(a, b, prod)
        addq(c, prod, ours, cnt)

    t_ours = best_ms(ours_elem)

    # ---------------- elementwise: apytypes
    A_, B_ = APyFixedArray(a, int_bits=1, frac_bits=15), APyFixedArray(b, int_bits=1, frac_bits=15)
    C_ = APyFixedArray(c, int_bits=10, frac_bits=30)
    res = {}

    def apy_elem():
        res["y"] = (C_ + A_ * B_).cast(int_bits=1, frac_bits=15,
                                       quantization=QuantizationMode.RND_CONV,
                                       overflow=OverflowMode.SAT)

    t_apy = best_ms(apy_elem)
    apy_y = res["y"].to_bits(numpy=True).astype(np.int64)
    apy_y = np.where(apy_y >= 2 ** 15, apy_y - 2 ** 16, apy_y)

    # ---------------- elementwise: fxpmath on N_FXP elements
    cfg = dict(rounding="around", overflow="saturate")
    fa = Fxp(a[:N_FXP] * 2.0 ** -15, True, 16, 15, **cfg)
    fb = Fxp(b[:N_FXP] * 2.0 ** -15, True, 16, 15, **cfg)
    fc = Fxp(c[:N_FXP] * 2.0 ** -30, True, 40, 30, **cfg)

    def fxp_elem():
        y = Fxp(None, True, 16, 15, **cfg)
        y.equal(fc + fa * fb)
        res["f"] = y

    t_fxp_sub = best_ms(fxp_elem, repeats=3)
    fxp_y = np.asarray(res["f"].val, dtype=np.int64).ravel()

    # ---------------- dot: all three
    mac = fx.Mac(q15, q15, q15, (N,), (N,), rounding="convergent")
    dout = np.empty((), np.int64)
    t_ours_dot = best_ms(lambda: mac(a, b, dout, cnt))

    def apy_dot():
        res["d"] = (A_ @ B_).cast(int_bits=1, frac_bits=15, quantization=QuantizationMode.RND_CONV,
                                  overflow=OverflowMode.SAT)

    t_apy_dot = best_ms(apy_dot)
    fa_full = Fxp(a * 2.0 ** -15, True, 16, 15, **cfg)
    fb_full = Fxp(b * 2.0 ** -15, True, 16, 15, **cfg)

    def fxp_dot():
        y = Fxp(None, True, 16, 15, **cfg)
        y.equal(fxpmath.functions.dot(fa_full, fb_full))
        res["fd"] = y

    t_fxp_dot = best_ms(fxp_dot, repeats=3)

    apy_d = int(np.asarray(res["d"].to_bits(), dtype=object).ravel()[0])
    apy_d = apy_d - 2 ** 16 if apy_d >= 2 ** 15 else apy_d
    fxp_d = int(np.asarray(res["fd"].val).ravel()[0])

    t_fxp = t_fxp_sub * (N / N_FXP)
    out = {
        "benchmark": "fixedpoint saturating q15 MAC",
        "elements": N,
        "elementwise": {
            "formats": {"a": "s16.15", "b": "s16.15", "acc": "s40.30 (32-bit product + 8 guard)",
                        "out": "s16.15"},
            "rounding": "convergent (ties to even)", "overflow": "saturate",
            "fixedpoint_ms": round(t_ours, 3),
            "apytypes_ms": round(t_apy, 3),
            "fxpmath_ms": round(t_fxp, 1),
            "fxpmath_scaled_from": {"elements": N_FXP, "measured_ms": round(t_fxp_sub, 2),
                                    "scale": N / N_FXP},
            "ratio_fxpmath_over_fixedpoint": round(t_fxp / t_ours, 1),
            "ratio_apytypes_over_fixedpoint": round(t_apy / t_ours, 2),
            "bit_exact_vs_apytypes": bool(np.array_equal(ours, apy_y)),
            "bit_exact_vs_fxpmath_subset": bool(np.array_equal(ours[:N_FXP], fxp_y)),
            "saturated_elements": int(np.count_nonzero(np.abs(ours) == 32767)
                                      + np.count_nonzero(ours == -32768)),
        },
        "dot": {
            "formats": {"a": "s16.15", "b": "s16.15", "acc": str(mac.acc_fmt), "out": "s16.15"},
            "fixedpoint_ms": round(t_ours_dot, 3),
            "apytypes_ms": round(t_apy_dot, 3),
            "fxpmath_ms": round(t_fxp_dot, 3),
            "ratio_fxpmath_over_fixedpoint": round(t_fxp_dot / t_ours_dot, 2),
            "ratio_apytypes_over_fixedpoint": round(t_apy_dot / t_ours_dot, 2),
            "bit_exact_vs_apytypes": int(dout) == apy_d,
            "bit_exact_vs_fxpmath": int(dout) == fxp_d,
            "note": "fxpmath.functions.dot runs numpy dot on raw ints (sizing='optimal'), "
                    "so all three are near numpy's int64 dot speed",
        },
        "timing": f"best of {REPEATS} (fxpmath: best of 3), arithmetic only, operands pre-built",
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "apytypes": apytypes.__version__, "fxpmath": fxpmath.__version__},
        "machine": platform.machine(),
        "run_time_s": None,
    }
    out["run_time_s"] = round(time.perf_counter() - t_start, 1)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
