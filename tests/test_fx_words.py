"""firmware_py/fx_words.py against firmware_py/c/fw_fx.h (compiled here) and apytypes as the independent
fixed-point oracle; the header cross-compiles for a Cortex-M3 with no floating-point helper."""
import ctypes
import math
import shutil
import struct
import subprocess

import apytypes as apy
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from firmware_py import fx_words as fx
from firmware_py.targets import c_build

SHIM = r"""
#include "fw_fx.h"
int32_t s_sat(int64_t v) { return fx_sat(v); }
int64_t s_rshr(int64_t a, int s) { return fx_rshr(a, s); }
int32_t s_rescale(int32_t q, int a, int b) { return fx_rescale(q, a, b); }
int32_t s_mul(int32_t a, int32_t b, int s) { return fx_mul(a, b, s); }
int64_t s_div(int64_t n, int64_t d) { return fx_div(n, d); }
uint32_t s_isqrt(uint64_t v) { return fx_isqrt64(v); }
uint32_t s_f32(int32_t q, int f) { return fx_to_f32_bits(q, f); }
"""

W32 = hs.integers(fx.FX_MIN, fx.FX_MAX)
I61 = hs.integers(-(2**61) + 1, 2**61 - 1)


@pytest.fixture(scope="module")
def c(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    d = tmp_path_factory.mktemp("fx")
    (d / "shim.c").write_text(SHIM)
    subprocess.run(["gcc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
                    f"-I{c_build.SRC_DIR}", str(d / "shim.c"), "-o", str(d / "shim.so")], check=True)
    lib = ctypes.CDLL(str(d / "shim.so"))
    sig = {"s_sat": (ctypes.c_int32, [ctypes.c_int64]), "s_rshr": (ctypes.c_int64, [ctypes.c_int64, ctypes.c_int]),
           "s_rescale": (ctypes.c_int32, [ctypes.c_int32, ctypes.c_int, ctypes.c_int]),
           "s_mul": (ctypes.c_int32, [ctypes.c_int32, ctypes.c_int32, ctypes.c_int]),
           "s_div": (ctypes.c_int64, [ctypes.c_int64, ctypes.c_int64]),
           "s_isqrt": (ctypes.c_uint32, [ctypes.c_uint64]), "s_f32": (ctypes.c_uint32, [ctypes.c_int32, ctypes.c_int])}
    for name, (res, args) in sig.items():
        getattr(lib, name).restype = res
        getattr(lib, name).argtypes = args
    return lib


@settings(max_examples=400, deadline=None)
@given(a=W32, b=W32, s=hs.integers(0, 70))
def test_mul_is_c_and_the_oracle(c, a, b, s):
    got = fx.fx_mul(a, b, s)
    assert got == c.s_mul(a, b, s)
    # apytypes: the exact product, quantized to nearest ties toward +inf (RND_INF is ties away: not ours; TIES_POS)
    p = apy.APyFixed(a * b if a * b >= 0 else a * b + 2**128, int_bits=128 - s, frac_bits=s)
    q = p.cast(int_bits=128 - s + 1, frac_bits=0, quantization=apy.QuantizationMode.TIES_POS)
    exact = int(q.to_bits())
    exact = exact - 2**(129 - s) if exact >= 2**(128 - s) else exact
    assert got == fx.fx_sat(exact)


@settings(max_examples=300, deadline=None)
@given(q=hs.one_of(W32, hs.just(fx.FX_NAN)), f0=hs.integers(-8, 40), f1=hs.integers(-8, 40))
def test_rescale_is_c(c, q, f0, f1):
    got = fx.fx_rescale(q, f0, f1)
    assert got == c.s_rescale(q, f0, f1)
    if q != fx.FX_NAN:
        exact = q * 2.0**(f1 - f0)
        assert got == fx.fx_sat(math.floor(exact + 0.5)) or abs(exact) > 2**52


@settings(max_examples=300, deadline=None)
@given(n=I61, d=I61)
def test_div_is_c_and_nearest(c, n, d):
    got = fx.fx_div(n, d)
    assert got == c.s_div(n, d)
    if d:
        # nearest, ties toward +inf: got - 1/2 <= n/d < got + 1/2, exactly in integers
        assert 2 * got * abs(d) - abs(d) <= 2 * n * (1 if d > 0 else -1) < 2 * got * abs(d) + abs(d)


@settings(max_examples=300, deadline=None)
@given(a=hs.integers(-(2**63), 2**63 - 1), s=hs.integers(0, 70))
def test_rshr_is_c(c, a, s):
    assert fx.fx_rshr(a, s) == c.s_rshr(a, s)


@settings(max_examples=200, deadline=None)
@given(v=hs.integers(0, 2**64 - 1))
def test_isqrt_is_c(c, v):
    r = c.s_isqrt(v)
    assert r == fx.fx_isqrt64(v) and r * r <= v < (r + 1) ** 2


@settings(max_examples=400, deadline=None)
@given(q=hs.one_of(W32, hs.just(fx.FX_NAN)), f=hs.integers(-62, 62))
def test_f32_bits_are_c_and_ieee(c, q, f):
    got = c.s_f32(q, f)
    assert got == fx.fx_to_f32_bits(q, f)
    if q != fx.FX_NAN:
        assert struct.unpack("<f", struct.pack("<I", got))[0] == float(apy.APyFloat.from_float(
            math.ldexp(q, -f), exp_bits=8, man_bits=23))


def test_saturation_and_nan_sentinel(c):
    assert c.s_sat(2**40) == fx.FX_MAX == fx.fx_sat(2**40)
    assert c.s_sat(-(2**40)) == fx.FX_MIN == fx.fx_sat(-(2**40))
    assert fx.fx_mul(fx.FX_MIN, fx.FX_MIN, 0) == fx.FX_MAX       # never wraps, never reaches FX_NAN
    assert fx.fx_from_double(math.nan, 10) == fx.FX_NAN == fx.fx_from_double(math.inf, 3)
    assert fx.fx_from_double(1e300, 3) == fx.FX_MAX and fx.fx_from_double(-1e300, 3) == fx.FX_MIN
    assert fx.fx_from_double(-2.5, 0) == -2 and fx.fx_from_double(2.5, 0) == 3   # ties toward +inf
    assert math.isnan(fx.fx_to_double(fx.FX_NAN, 4)) and fx.fx_to_double(-3, 1) == -1.5


def _signed(bits: int, width: int) -> int:
    return bits - 2**width if bits >= 2**(width - 1) else bits


@settings(max_examples=300, deadline=None)
@given(x=hs.floats(-1e6, 1e6, allow_nan=False), f=hs.integers(0, 30))
def test_from_double_is_the_oracle(x, f):
    # apytypes holds x exactly enough (60 more fraction bits than kept: a double spans 53), then rounds
    q = apy.APyFixed.from_float(x, int_bits=24, frac_bits=f + 60).cast(
        int_bits=24, frac_bits=f, quantization=apy.QuantizationMode.TIES_POS)
    assert fx.fx_from_double(x, f) == fx.fx_sat(_signed(int(q.to_bits()), 24 + f))


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None,
                    reason="apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm")
def test_header_builds_for_cortex_m3_integer_only(tmp_path):
    (tmp_path / "shim.c").write_text(SHIM)
    subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-O2", "-std=c99",
                    "-Wall", "-Wextra", "-Wdouble-promotion", "-Werror", f"-I{c_build.SRC_DIR}", "-c",
                    str(tmp_path / "shim.c"), "-o", str(tmp_path / "shim.o")], check=True)
    syms = subprocess.run(["arm-none-eabi-nm", "-u", str(tmp_path / "shim.o")], capture_output=True, text=True,
                          check=True).stdout.split()
    undefined = {s for s in syms if s != "U"}
    assert undefined <= {"__aeabi_ldivmod"}, undefined      # the 64-bit division only: an integer routine
