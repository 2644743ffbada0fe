"""fx32 on a 32-bit MCU: the implicit Hopfield step's LDL' solve in int64 (no __int128), C and Python the same.

Independent paths: the int64-clamped solve of :mod:`firmware_py.targets.fixed` against the exact (unbounded
Python int) solve it replaced (``_exact_implicit`` below, the previous implementation: the two must agree
wherever no int64 clamp is counted); its saturating helpers against apytypes; the C build
(``channel_fx32.c``) against the Python target bit for bit on plans crafted so that the int64 rails are
reached (solve-internal formats shifted, T and C at the word rails); the C source cross-compiled for a
Cortex-M3 with no FPU.
"""
import dataclasses
import pathlib
import re
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hst

from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_channel_image
from firmware_py.params import ParamTable
from firmware_py.targets import c_build, channel_module, fixed, record
from fixedpoint import Overflow, QFormat, Rounding
from fixedpoint.kernels import GUARD_FRAC
from test_fixedpoint_oracle import apy_cast, to_apy

C_DIR = pathlib.Path(fixed.__file__).resolve().parents[1] / "c"
INSTALL = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
M3_FLAGS = ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-O2", "-std=c99", "-ffp-contract=off", "-Wall",
            "-Wextra", "-Werror"]
I64_LO, I64_HI = -(1 << 63), (1 << 63) - 1
#: the formats only the implicit solve uses (shifting them changes nothing else in the channel)
SOLVE_FORMATS = ("M", "E", "L", "D", "b", "z", "yd")
PROP = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="c-fx32 needs gcc")


# ------------------------------------------------------------------------------------------------- images
def _images(name="depth", ticks=400):
    """(fx32, c-fx32) TargetImages of a vehicle channel (implicit, 1 sub-step), ranges from a record run."""
    img = build_channel_image(ParamTable(), name, THESIS_MODELS[name], 0.1)
    t = np.arange(ticks) * 0.1
    ys = 0.05 * np.sin(0.3 * t) + 0.02 * np.sin(1.7 * t)
    vs = 0.04 * np.sign(np.sin(0.05 * t) + 1e-12)
    rst = record.init(build_target_image(img, "record", capacity=ticks + 10))
    for y, v in zip(ys, vs):
        record.step(rst, float(y), float(v), True)
    logs = record.signals(rst)
    return build_target_image(img, "fx32", ranges=logs), build_target_image(img, "c-fx32", ranges=logs)


@pytest.fixture(scope="module")
def depth_images():
    return _images("depth")


def _shifted(timg, deltas):
    """The image with the solve-internal formats shifted by ``deltas`` ({name: int array or int})."""
    frac = dict(timg.frac)
    for k, d in deltas.items():
        frac[k] = np.asarray(frac[k], np.int64) + np.asarray(d, np.int64)
    return dataclasses.replace(timg, frac=frac)


# ------------------------------------------------------------------------- the exact solve it replaced
def _exact_implicit(st) -> None:
    """The previous fixed.py solve: the same operations in unbounded Python ints (no int64 clamp)."""
    g = GUARD_FRAC

    def rnd(a, s):
        return (a + (1 << (s - 1))) >> s if s > 0 else a << -s

    def sat(v, name):
        if not st.lo_w <= v <= st.hi_w:
            st.overflow.counts[st._ci[name]] += 1
        return min(max(v, st.lo_w), st.hi_w)

    n, ta = st.npar, st.tc_aug
    fM, fE, fL, fD, fT, fC = st.fM, st.fE, st.fL, st.fD, st.fT, st.fC
    hl, fhl = st.hl_raw, st.hl_frac
    M, E, L, D = st.Mi, st.Ei, st.Li, st.Di
    for i in range(n):
        for j in range(i + 1):
            fo = fM[i][j]
            acc = rnd(-hl * int(ta[i, j]), fhl + fT[i][j] - fo - g) + ((1 << (fo + g)) if i == j else 0)
            M[i][j] = sat(rnd(acc, g), "M")
    for j in range(n):
        acc = rnd(M[j][j], fM[j][j] - fD[j] - g)
        for k in range(j):
            acc -= rnd(L[j][k] * E[j][k], fL[j][k] + fE[j][k] - fD[j] - g)
        dj = sat(rnd(acc, g), "D")
        if dj <= 0:
            st.overflow.counts[st._ci["D"]] += 1
            dj = 1
        D[j] = dj
        for i in range(j + 1, n):
            acc = rnd(M[i][j], fM[i][j] - fE[i][j] - g)
            for k in range(j):
                acc -= rnd(L[i][k] * E[j][k], fL[i][k] + fE[j][k] - fE[i][j] - g)
            E[i][j] = sat(rnd(acc, g), "E")
            num = rnd(E[i][j], fE[i][j] - fD[j] - fL[i][j])
            L[i][j] = sat((2 * num + dj) // (2 * dj), "L")
    th, x = st.theta_raw, st.xi
    fth, fb, fz, fyd = st.fth, st.fb, st.fz, st.fyd
    for _ in range(st.substeps):
        for i in range(n):
            bi = sat(rnd(rnd(int(th[i]), fth[i] - fb[i] - g) + rnd(hl * int(ta[i, n]), fhl + fC[i] - fb[i] - g), g),
                     "b")
            acc = rnd(bi, fb[i] - fz[i] - g)
            for k in range(i):
                acc -= rnd(L[i][k] * x[k], fL[i][k] + fz[k] - fz[i] - g)
            x[i] = sat(rnd(acc, g), "z")
        for i in range(n):
            num = rnd(x[i], fz[i] - fD[i] - fyd[i])
            x[i] = sat((2 * num + D[i]) // (2 * D[i]), "yd")
        for i in range(n - 1, -1, -1):
            acc = rnd(x[i], fyd[i] - fth[i] - g)
            for k in range(i + 1, n):
                acc -= rnd(L[k][i] * x[k], fL[k][i] + fth[k] - fth[i] - g)
            x[i] = sat(rnd(acc, g), "theta")
        for i in range(n):
            th[i] = x[i]


# ------------------------------------------------------------------------------------------ strategies
def _word_near_rails(w=32):
    lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
    return hst.one_of(hst.integers(hi - 4096, hi), hst.integers(lo, lo + 4096), hst.integers(lo, hi))


@hst.composite
def _plans(draw, npar=3):
    """Shifts of the solve-internal formats (most plans then reach the int64 rails), T, C and theta raws."""
    deltas = {}
    top = draw(hst.sampled_from([2, 8, 20, 40]))     # small shifts: mostly exact; large: clamps
    for k in SOLVE_FORMATS:
        shape = (npar, npar) if k in ("M", "E", "L") else (npar,)
        deltas[k] = np.array(draw(hst.lists(hst.integers(-6, top), min_size=int(np.prod(shape)),
                                            max_size=int(np.prod(shape))))).reshape(shape)
    words = hst.lists(_word_near_rails(), min_size=npar * (npar + 1), max_size=npar * (npar + 1))
    tc = np.array(draw(words), np.int64).reshape(npar, npar + 1)
    th = np.array(draw(hst.lists(_word_near_rails(), min_size=npar, max_size=npar)), np.int64)
    return deltas, tc, th


def _load(st, tc, th):
    st.tc_aug[...] = tc
    st.theta_raw[...] = th


# ------------------------------------------------------------------------------------------------ tests
def test_channel_fx32_source_is_integer_only_c():
    src = (C_DIR / "channel_fx32.c").read_text()
    code = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
    assert "int64_t" in code
    assert not re.search(r"__int128|\bi128\b|long\s+double|\bfloat\b|\bdouble\b", code)


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason=INSTALL)
def test_channel_fx32_cross_compiles_for_cortex_m3(tmp_path):
    """arm-none-eabi-gcc for a Cortex-M3 (no FPU), -Werror: builds; the object needs no 128-bit helper, no libm
    and no soft-float or soft-double helper at all (its interface is words: cfx_step_q)."""
    obj = tmp_path / "channel_fx32.o"
    r = subprocess.run(["arm-none-eabi-gcc", *M3_FLAGS, "-c", str(C_DIR / "channel_fx32.c"), "-o", str(obj)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    nm = subprocess.run(["arm-none-eabi-nm", "-u", str(obj)], capture_output=True, text=True, timeout=60)
    undef = set(nm.stdout.split()) - {"U"}
    assert not any("ti3" in s or "int128" in s for s in undef), undef      # __multi3, __divti3 ...: none
    assert "__aeabi_ldivmod" in undef                                      # the 64-bit division (pivots)
    # integer only: no libm, no float helper (the word interface; 64-bit integer division only)
    assert not {"floor", "ldexp"} & undef, undef
    assert not [u for u in undef if re.fullmatch(r"__aeabi_(d\w*|f\w*|[uil]\w*2[df])", u)], undef


@settings(max_examples=300, deadline=None, derandomize=True)
@given(a=hst.integers(I64_LO, I64_HI), s=hst.integers(-70, 70), b=hst.integers(I64_LO, I64_HI),
       d=hst.integers(1, (1 << 31) - 1))
def test_int64_helpers_match_apytypes(a, s, b, d):
    """_r64: a 2^-s nearest (ties +inf), saturated to s64.0; _c64(a + b): s65.0 -> s64.0 saturating;
    _div: floor((2 num + d) / (2 d)) with 2 num + d saturated to s64.0. Each saturation counted once."""
    from types import SimpleNamespace
    st = SimpleNamespace(overflow=SimpleNamespace(counts=np.zeros(1, np.int64)), ovf64=0)
    s64 = QFormat(True, 64, 0)
    want = int(apy_cast(to_apy([a], QFormat(True, 64, s)), s64, Rounding.NEAREST, Overflow.SATURATE)[0])
    assert fixed._r64(st, a, s, 0) == want
    clamped = not I64_LO <= (a << -s if s <= 0 else 0) <= I64_HI
    assert st.ovf64 == int(clamped) == st.overflow.counts[0]
    sum_apy = to_apy([a], s64) + to_apy([b], s64)
    want = int(apy_cast(sum_apy, s64, Rounding.NEAREST, Overflow.SATURATE)[0])
    n0 = st.ovf64
    assert fixed._c64(st, a + b, 0) == want
    assert st.ovf64 - n0 == int(want != a + b)
    two = int(apy_cast(to_apy([a], s64) + to_apy([a], s64), s64, Rounding.NEAREST, Overflow.SATURATE)[0])
    num = int(apy_cast(to_apy([two], s64) + to_apy([d], s64), s64, Rounding.NEAREST, Overflow.SATURATE)[0])
    assert fixed._div(st, a, d, 0) == num // (2 * d)
    if abs(a) < (1 << 61):
        assert fixed._div(st, a, d, 0) == (2 * a + d) // (2 * d)      # no clamp: round(a / d), ties up


def test_mission_channel_plans_are_proved_int64_safe():
    """The vehicle channels' fx32 plans: every int64 intermediate bounded below 2**63 at design time (the
    clamps cannot act for any input); a plan with the yd format 40 bits finer is not."""
    for name in ("course", "depth", "surge"):
        tp, _ = _images(name, 200)
        st = fixed.init(tp)
        assert st.int64_proved, (name, st.int64_worst.bit_length(), st.int64_worst_at)
        assert st.int64_worst.bit_length() <= 63
        bad = fixed.init(_shifted(tp, {"yd": 40}))
        assert not bad.int64_proved and bad.int64_worst_at == "yd"


@PROP
@given(plan=_plans())
def test_int64_solve_is_the_exact_solve_unless_a_clamp_is_counted(depth_images, plan):
    """Python: the int64 solve equals the exact solve wherever no clamp is counted; a clamp is counted
    (ovf64 and the quantity's counter), and the words stay inside their rails (never a wrap)."""
    deltas, tc, th = plan
    timg = _shifted(depth_images[0], deltas)
    a, b = fixed.init(timg), fixed.init(timg)
    _load(a, tc, th)
    _load(b, tc, th)
    fixed._implicit(a)
    _exact_implicit(b)
    for k in ("Mi", "Ei", "Li", "Di", "xi"):
        for x in np.ravel(np.array(getattr(a, k), dtype=object)):
            assert a.lo_w <= x <= a.hi_w, k
    if a.ovf64 == 0:
        assert a.Mi == b.Mi and a.Ei == b.Ei and a.Li == b.Li and a.Di == b.Di and a.xi == b.xi
        assert np.array_equal(a.theta_raw, b.theta_raw)
        assert np.array_equal(a.overflow.counts, b.overflow.counts)
    else:
        assert a.overflow.total() >= a.ovf64 > 0


@needs_gcc
@PROP
@given(plan=_plans(), y=hst.floats(-0.5, 0.5), v=hst.floats(-0.5, 0.5), ticks=hst.integers(1, 3))
def test_c_fx32_equals_python_fx32_at_the_int64_rails(depth_images, plan, y, v, ticks):
    """C and Python bit for bit (every raw array, the LDL' factors, all counters, ovf64) on crafted plans
    with T, C and theta near the word rails."""
    deltas, tc, th = plan
    tp, tc_img = (_shifted(t, deltas) for t in depth_images)
    sp, sc = fixed.init(tp), channel_module("c-fx32").init(tc_img)
    cm = channel_module("c-fx32")
    npar = sp.npar
    sp.t_mat[...] = tc[:, :npar]
    sp.c_vec[...] = tc[:, npar]
    sc.raw["t_mat"][...] = tc[:, :npar]
    sc.raw["c_vec"][...] = tc[:, npar]
    sp.theta_raw[...] = th
    sc.raw["theta_raw"][...] = th
    for k in range(ticks):
        assert fixed.step(sp, y, v, True) == cm.step(sc, y, v, True), k
        assert np.array_equal(sp.theta_raw, sc.raw["theta_raw"]) and np.array_equal(sp.tc_aug, sc.raw["tc_aug"])
        assert np.array_equal(sp.overflow.counts, sc.overflow.counts), k
        assert sp.ovf64 == sc.ovf64 and sc.ovf_total == int(sp.overflow.counts.sum())
        assert list(sc.raw["Di"]) == sp.Di
        for name in ("Mi", "Ei", "Li"):
            c, mat = sc.raw[name], getattr(sp, name)
            assert all(int(c[i, j]) == mat[i][j] for i in range(npar) for j in range(i + 1)), name


@needs_gcc
def test_an_int64_clamp_is_counted_not_wrapped(depth_images):
    """yd format 40 bits finer: z / D's numerator z 2^(fz - fD - fyd) leaves int64 for every z != 0. C and
    Python clamp it (counted in ovf64 and 'yd'), yd saturates at the word with z's sign, and the words equal
    the exact solve's (a wrap would not); every other counter equals the exact solve's."""
    tp, tc_img = (_shifted(t, {"yd": 40}) for t in depth_images)
    a, b = fixed.init(tp), fixed.init(tp)
    npar = a.npar
    rng = np.random.default_rng(7)
    tc = rng.integers(-(1 << 31), 1 << 31, (npar, npar + 1))
    th = rng.integers(-(1 << 31), 1 << 31, npar)
    _load(a, tc, th)
    _load(b, tc, th)
    fixed._implicit(a)
    _exact_implicit(b)
    yd = a._ci["yd"]
    assert a.ovf64 > 0 and a.overflow.counts[yd] - b.overflow.counts[yd] == a.ovf64
    assert np.array_equal(a.theta_raw, b.theta_raw) and a.Li == b.Li and a.Di == b.Di
    other = np.arange(len(a.overflow.counts)) != yd
    assert np.array_equal(a.overflow.counts[other], b.overflow.counts[other])
    # the C build on the same plan, through its step
    sp, sc = fixed.init(tp), channel_module("c-fx32").init(tc_img)
    for s in (sp, sc.raw):
        (s.t_mat if s is sp else s["t_mat"])[...] = tc[:, :npar]
        (s.c_vec if s is sp else s["c_vec"])[...] = tc[:, npar]
        (s.theta_raw if s is sp else s["theta_raw"])[...] = th
    cm = channel_module("c-fx32")
    for _ in range(3):
        assert fixed.step(sp, 0.01, 0.02) == cm.step(sc, 0.01, 0.02)
    assert sc.ovf64 == sp.ovf64 > 0 and np.array_equal(sp.overflow.counts, sc.overflow.counts)
    assert np.array_equal(sp.theta_raw, sc.raw["theta_raw"])


@needs_gcc
def test_c_fx32_stores_32_bit_words(depth_images):
    """The words live in an int32 buffer (the views the tests read are int32), the plans in int64; an image
    whose coefficient does not fit 32 bits is refused at init with a clear error, never truncated."""
    _, tc_img = depth_images
    cm = channel_module("c-fx32")
    sc = cm.init(tc_img)
    assert sc.words.dtype == np.int32 and sc.buf.dtype == np.int64
    assert all(v.dtype == np.int32 for v in sc.raw.values())
    raw, frac = tc_img.consts["Ay"]
    big = np.array(raw, np.int64).copy()
    big.flat[0] = 1 << 40
    bad = dataclasses.replace(tc_img, consts={**tc_img.consts, "Ay": (big, frac)})
    with pytest.raises(ValueError, match="32-bit words.*AY"):
        cm.init(bad)


_ANY_DOUBLE = hst.one_of(hst.floats(allow_nan=False, allow_infinity=False), hst.floats(-1e3, 1e3),
                         hst.integers(-(1 << 40), 1 << 40).map(lambda k: ("tie", k)))


def _value(x, frac):
    """A drawn double, or ("tie", k): (k + 1/2) 2**-frac, exactly half an LSB of the format (a rounding tie)."""
    return float(np.ldexp(x[1] + 0.5, -int(frac))) if isinstance(x, tuple) else x


@needs_gcc
@settings(max_examples=150, deadline=None, derandomize=True)
@given(y=_ANY_DOUBLE, v=_ANY_DOUBLE, u=hst.one_of(_ANY_DOUBLE, hst.sampled_from([np.nan, np.inf, -np.inf, -0.0])))
def test_c_integer_quantizer_equals_fixedpoint_quantizer(depth_images, y, v, u):
    """The C quantizer works on the IEEE bits with integer operations: for every finite y, v (subnormals, ties,
    beyond the word) and any applied u (NaN, inf included) the raws and counters equal fixedpoint.Quantizer's."""
    F = depth_images[0].frac
    y, v, u = _value(y, F["y"][0]), _value(v, F["v"][0]), _value(u, F["u"][0])
    tp, tc_img = depth_images
    sp, sc = fixed.init(tp), channel_module("c-fx32").init(tc_img)
    sp.u = sc.u = u
    assert fixed.step(sp, y, v) == channel_module("c-fx32").step(sc, y, v)
    assert sp.y_prev[0] == sc.raw["y_prev"][0] and sp.v_prev[0] == sc.raw["v_prev"][0]
    assert sp.zu[sp.nf] == sc.raw["zu"][sp.nf]                      # the quantized applied u
    assert np.array_equal(sp.overflow.counts, sc.overflow.counts)
    assert np.array_equal(sp.theta_raw, sc.raw["theta_raw"])


# ------------------------------------------------------------------- the C helpers themselves, via a harness
_HARNESS = r"""
#include "channel_fx32.c"
int64_t h_r64(cfx_state *st, int64_t a, int64_t s) { return r64(st, a, s, 0); }
int64_t h_add(cfx_state *st, int64_t a, int64_t b) { return add64(st, a, b, 0); }
int64_t h_sub(cfx_state *st, int64_t a, int64_t b) { return sub64(st, a, b, 0); }
int64_t h_div(cfx_state *st, int64_t a, int64_t d) { return div64(st, a, d, 0); }
"""


@pytest.fixture(scope="module")
def c_helpers(tmp_path_factory):
    """channel_fx32.c's static int64 helpers compiled into a harness library (the product's flags)."""
    import ctypes
    from firmware_py.targets.c_layout import FxChannelState
    d = tmp_path_factory.mktemp("fxh")
    (d / "h.c").write_text(_HARNESS)
    so = d / "h.so"
    r = subprocess.run([shutil.which("gcc"), *c_build.CFLAGS, "-Wall", "-Werror", "-I", str(C_DIR), str(d / "h.c"),
                        "-o", str(so)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    for f in ("h_r64", "h_add", "h_sub", "h_div"):
        getattr(lib, f).restype = ctypes.c_int64
        getattr(lib, f).argtypes = [ctypes.POINTER(FxChannelState), ctypes.c_int64, ctypes.c_int64]
    st = FxChannelState()
    counts = np.zeros(1, np.int64)
    st.p_ovf = counts.ctypes.data
    return lib, st, counts


@needs_gcc
@settings(max_examples=400, deadline=None, derandomize=True)
@given(a=hst.one_of(hst.integers(I64_LO, I64_HI), hst.sampled_from([I64_LO, I64_HI, -1, 0, 1])),
       b=hst.one_of(hst.integers(I64_LO, I64_HI), hst.sampled_from([I64_LO, I64_HI, -1, 0, 1])),
       s=hst.integers(-70, 70), d=hst.integers(1, (1 << 31) - 1))
def test_c_int64_helpers_equal_the_python_helpers(c_helpers, a, b, s, d):
    """r64, add64, sub64, div64 of channel_fx32.c against fixed.py's _r64, _c64, _div (which apytypes checks
    above): the same values and the same clamp counts, at and beyond the int64 rails."""
    from types import SimpleNamespace
    lib, cst, counts = c_helpers
    py = SimpleNamespace(overflow=SimpleNamespace(counts=np.zeros(1, np.int64)), ovf64=0)
    counts[0] = 0
    cst.ovf64 = 0
    assert lib.h_r64(cst, a, s) == fixed._r64(py, a, s, 0)
    assert lib.h_add(cst, a, b) == fixed._c64(py, a + b, 0)
    assert lib.h_sub(cst, a, b) == fixed._c64(py, a - b, 0)
    assert lib.h_div(cst, a, d) == fixed._div(py, a, d, 0)
    assert cst.ovf64 == py.ovf64 == counts[0] == py.overflow.counts[0]


@needs_gcc
def test_c_int64_helpers_at_every_pair_of_rails(c_helpers):
    """Every pair of values at or next to the rails (where an off-by-one in a bound shows)."""
    rails = [I64_LO, I64_LO + 1, -(1 << 62), -2, -1, 0, 1, 2, 1 << 62, I64_HI - 1, I64_HI]
    for a in rails:
        for b in rails:
            for s in (-64, -63, -62, -1, 0, 1, 62, 63, 64):
                test_c_int64_helpers_equal_the_python_helpers.hypothesis.inner_test(c_helpers, a, b, s, (1 << 31) - 1)
                test_c_int64_helpers_equal_the_python_helpers.hypothesis.inner_test(c_helpers, a, b, s, 1)
