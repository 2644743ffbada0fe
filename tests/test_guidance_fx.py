"""firmware_py/guidance/fx.py (integer-only guidance of the fx32 build) against firmware_py/c/guidance_fx.c bit for
bit (compiled here), and against the double guidance (math's sin/cos, reference_at, error_posture, commands) with
explicit bounds; the C cross-compiles for a Cortex-M3 with no floating-point helper; the Python step functions
allocate nothing."""
import ctypes
import math
import re
import shutil
import subprocess
import tracemalloc
from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from firmware_py.fx_words import FX_MAX, FX_MIN, fx_from_double, fx_to_double
from firmware_py.guidance import fx as G
from firmware_py.guidance.path_follower import commands, error_posture, wrap_pi
from firmware_py.guidance.reference import build_segments, reference_at
from firmware_py.params import PARAMS
from firmware_py.targets import c_build, c_layout
from firmware_py.vehicle import fx_formats as F
from firmware_py.vehicle.mission import KIND_WAYPOINTS, thesis_schedule, thesis_waypoints

PI_100 = ("3.141592653589793238462643383279502884197169399375105820974944592307816406286208998628034825342117067")
LSB_UNIT = 2.0**-F.F_UNIT
W32 = hs.integers(FX_MIN, FX_MAX)
ANGLE_W = hs.integers(-G.PI_W, G.PI_W - 1)
I64 = hs.integers(-(2**63), 2**63 - 1)

SHIM = r"""
#include "guidance_fx.h"
void s_sincos_n(const int32_t *a, int n, int32_t *s, int32_t *c) { for (int i = 0; i < n; i++) gfx_sincos(a[i], s + i, c + i); }
int32_t s_wrap(int64_t a) { return gfx_wrap_pi(a); }
int32_t s_hypot(int32_t x, int32_t y) { return gfx_hypot(x, y); }
int s_ref(const int32_t *seg, int n, int32_t t, int32_t *out) { return gfx_reference_at(seg, n, t, out); }
void s_err(const int32_t *a, int32_t *out) { gfx_error_posture(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], out); }
void s_cmd(const int32_t *err, const int32_t *a, int32_t *out)
{ gfx_commands(err, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], out); }
"""
CFLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{c_build.SRC_DIR}"]


def _p(a):
    return a.ctypes.data_as(ctypes.c_void_p)


@pytest.fixture(scope="module")
def c(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    d = tmp_path_factory.mktemp("gfx")
    (d / "shim.c").write_text(SHIM)
    subprocess.run(["gcc", *CFLAGS, "-shared", "-fPIC", str(d / "shim.c"), str(c_build.SRC_DIR / "guidance_fx.c"),
                    "-o", str(d / "shim.so")], check=True)
    lib = ctypes.CDLL(str(d / "shim.so"))
    vp, i32, i64 = ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64
    sig = {"s_sincos_n": (None, [vp, ctypes.c_int, vp, vp]), "s_wrap": (i32, [i64]), "s_hypot": (i32, [i32, i32]),
           "s_ref": (ctypes.c_int, [vp, ctypes.c_int, i32, vp]), "s_err": (None, [vp, vp]),
           "s_cmd": (None, [vp, vp, vp])}
    for name, (res, args) in sig.items():
        getattr(lib, name).restype = res
        getattr(lib, name).argtypes = args
    return lib


def _c_sincos(c, a):
    a = np.ascontiguousarray(a, dtype=np.int32)
    s, co = np.empty_like(a), np.empty_like(a)
    c.s_sincos_n(_p(a), len(a), _p(s), _p(co))
    return s, co


def _c_ref(c, seg_q, n, t_q):
    out = np.zeros(7, np.int32)
    i = c.s_ref(_p(seg_q), n, t_q, _p(out))
    return i, [int(v) for v in out]


def _py_ref(seg_q, n, t_q):
    out = np.zeros(7, np.int64)
    i = G.reference_at_q(seg_q, n, t_q, out)
    return i, [int(v) for v in out]


def test_constants_are_pi_to_the_last_bit():
    getcontext().prec = 90
    pi = Decimal(PI_100)

    def rnd(x):
        return int(x.to_integral_value(rounding="ROUND_HALF_UP"))
    assert G._PIO2_60 == rnd(pi / 2 * 2**60) and G._TWO_OVER_PI_Q30 == rnd(2 / pi * 2**30)
    assert G._TWO_PI_60 == 2 * rnd(pi * 2**60) == G._TWO_PI_HI * 2**32 + G._TWO_PI_LO and 0 <= G._TWO_PI_LO < 2**32
    assert G.PI_W == rnd(pi * 2**28)
    fact = math.factorial
    assert G._SIN_Q33 == tuple(rnd(Decimal((-1) ** k * 2**33) / fact(2 * k + 1)) for k in range(1, 6))
    assert G._COS_Q32 == tuple(rnd(Decimal((-1) ** k * 2**32) / fact(2 * k)) for k in range(1, 7))
    src = (c_build.SRC_DIR / "guidance_fx.c").read_text()
    for name in ("PIO2_60", "TWO_OVER_PI_Q30", "TWO_PI_HI", "TWO_PI_LO"):
        assert f"#define {name} INT64_C({getattr(G, '_' + name)})" in src, name
    assert all(f"#define S{k + 1} INT64_C({v})" in src for k, v in enumerate(G._SIN_Q33))
    assert all(f"#define C{k + 1} INT64_C({v})" in src for k, v in enumerate(G._COS_Q32))
    assert f"#define GFX_PI_W ((int32_t){G.PI_W})" in (c_build.SRC_DIR / "guidance_fx.h").read_text()


def test_layout_carries_the_formats():
    text = c_layout.HEADER.read_text()
    for n in (n for n in F.__all__ if n.startswith("F_")):
        assert f"#define FX_{n} {getattr(F, n)}\n" in text, n
    assert "#define FX_SEG_FRAC_INIT {" + ", ".join(map(str, G.SEG_FRAC)) + "}" in text


def test_sincos_dense_sweep_is_c_and_within_one_lsb(c):
    """The whole int32 angle range (|a| < 8 rad) on a prime stride, plus the quadrant edges k pi/4."""
    edges = [int(round(k * math.pi / 4 * 2**28)) + d for k in range(-10, 11) for d in range(-3, 4)]
    a = np.concatenate([np.arange(FX_MIN, FX_MAX, 65537, dtype=np.int64), edges, [FX_MIN - 1, FX_MAX]])
    s_c, c_c = _c_sincos(c, a)
    worst = 0.0
    for k, ak in enumerate(a.tolist()):
        s, co = G.sincos_q(ak)
        assert (s, co) == (s_c[k], c_c[k]), ak
        x = ak * 2.0**-28                           # exact
        worst = max(worst, abs(s * LSB_UNIT - math.sin(x)), abs(co * LSB_UNIT - math.cos(x)))
    assert worst <= 1.0 * LSB_UNIT, worst / LSB_UNIT


@settings(max_examples=400, deadline=None)
@given(a=hs.integers(-(2**31), 2**31 - 1))
def test_sincos_is_c_and_accurate(c, a):
    s, co = G.sincos_q(a)
    s_c, c_c = _c_sincos(c, [a])
    assert (s, co) == (s_c[0], c_c[0])
    x = a * 2.0**-28
    assert abs(s * LSB_UNIT - math.sin(x)) <= LSB_UNIT and abs(co * LSB_UNIT - math.cos(x)) <= LSB_UNIT
    assert abs(s) <= 2**30 and abs(co) <= 2**30


@settings(max_examples=400, deadline=None)
@given(a=hs.one_of(I64, hs.integers(-(2**40), 2**40), hs.integers(-4 * G.PI_W, 4 * G.PI_W)))
def test_wrap_is_c_exact_and_the_double_one(c, a):
    w = G.wrap_pi_q(a)
    assert w == c.s_wrap(a)
    assert -G.PI_W <= w < G.PI_W
    ac = max(-(2**61), min(2**61, a))
    # exact: w is within half an LSB (plus 2 pi's rounding at 2^-60, times n) of ac - n 2 pi
    getcontext().prec = 60
    two_pi = 2 * Decimal(PI_100) * 2**28
    n = ((Decimal(ac) - w) / two_pi).to_integral_value()
    assert abs(Decimal(ac) - n * two_pi - w) <= Decimal("0.5") + abs(n) * Decimal(2) ** -32
    if abs(a) < 2**40:                  # the double wrap is exact to well below an LSB here
        d = wrap_pi(a * 2.0**-28) - w * 2.0**-28
        d = min(abs(d), abs(abs(d) - 2 * math.pi))      # at the cut: +pi against -pi
        assert d <= 2.0**-28


@settings(max_examples=400, deadline=None)
@given(x=hs.integers(-(2**31), 2**31 - 1), y=hs.integers(-(2**31), 2**31 - 1))
def test_hypot_is_c_and_nearest(c, x, y):
    r = G.hypot_q(x, y)
    assert r == c.s_hypot(x, y)
    v = x * x + y * y
    if r < FX_MAX:
        assert max(0, 2 * r - 1) ** 2 <= 4 * v <= (2 * r + 1) ** 2    # |r - sqrt(v)| <= 1/2, in integers
    else:
        assert 4 * v >= (2 * FX_MAX - 1) ** 2


def test_default_gains_are_represented():
    for name in ("PF_KX", "PF_KY", "PF_KPSI", "PF_KZ"):
        g = next(p for p in PARAMS if p.name == name).default
        assert abs(fx_to_double(fx_from_double(g, F.F_GAIN), F.F_GAIN) - g) <= 1e-6 * g, name


def _missions():
    return [("waypoints", build_segments(KIND_WAYPOINTS, thesis_waypoints())),
            ("schedule", build_segments(1 - KIND_WAYPOINTS, thesis_schedule()))]


@pytest.mark.parametrize("name,seg", _missions())
def test_reference_thesis_missions_c_and_double(c, name, seg):
    """Both thesis missions, 0..300 s and beyond the last segment (and before the first time): C == Python, and
    against the double reference_at on the unquantized table: positions <= 2e-4 ft, heading <= 1e-6 rad (both
    measured ~6e-5 ft, 1.6e-7 rad: the table's rounding, the rate's 3.7e-9 rad/s over a segment), rates to the
    word."""
    n = len(seg)
    seg_q = np.zeros((n + 3, 8), np.int32)
    G.segments_q(seg, n, seg_q)
    ref = np.zeros(7)
    worst_pos = worst_psi = 0.0
    for t in np.arange(-3.0, 420.0, 0.0625):
        t_q = fx_from_double(float(t), F.F_TIME_S)
        got = _py_ref(seg_q, n, t_q)
        assert got == _c_ref(c, seg_q, n, t_q), t
        i, out = got
        assert i == reference_at(seg, n, float(t), ref)
        worst_pos = max(worst_pos, *(abs(fx_to_double(out[k], f) - ref[k])
                                     for k, f in ((0, F.F_POS_FT), (1, F.F_POS_FT), (2, F.F_DEPTH_FT))))
        worst_psi = max(worst_psi, abs(wrap_pi(fx_to_double(out[3], F.F_ANGLE_RAD) - ref[3])))
        for k, f in ((4, F.F_SPEED_FPS), (5, F.F_RATE_RPS), (6, F.F_SPEED_FPS)):
            assert abs(fx_to_double(out[k], f) - ref[k]) <= 2.0**-(f + 1)
    assert worst_pos <= 2e-4 and worst_psi <= 1e-6, (worst_pos, worst_psi)


def _table(rows):
    seg_q = np.array(rows, dtype=np.int32).reshape(-1, 8)
    seg_q[:, 0] = np.sort(seg_q[:, 0])
    return seg_q


ROW = hs.tuples(W32, W32, W32, W32, ANGLE_W, W32, W32, W32)


@settings(max_examples=300, deadline=None)
@given(rows=hs.lists(ROW, min_size=1, max_size=4), t_q=W32)
def test_reference_any_table_is_c(c, rows, t_q):
    seg_q = _table(rows)
    assert _py_ref(seg_q, len(seg_q), t_q) == _c_ref(c, seg_q, len(seg_q), t_q)


@settings(max_examples=300, deadline=None)
@given(u=hs.floats(-10.0, 10.0), r=hs.one_of(hs.floats(-1.0, 1.0), hs.floats(-1e-6, 1e-6), hs.just(0.0)),
       psi=hs.floats(-3.14, 3.14), dt=hs.floats(0.0, 600.0))
def test_reference_arc_is_the_double_arc(c, u, r, psi, dt):
    """One segment, any arc or line: the chord form against reference_at on the same (quantized) values, within
    4 LSB of F_POS_FT + 1e-8 |u dt| (the double u/r form loses ~1e-16 |u/r| itself: kept below that)."""
    row = [0, fx_from_double(10.0, 14), fx_from_double(-20.0, 14), fx_from_double(5.0, 20),
           fx_from_double(psi, 28), fx_from_double(u, 24), fx_from_double(r, 27), fx_from_double(0.25, 24)]
    seg_q = _table([row])
    seg = np.array([[fx_to_double(v, f) for v, f in zip(row, G.SEG_FRAC)]])
    t_q = fx_from_double(dt, F.F_TIME_S)
    i, out = _py_ref(seg_q, 1, t_q)
    assert (i, out) == _c_ref(c, seg_q, 1, t_q)
    ref = np.zeros(7)
    reference_at(seg, 1, fx_to_double(t_q, F.F_TIME_S), ref)
    tol = 4 * 2.0**-14 + 1e-8 * abs(u * dt) + 1e-15 * abs(seg[0, 5] / seg[0, 6] if seg[0, 6] else 0.0)
    assert abs(fx_to_double(out[0], 14) - ref[0]) <= tol and abs(fx_to_double(out[1], 14) - ref[1]) <= tol
    assert abs(fx_to_double(out[2], 20) - ref[2]) <= 2.0**-20
    assert abs(wrap_pi(fx_to_double(out[3], 28) - ref[3])) <= 2.0**-28


def test_segments_q_checks_and_wraps():
    seg = np.array([[0.0, 1.0, 2.0, 3.0, 7.0, 2.0, 0.1, 0.0], [10.0, 1.0, 2.0, 3.0, -math.pi, 2.0, 0.1, 0.0]])
    out = np.zeros((2, 8), np.int32)
    G.segments_q(seg, 2, out)
    assert out[0, 4] == fx_from_double(7.0 - 2 * math.pi, 28) and -G.PI_W <= out[1, 4] < G.PI_W
    assert out[0, 6] == fx_from_double(0.1, F.F_RATE_RPS)
    for j, bad in ((1, 2.0e5), (3, 5000.0), (5, math.nan), (0, -1e9)):
        s = seg.copy()
        s[1, j] = bad
        with pytest.raises(ValueError, match=f"segment 1 column {j}"):
            G.segments_q(s, 2, out)
    with pytest.raises(ValueError, match="cannot hold 3 rows"):
        G.segments_q(seg, 3, out)


POS = hs.integers(-(2**28), 2**28)        # +-16 384 ft: differences stay inside a word
POSTURE = hs.tuples(POS, POS, W32, W32, POS, POS, W32, W32, hs.integers(0, 50 * 2**14))


@settings(max_examples=400, deadline=None)
@given(a=hs.one_of(POSTURE, hs.tuples(*[W32] * 8, hs.integers(0, FX_MAX))))
def test_error_posture_is_c_and_the_double_one(c, a):
    out = np.zeros(4, np.int64)
    G.error_posture_q(*a, out)
    out_c = np.zeros(4, np.int32)
    c.s_err(_p(np.array(a, np.int32)), _p(out_c))
    assert out.tolist() == out_c.tolist()
    if max(abs(a[0]), abs(a[1]), abs(a[4]), abs(a[5]), a[8]) > 2**28:
        return                           # the saturating cases: C == Python only
    x, y, z, psi, rx, ry, rz, rpsi, r0 = (fx_to_double(v, f) for v, f in zip(a, (14, 14, 20, 28, 14, 14, 20, 28, 14)))
    ref = np.zeros(4)
    error_posture(x, y, z, psi, rx, ry, rz, rpsi, r0, ref)
    # the R0 term's rounding, the rotation's rounding (1/2 LSB each), the sine/cosine's 1 LSB of F_UNIT
    tol = 2 * 2.0**-14 + 3 * LSB_UNIT * (abs(rx - x) + abs(ry - y) + 2 * r0)
    assert abs(fx_to_double(int(out[0]), 14) - ref[0]) <= tol and abs(fx_to_double(int(out[1]), 14) - ref[1]) <= tol
    d = abs(fx_to_double(int(out[2]), 28) - ref[2])
    assert min(d, abs(d - 2 * math.pi)) <= 2.0**-28
    assert fx_to_double(int(out[3]), 20) == ref[3] or abs(ref[3]) >= 2**11


GAIN = hs.integers(0, 5 * 2**24)
ERR = hs.tuples(hs.integers(-(2**31) + 1, 2**31 - 1), W32, ANGLE_W, W32)


@settings(max_examples=400, deadline=None)
@given(err=ERR, ref=hs.tuples(hs.integers(-(2**27), 2**27), hs.integers(-(2**26), 2**26), W32),
       gains=hs.tuples(GAIN, GAIN, GAIN, GAIN),
       lim=hs.tuples(hs.integers(-(2**24), 2**24), hs.integers(0, 2**30), hs.integers(0, 2**28), hs.integers(0, 2**30)))
def test_commands_are_c_and_the_double_ones(c, err, ref, gains, lim):
    u_min, u_span, r_max, zd_max = lim
    args = (*ref, *gains, u_min, min(FX_MAX, u_min + u_span), r_max, zd_max)
    out = np.zeros(3, np.int64)
    G.commands_q(err, *args, out)
    out_c = np.zeros(3, np.int32)
    c.s_cmd(_p(np.array(err, np.int32)), _p(np.array(args, np.int32)), _p(out_c))
    assert out.tolist() == out_c.tolist()
    fr = (F.F_SPEED_FPS, F.F_RATE_RPS, F.F_SPEED_FPS, *[F.F_GAIN] * 4, F.F_SPEED_FPS, F.F_SPEED_FPS, F.F_RATE_RPS,
          F.F_SPEED_FPS)
    v = [fx_to_double(q, f) for q, f in zip(args, fr)]
    e = [fx_to_double(q, f) for q, f in zip(err, (14, 14, 28, 20))]
    want = np.zeros(3)
    commands(e, *v, want)
    # each command rounded once (1/2 LSB) plus the sine/cosine's 1 LSB of F_UNIT times u_ref (and K_psi u_ref);
    # a double product rounds too (1e-15 relative of the terms)
    terms = abs(v[0]) * (1 + v[5]) + abs(v[3] * e[0]) + abs(v[0] * v[4] * e[1]) + abs(v[6] * e[3]) + abs(v[1])
    for k, f in enumerate((F.F_SPEED_FPS, F.F_RATE_RPS, F.F_SPEED_FPS)):
        assert abs(fx_to_double(int(out[k]), f) - want[k]) <= 2.0**-(f + 1) + LSB_UNIT * terms + 1e-15 * terms, k


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None,
                    reason="apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm")
def test_c_builds_for_cortex_m3_integer_only(tmp_path):
    obj = tmp_path / "guidance_fx.o"
    subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", *CFLAGS,
                    "-Wdouble-promotion", "-c", str(c_build.SRC_DIR / "guidance_fx.c"), "-o", str(obj)], check=True)
    syms = subprocess.run(["arm-none-eabi-nm", "-u", str(obj)], capture_output=True, text=True,
                          check=True).stdout.split()
    undefined = {s for s in syms if s != "U"}
    assert undefined <= {"__aeabi_ldivmod", "__aeabi_uldivmod"}, undefined   # 64-bit division: integer routines
    src = (c_build.SRC_DIR / "guidance_fx.c").read_text() + (c_build.SRC_DIR / "guidance_fx.h").read_text()
    code = re.sub(r"/\*.*?\*/", " ", src, flags=re.S)          # the code without its comments
    assert not re.search(r"\b(float|double|__int128)\b", code)


def test_step_functions_allocate_nothing():
    seg = _missions()[1][1]
    seg_q = np.zeros((len(seg), 8), np.int32)
    G.segments_q(seg, len(seg), seg_q)
    ref, err, cmd = np.zeros(7, np.int64), np.zeros(4, np.int64), np.zeros(3, np.int64)
    t_words = [fx_from_double(t, F.F_TIME_S) for t in (1.0, 80.0, 100.0, 230.0, 400.0)]

    def tick(t_q):
        G.reference_at_q(seg_q, len(seg), t_q, ref)
        G.error_posture_q(1000, -2000, 3000, 12345678, int(ref[0]), int(ref[1]), int(ref[2]), int(ref[3]), 0, err)
        G.commands_q(err, int(ref[4]), int(ref[5]), int(ref[6]), 8388608, 1677722, 10569646, 8388608, 0,
                     83886080, 40265318, 16777216, cmd)
        G.hypot_q(int(err[0]), int(err[1]))
    for t_q in t_words:                  # warm up (caches of numpy scalars and ints)
        tick(t_q)
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        for _ in range(400):
            for t_q in t_words:
                tick(t_q)
        now, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # one leaked small object a tick would be >= 2000 * 16 bytes; allow tracemalloc's bookkeeping
    assert now - base < 4096, f"net growth {now - base} bytes over 2000 ticks"
