"""The f32 channel in single precision only: C (channel_f32.c) and Python (the f32 target) give the same bits.

Independent paths: the C channel compiled by gcc (host) and by arm-none-eabi-gcc for a Cortex-M4F, whose object
must call no soft-double helper (``__aeabi_d*`` in ``arm-none-eabi-nm``); the Python f32 channel (numpy float32
scalars and arrays) against the C one through ctypes on random bounded inputs, bad values included.
"""
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from firmware_py.dac import channel as dac_channel
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.targets import c_build, channel_module
from hil_bridge.scenarios.missions import build_mission, mission_params

INSTALL = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
#: the Cortex-M4F build of the brief (hard-float ABI, single-precision FPU, no FMA contraction)
M4F_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2", "-std=c99",
             "-ffp-contract=off", "-Wdouble-promotion", "-Wfloat-conversion", "-Werror")
SRC = c_build.SRC_DIR / "channel_f32.c"
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="c-f32 needs gcc")


@pytest.fixture(scope="module")
def images():
    vim = build_vehicle_image(mission_params(), build_mission("waypoints"), 0.1, target="f64", models=THESIS_MODELS)
    return vim.channels


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None,
                    reason=f"the Cortex-M4F cross build needs the ARM toolchain: {INSTALL}")
def test_m4f_object_calls_no_soft_double_helper(tmp_path):
    obj = tmp_path / "channel_f32.o"
    r = subprocess.run(["arm-none-eabi-gcc", *M4F_FLAGS, "-I", str(c_build.SRC_DIR), "-c", str(SRC), "-o", str(obj)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr                  # -Wdouble-promotion -Werror: no promotion to double
    syms = subprocess.run(["arm-none-eabi-nm", str(obj)], capture_output=True, text=True, timeout=60).stdout
    assert "cf32_step" in syms and "cf32_reset" in syms
    assert "__aeabi_d" not in syms, [s for s in syms.splitlines() if "__aeabi_d" in s]
    # the square root is the FPU's instruction (the libm call left is errno's path for a NaN, never taken)
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", str(obj)], capture_output=True, text=True, timeout=60)
    if dis.returncode == 0:
        assert "vsqrt.f32" in dis.stdout


@needs_gcc
def test_host_build_has_no_double_either(tmp_path):
    r = subprocess.run(["gcc", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Wdouble-promotion",
                        "-Wfloat-conversion", "-Werror", "-I", str(c_build.SRC_DIR), "-c", str(SRC),
                        "-o", str(tmp_path / "c.o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    code = re.sub(r"/\*.*?\*/", "", SRC.read_text(), flags=re.S)
    assert not re.search(r"\bdouble\b", code)
    literals = re.finditer(r"(?<![\w.])(?:\d+\.\d*|\.\d+|\d+(?=[eE]))(?:[eE][+-]?\d+)?([fF]?)", code)
    doubles = [m[0] for m in literals if not m[1]]
    assert not doubles, doubles                           # every floating literal is a float (1.0f)


#: inputs: bounded values, plus the bad ones (NaN, inf, what rounds to a float32 inf, the largest that does not)
_BAD = (math.nan, math.inf, -math.inf, dac_channel.F32_INF_AT, -1e39,
        float(np.nextafter(dac_channel.F32_INF_AT, 0.0)))
_TICK = st.tuples(st.floats(-8.0, 8.0, allow_nan=False), st.floats(-8.0, 8.0, allow_nan=False), st.booleans())


def _fields(s):
    return (s.u, s.u_raw, s.x, s.y_model, s.track_err, s.y_prev, s.v_prev, int(s.sat), int(s.faults),
            int(s.tick), int(s.input_rejects), int(s.output_rejects), int(s.gp_bound_hits), int(s.sat_freezes),
            int(s.adapt_ticks), int(bool(s.first)))


def _same(a, b):
    return all((x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


@needs_gcc
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ch=st.sampled_from(("course", "depth", "surge")), ticks=st.lists(_TICK, min_size=1, max_size=120),
       bad=st.lists(st.tuples(st.integers(0, 119), st.sampled_from(_BAD), st.booleans()), max_size=4),
       writes=st.lists(st.tuples(st.integers(0, 119), st.floats(-3.0, 3.0, allow_nan=False)), max_size=3))
def test_python_f32_and_c_f32_give_the_same_bits(images, ch, ticks, bad, writes):
    py, cm = channel_module("f32"), channel_module("c-f32")
    ci = images[ch]
    sp, sc = py.init(build_target_image(ci, "f32")), cm.init(build_target_image(ci, "c-f32"))
    assert sp.single and type(sp._u) is np.float32
    bad = {k: (val, on_y) for k, val, on_y in bad}
    writes = dict(writes)
    for k, (y, v, adapt) in enumerate(ticks):
        if k in bad:
            val, on_y = bad[k]
            y, v = (val, v) if on_y else (y, val)
        if ch == "surge":
            y, v = y + 2.0 if math.isfinite(y) else y, abs(v) if math.isfinite(v) else v
        a, b = py.step(sp, y, v, adapt), cm.step(sc, y, v, adapt)
        assert np.float32(a) == a and (a == b or (math.isnan(a) and math.isnan(b))), (k, a, b)
        assert np.array_equal(sp.theta, sc.theta, equal_nan=True), k
        assert _same(_fields(sp), _fields(sc)), (k, _fields(sp), _fields(sc))
        if k in writes:                      # the shell's bumpless transfer writes u: both round it to float32
            sp.u = sc.u = writes[k]
            sp.u_raw = sc.u_raw = writes[k]
            assert sp.u == sc.u == float(np.float32(writes[k]))
    assert np.array_equal(sp.tc_hi, sc.arrays["tc_hi"], equal_nan=True) and np.array_equal(sp.tc_lo, sc.arrays["tc_lo"], equal_nan=True)


@needs_gcc
def test_input_that_rounds_to_inf_is_rejected_by_both(images):
    py, cm = channel_module("f32"), channel_module("c-f32")
    ci = images["depth"]
    sp, sc = py.init(ci), cm.init(ci)
    for s, mod in ((sp, py), (sc, cm)):
        mod.step(s, 0.1, 0.2, True)
        mod.step(s, dac_channel.F32_INF_AT, 0.2, True)         # rounds to +inf in float32: rejected
        mod.step(s, 0.1, -dac_channel.F32_INF_AT, True)
        assert s.input_rejects == 2 and s.faults == mod.FAULT_INPUT and s.tick == 1
        mod.step(s, float(np.nextafter(dac_channel.F32_INF_AT, 0.0)), 0.2, True)   # FLT_MAX: finite, accepted
        assert s.input_rejects == 2 and s.tick == 2
    assert _same(_fields(sp), _fields(sc)) and np.array_equal(sp.theta, sc.theta, equal_nan=True)
