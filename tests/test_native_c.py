"""The c-f32 target (C step code via ctypes) against the Python f32 target and the f64 reference.

Independent paths: the C channel of firmware_py/c/channel_f32.c vs firmware_py.dac.channel in float32 with the
double-word T, C (the f32 target), fed the same inputs (y from a closed-loop f64 drive of each vehicle channel's
first-order model, references with saturation episodes); the vehicle on c-f32 vs on f64 on the waypoint mission.
"""
import dataclasses
import math
import sys
import tracemalloc

import numpy as np
import pytest

from firmware_py import vehicle
from firmware_py.design import build_image
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.targets import c_build, channel_module, get_target
from hil_bridge.scenarios.missions import build_mission, mission_params

pytestmark = pytest.mark.skipif(c_build.shutil.which("gcc") is None, reason="c-f32 needs gcc")

#: reference levels per channel: a square wave between them, x1.8 over ticks 500..650 (saturation episodes)
REF = {"course": (-0.1, 0.1), "depth": (-0.3, 0.3), "surge": (1.5, 2.5)}
TICKS = 800


@pytest.fixture(scope="module")
def vehicle_image():
    return build_vehicle_image(mission_params(), build_mission("waypoints"), 0.1, target="f64", models=THESIS_MODELS)


def _closed_loop_inputs(ci, ch, n=TICKS):
    """y, v of the f64 channel flying its own first-order model b/(s + a) (ZOH), with a small disturbance."""
    f64 = channel_module("f64")
    vlo, vhi = REF[ch]
    b, a = ci.spec.model_num[0], ci.spec.model_den[1]
    e = math.exp(-a * ci.spec.ts_s)
    g = (1.0 - e) * b / a
    st = f64.init(ci)
    y = vlo if ch == "surge" else 0.0
    ys, vs = np.zeros(n), np.zeros(n)
    for k in range(n):
        v = vlo if (k // 100) % 2 == 0 else vhi
        if 500 <= k < 650:
            v *= 1.8
        u = f64.step(st, y, v, True)
        ys[k], vs[k] = y, v
        y = e * y + g * u + 0.002 * math.sin(1.7 * k)
    return ys, vs


def _drive(mod, st, ys, vs):
    us = np.zeros(len(ys))
    th = np.zeros((len(ys), len(st.theta)))
    sat = np.zeros(len(ys), np.int64)
    for k in range(len(ys)):
        us[k] = mod.step(st, float(ys[k]), float(vs[k]), True)
        th[k] = st.theta
        sat[k] = st.sat
    return us, th, sat


def _numpy_f32_matvec_is_plain():
    """True if numpy's float32 2x2 matmul and length-2 dot round each product and sum (no FMA) here: then the
    Python f32 target is reproducible operation by operation and the C code must match it bit for bit."""
    rng = np.random.default_rng(5)
    a = rng.standard_normal((500, 2, 2)).astype(np.float32)
    x = rng.standard_normal((500, 2)).astype(np.float32)
    out = np.zeros(2, np.float32)
    for k in range(500):
        np.matmul(a[k], x[k], out=out)
        plain = a[k][:, 0] * x[k][0] + a[k][:, 1] * x[k][1]          # float32 elementwise: one rounding each
        if not np.array_equal(out, plain) or np.float32(a[k][0] @ x[k]) != plain[0]:
            return False
    return True


def _sat_freeze(ci):
    return build_image(dataclasses.replace(ci.spec, sat_freeze=True))


@pytest.mark.parametrize("ch, freeze", [("course", False), ("depth", False), ("surge", False), ("depth", True)])
def test_c_f32_matches_python_f32(vehicle_image, ch, freeze):
    ci = vehicle_image.channels[ch]
    if freeze:
        ci = _sat_freeze(ci)
    ys, vs = _closed_loop_inputs(vehicle_image.channels[ch], ch)
    py, cm = channel_module("f32"), channel_module("c-f32")
    sp = py.init(build_target_image(ci, "f32"))
    sc = cm.init(build_target_image(ci, "c-f32"))
    u_py, th_py, sat_py = _drive(py, sp, ys, vs)
    u_c, th_c, sat_c = _drive(cm, sc, ys, vs)
    # the drive has saturation episodes (and on surge g_p bound hits; with freeze, frozen ticks)
    assert 20 < np.count_nonzero(sat_py) < TICKS - 100, np.count_nonzero(sat_py)
    if ch == "surge":
        assert sp.gp_bound_hits > 0
    if freeze:
        assert sp.sat_freezes > 0
    span = ci.spec.u_max - ci.spec.u_min
    assert np.max(np.abs(u_c - u_py)) <= 1e-3 * span, np.max(np.abs(u_c - u_py))
    rel = np.max(np.linalg.norm(th_c - th_py, axis=1) / np.linalg.norm(th_py, axis=1))
    assert rel <= 1e-3, rel
    for name in ("gp_bound_hits", "sat_freezes", "adapt_ticks", "tick", "faults", "input_rejects", "output_rejects"):
        assert getattr(sc, name) == getattr(sp, name), name
    assert sc.theta.dtype == np.float32 and sc.overflow.total() == 0
    if _numpy_f32_matvec_is_plain():
        # measured on the dev machine: bit-exact on all three channels (u, theta, T, C hi and lo words, y_model)
        assert np.array_equal(u_c, u_py)
        assert np.array_equal(th_c, th_py)
        assert np.array_equal(sat_c, sat_py)
        assert np.array_equal(sc.arrays["tc_hi"], sp.tc_hi) and np.array_equal(sc.arrays["tc_lo"], sp.tc_lo)
        assert sc.y_model == sp.y_model and sc.track_err == sp.track_err and sc.u_raw == sp.u_raw and sc.x == sp.x


def test_reset_repeats_the_run(vehicle_image):
    ci = vehicle_image.channels["surge"]
    ys, vs = _closed_loop_inputs(ci, "surge", 300)
    cm = channel_module("c-f32")
    st = cm.init(ci)
    u1, th1, _ = _drive(cm, st, ys, vs)
    cm.reset(st)
    assert st.tick == 0 and st.gp_bound_hits == 0 and st.first == 1
    u_min32 = float(np.float32(ci.spec.u_min))             # the C limits are float members
    assert st.u == st.u_raw == (0.0 if ci.spec.u_min <= 0.0 <= ci.spec.u_max else u_min32)
    assert np.array_equal(st.theta, np.asarray(ci.theta0, np.float32))
    u2, th2, _ = _drive(cm, st, ys, vs)
    assert np.array_equal(u1, u2) and np.array_equal(th1, th2)


def test_bad_input_counted_output_held(vehicle_image):
    ci = vehicle_image.channels["depth"]
    py, cm = channel_module("f32"), channel_module("c-f32")
    sp, sc = py.init(ci), cm.init(ci)
    ys, vs = _closed_loop_inputs(ci, "depth", 50)
    bad = {10: (math.nan, 0.1), 11: (0.1, math.inf), 30: (-math.inf, math.nan)}
    for k in range(50):
        y, v = bad.get(k, (float(ys[k]), float(vs[k])))
        u_prev = sc.u
        a = cm.step(sc, y, v, True)
        b = py.step(sp, y, v, True)
        assert math.isfinite(a) and abs(a - b) <= 1e-6
        if k in bad:
            assert a == u_prev
    assert sc.input_rejects == sp.input_rejects == 3
    assert sc.faults == sp.faults == cm.FAULT_INPUT
    assert sc.tick == 47 and np.all(np.isfinite(sc.theta))


def test_waypoint_mission_c_f32_vs_f64():
    """Issue 5 acceptance for f32, on the C step code: position divergence from f64 < 0.05 ft over 300 s."""
    from hil_bridge.scenarios.accuracy import mission_accuracy
    r = mission_accuracy("waypoints", targets=("c-f32", "f32"))
    c, p = r["c-f32"], r["f32"]
    assert c["position_div_ft"] < 0.05, c["position_div_ft"]       # measured 0.0163 ft, single precision only (Python f32: same)
    assert c["overflow_total"] == 0
    assert abs(c["position_div_ft"] - p["position_div_ft"]) < 0.01
    for ch in ("course", "depth", "surge"):
        a, b = np.array(c["theta_final"][ch]), np.array(p["theta_final"][ch])
        assert np.linalg.norm(a - b) <= 1e-3 * np.linalg.norm(b), ch


def test_vehicle_on_c_f32_runs_its_telemetry(vehicle_image):
    img = dataclasses.replace(vehicle_image, target="c-f32", dtype=np.float32, channels={
        c: build_target_image(i, "c-f32") for c, i in vehicle_image.channels.items()})
    fw = vehicle.init(img)
    assert fw.chm is channel_module("c-f32")
    act = np.zeros(5)
    sens = np.zeros(len(vehicle.SENSOR_FIELDS))
    sens[0] = 3.0
    vehicle.command(fw, "arm")
    vehicle.command(fw, "mode", "MISSION")
    for _ in range(20):
        vehicle.step(fw, sens, True, act)
    assert np.all(np.isfinite(act)) and np.all(np.isfinite(fw.telemetry))
    vehicle.reset(fw)
    assert fw.crs.tick == 0


def test_unsupported_configurations_are_value_errors(vehicle_image):
    ci = vehicle_image.channels["course"]
    cm = channel_module("c-f32")
    for change in ({"integrator": "exact"}, {"integrator": "euler", "substeps": 4}, {"neuron": "saturation"},
                   {"estimator": "rls"}):
        img = build_image(dataclasses.replace(ci.spec, **change))
        with pytest.raises(ValueError, match="c-f32"):
            cm.init(img)
    assert get_target("c-f32").kind == "float"
    assert build_target_image(ci, "c-f32").target == "c-f32"


def test_missing_compiler_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPFIELD_AUV_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-gcc-xyz")
    with pytest.raises(c_build.NativeBuildError, match="no-such-gcc-xyz"):
        c_build.library_path()


def test_build_into_a_fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPFIELD_AUV_CACHE", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    lib = c_build.library_path()
    assert lib.exists() and lib.parent.parent == tmp_path
    assert [p.name for p in lib.parent.iterdir()] == [lib.name]     # no temporary left behind
    mtime = lib.stat().st_mtime_ns
    assert c_build.library_path() == lib and lib.stat().st_mtime_ns == mtime     # cached: not rebuilt


def _assert_no_net_allocation(step, st, yl, vl, n=100_000):
    """``n`` steps under tracemalloc (after 400 warm-up steps): no net growth in bytes nor in live blocks."""
    import gc
    m = min(len(yl), 400)
    for k in range(400):
        step(st, yl[k % m], vl[k % m])
    gc.collect()
    blocks0 = sys.getallocatedblocks()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(n):
        step(st, yl[k % m], vl[k % m], True)
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    gc.collect()
    assert after - before < 4096, after - before
    assert sys.getallocatedblocks() - blocks0 < 64


def test_no_net_allocation(vehicle_image):
    """100 000 c-f32 steps under tracemalloc: no net growth in bytes, nor in live Python memory blocks."""
    ci = vehicle_image.channels["depth"]
    ys, vs = _closed_loop_inputs(ci, "depth", 400)
    yl, vl = [float(v) for v in ys], [float(v) for v in vs]
    cm = channel_module("c-f32")
    st = cm.init(ci)
    _assert_no_net_allocation(cm.step, st, yl, vl)
    assert st.tick == 100_400 and np.all(np.isfinite(st.theta))


# ------------------------------------------------------------------------------------------------- c-fx32
def _fx_images(ci, ch):
    from firmware_py.targets import record
    ys, vs = _closed_loop_inputs(ci, ch)
    rst = record.init(build_target_image(ci, "record", capacity=TICKS + 10))
    for k in range(TICKS):
        record.step(rst, float(ys[k]), float(vs[k]), True)
    logs = record.signals(rst)
    return build_target_image(ci, "fx32", ranges=logs), build_target_image(ci, "c-fx32", ranges=logs), ys, vs


_RAW = (("zy", "zy"), ("zu", "zu"), ("zqy", "zqy"), ("zqu", "zqu"), ("zm", "zm"), ("phi", "phi"), ("t_mat", "t_mat"),
        ("c_vec", "c_vec"), ("tc_aug", "tc_aug"), ("theta_raw", "theta_raw"), ("xr", "xr"), ("ur", "ur"), ("ymr", "ymr"))


@pytest.mark.parametrize("ch, scale", [("course", 1.0), ("depth", 1.0), ("surge", 1.0), ("depth", 50.0)])
def test_c_fx32_bit_exact_vs_python_fx32(vehicle_image, ch, scale):
    """Integers are deterministic: every raw state array, output and overflow counter equal, every tick
    (scale 50: inputs 50x the design range, thousands of saturations in most signals)."""
    tp, tc, ys, vs = _fx_images(vehicle_image.channels[ch], ch)
    assert tc.target == "c-fx32" and tc.kind == "fixed"
    py, cm = channel_module("fx32"), channel_module("c-fx32")
    sp, sc = py.init(tp), cm.init(tc)
    ys, vs = ys * scale, vs * scale
    nsat = 0
    for k in range(TICKS):
        a = py.step(sp, float(ys[k]), float(vs[k]), True)
        b = cm.step(sc, float(ys[k]), float(vs[k]), True)
        assert a == b, (k, a, b)
        for pn, cn in _RAW:
            assert np.array_equal(getattr(sp, pn), sc.raw[cn]), (k, pn)
        assert np.array_equal(sp.overflow.counts, sc.overflow.counts), k
        assert sc.ovf_total == int(sp.overflow.counts.sum()), k      # the C step's running total
        assert np.array_equal(sp.theta, sc.theta) and sp.u_raw == sc.u_raw and sp.y_model == sc.y_model
        assert sp.sat == sc.sat and sp.track_err == sc.track_err and sp.x == sc.x
        nsat += sp.sat != 0
    for name in ("gp_bound_hits", "sat_freezes", "adapt_ticks", "tick", "faults", "input_rejects"):
        assert getattr(sc, name) == getattr(sp, name), name
    assert nsat > 20
    if scale > 1.0:
        assert sc.overflow.total() > 1000
    else:
        assert sc.overflow.total() == 0
    if ch == "surge":
        assert sc.gp_bound_hits > 0
    cm.reset(sc)
    py.reset(sp)
    assert sc.overflow.total() == 0 and np.array_equal(sc.raw["theta_raw"], sp.theta_raw) and sc.tick == 0
    for k in range(50):
        assert cm.step(sc, float(ys[k]), float(vs[k])) == py.step(sp, float(ys[k]), float(vs[k]))


def test_c_fx32_bad_input_and_configuration(vehicle_image):
    ci = vehicle_image.channels["depth"]
    tp, tc, ys, vs = _fx_images(ci, "depth")
    cm = channel_module("c-fx32")
    sc = cm.init(tc)
    cm.step(sc, float(ys[0]), float(vs[0]))
    u = sc.u
    assert cm.step(sc, math.nan, 0.1) == u and cm.step(sc, 0.1, -math.inf) == u
    assert sc.input_rejects == 2 and sc.faults == cm.FAULT_INPUT and sc.tick == 1
    with pytest.raises(ValueError, match="c-fx32"):
        cm.init(build_target_image(ci, "c-f32"))
    with pytest.raises(ValueError, match="32"):
        cm.init(dataclasses.replace(tc, word_bits=16))
    t = get_target("c-fx32")
    assert (t.kind, t.word_bits) == ("fixed", 32)


def test_c_fx32_no_net_allocation(vehicle_image):
    _, tc, ys, vs = _fx_images(vehicle_image.channels["course"], "course")
    yl, vl = [float(v) for v in ys], [float(v) for v in vs]
    cm = channel_module("c-fx32")
    st = cm.init(tc)
    _assert_no_net_allocation(cm.step, st, yl, vl)
    assert st.tick == 100_400 and np.all(np.isfinite(st.theta))


def test_waypoint_mission_c_fx32_equals_python_fx32():
    """The vehicle on c-fx32 flies the waypoint mission exactly as on fx32 (measured: 0.00114 ft from f64 both)."""
    from hil_bridge.scenarios.accuracy import mission_accuracy
    r = mission_accuracy("waypoints", targets=("c-fx32", "fx32"))
    c, p = r["c-fx32"], r["fx32"]
    assert c["position_div_ft"] == p["position_div_ft"] and c["position_div_ft"] < 0.5
    assert c["theta_final"] == p["theta_final"] and c["overflow"] == p["overflow"]
    assert c["int64_clamps"] == p["int64_clamps"] == 0          # the implicit solve's int64 rails never reached
    assert c["theta_rel_err_max"] < 0.01


def test_mission_command_flies_c_f32_exactly_as_f32(capsys):
    """`hopfield-auv mission --target c-f32` builds the f32 vehicle image and runs its channels in C: the same
    per-tick actuators and telemetry as the Python f32 firmware."""
    import json

    from hil_bridge.cli import main
    from hil_bridge.scenarios.missions import run_mission
    _, a = run_mission("waypoints", duration=40.0, target="f32")
    _, b = run_mission("waypoints", duration=40.0, target="c-f32")
    assert np.array_equal(a.actuators, b.actuators) and np.array_equal(a.telemetry, b.telemetry)
    # 10 s: too short for the path to resolve, so the mission exits 1 (not completed); the report is still printed
    assert main(["mission", "waypoints", "--target", "c-f32", "--mavlink", "none", "--duration", "10", "--json"]) == 1
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["target"] == "c-f32" and rep["ticks"] == 101
