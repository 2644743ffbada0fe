"""Vehicle firmware: parameter table, modes, watchdog, sensor checks, adaptation gates, allocation."""
import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py import vehicle as V
from firmware_py.design.rebuild import apply_params
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.params import NAME_MAX, PARAMS, ParamTable

TS = 0.1


def _fw(target="f64", **params):
    p = ParamTable()
    for k, v in params.items():
        assert p.set(k, v)[0], k
    img = build_vehicle_image(p, V.MissionStore.schedule(V.thesis_schedule()), TS, target=target,
                              models=THESIS_MODELS)
    return V.init(img), p


def _good(u=2.0, z=0.0):
    s = np.zeros(14)
    s[0] = u
    s[8] = z
    return s


def _mission(fw):
    out = np.zeros(5)
    V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.STANDBY
    assert V.command(fw, "arm") == (True, "")
    assert V.command(fw, "mode", "MISSION") == (True, "")
    return out


# ---------------- parameter table ----------------

def test_param_names_unique_short_and_defaults_in_range():
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names))
    assert all(1 <= len(n) <= NAME_MAX for n in names)
    assert all(p.min <= p.default <= p.max for p in PARAMS)
    t = ParamTable()
    assert t.get("PF_KY") == 0.1 and t.get("PF_KPSI") == 0.63 and t.get("PF_KX") == 0.5 and t.get("PF_KZ") == 0.5
    assert t.get("CRS_REF_BW") == 0.2 and t.get("DEP_OBS_BW") == 0.8


def test_param_set_range_check_and_version(tmp_path):
    t = ParamTable()
    v0 = t.version
    ok, why = t.set("PF_KY", 7.0)
    assert not ok and "PF_KY" in why and "outside" in why and t.get("PF_KY") == 0.1 and t.version == v0
    assert t.set("PF_KY", float("nan"))[0] is False
    assert t.set("NOPE", 1.0)[0] is False
    assert t.set("WD_STALE_TICKS", 2.5)[0] is False
    assert t.set("PF_KY", 0.2) == (True, "") and t.version == v0 + 1
    assert t.values[t.index("PF_KY")] == 0.2
    path = tmp_path / "p.json"
    t.set("CRS_LAMBDA", 123.456)
    t.save(path)
    u = ParamTable()
    u.load(path)
    assert np.array_equal(u.values, t.values)
    path.write_text('{"params": {"PF_KY": 99}}')
    with pytest.raises(ValueError, match="PF_KY"):
        u.load(path)
    assert u.get("PF_KY") == 0.2


def test_gain_change_is_picked_up_next_tick_and_rebuild_params_wait_for_apply():
    fw, p = _fw()
    out = _mission(fw)
    assert p.set("PF_KY", 0.3)[0]
    V.step(fw, _good(), True, out)
    assert fw.ky == 0.3 and not fw.rebuild_pending
    assert p.set("CRS_REF_BW", 0.3)[0]
    V.step(fw, _good(), True, out)
    assert fw.rebuild_pending
    assert fw.ch_images["course"].spec.ref_bw_rad_s == 0.2
    ok, why = apply_params(fw)
    assert ok and "course" in why and "depth" not in why
    assert fw.ch_images["course"].spec.ref_bw_rad_s == 0.3 and not fw.rebuild_pending
    assert fw.ch_images["course"].pstar0 == pytest.approx(0.3)


# ---------------- modes ----------------

def test_mode_transitions_and_command_refusals():
    fw, _ = _fw()
    out = np.zeros(5)
    assert fw.mode == V.Mode.BOOT
    assert V.command(fw, "arm")[0] is False
    V.step(fw, _good(), False, out)                 # no sensors: stays in BOOT, safe outputs
    assert fw.mode == V.Mode.BOOT and list(out) == [0, 0, 0, 0, 110.0]
    V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.STANDBY
    ok, why = V.command(fw, "mode", "MISSION")
    assert not ok and "not armed" in why
    assert V.command(fw, "mode", "FAILSAFE")[0] is False
    assert V.command(fw, "bogus")[0] is False
    assert V.command(fw, "arm")[0]
    assert V.command(fw, "mode", V.Mode.MISSION)[0] and fw.mode == V.Mode.MISSION
    V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.MISSION and out[4] != 110.0
    assert out[1] == -out[0] and out[3] == -out[2]           # bow = -stern (AUVPATH1.M)
    assert V.command(fw, "mode", "STANDBY")[0] and fw.mode == V.Mode.STANDBY
    V.step(fw, _good(), True, out)
    assert list(out) == [0, 0, 0, 0, 110.0]
    assert V.command(fw, "mode", "MISSION")[0]
    assert V.command(fw, "disarm")[0] and fw.mode == V.Mode.STANDBY and not fw.armed
    assert V.command(fw, "arm")[0] and V.command(fw, "mode", "MISSION")[0]
    assert V.command(fw, "failsafe_test")[0] and fw.mode == V.Mode.FAILSAFE
    for _ in range(50):                              # TEST stays active until reset, whatever the sensors
        V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.FAILSAFE and list(out) == [0, 0, 0, 0, 110.0]
    assert V.command(fw, "arm")[0] is False
    assert V.command(fw, "reset")[0] and fw.mode == V.Mode.BOOT and not fw.armed and fw.faults_active == 0
    V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.STANDBY


def test_three_tick_sensor_loss_failsafe_within_three_ticks_and_recovery():
    fw, p = _fw()
    out = _mission(fw)
    for _ in range(20):
        V.step(fw, _good(), True, out)
    held = out.copy()
    V.step(fw, _good(), False, out)
    V.step(fw, _good(), False, out)
    assert fw.mode == V.Mode.MISSION and np.array_equal(out, held)   # 2 ticks: outputs held
    V.step(fw, _good(), False, out)
    assert fw.mode == V.Mode.FAILSAFE and list(out) == [0, 0, 0, 0, 110.0]   # 3rd tick: FAILSAFE
    assert fw.watchdog_trips == 1 and fw.faults_active & V.Fault.SENSOR_LOSS
    n_rec = int(p.get("WD_RECOV_TICKS"))
    for k in range(n_rec - 1):
        V.step(fw, _good(), True, out)
        assert fw.mode == V.Mode.FAILSAFE
    V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.STANDBY and fw.faults_active == 0      # WD_RESUME = 0: STANDBY
    assert fw.faults_latched & V.Fault.SENSOR_LOSS


def test_recovery_resumes_the_mission_when_configured():
    fw, p = _fw(WD_RESUME=1)
    out = _mission(fw)
    for _ in range(5):
        V.step(fw, _good(), True, out)
    for _ in range(3):
        V.step(fw, _good(), False, out)
    assert fw.mode == V.Mode.FAILSAFE
    t_fail = fw.mission_t
    for _ in range(int(p.get("WD_RECOV_TICKS"))):
        V.step(fw, _good(), True, out)
    assert fw.mode == V.Mode.MISSION
    assert fw.mission_t == pytest.approx(t_fail + TS * int(p.get("WD_RECOV_TICKS")))   # clock kept running


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_frames_are_rejected_and_three_trip_the_watchdog(bad):
    fw, _ = _fw()
    out = _mission(fw)
    V.step(fw, _good(), True, out)
    s = _good()
    s[5] = bad
    for k in range(3):
        V.step(fw, s, True, out)
        assert np.all(np.isfinite(out))
    assert fw.input_rejects == 3 and fw.mode == V.Mode.FAILSAFE
    assert fw.faults_latched & V.Fault.SENSOR_NONFINITE
    assert np.all(np.isfinite(fw.sens))


_LIMITS = np.array([0.4, 0.4, 0.4, 0.4])


@settings(max_examples=150, deadline=None)
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=14, max_size=14),
                min_size=1, max_size=8),
       st.lists(st.booleans(), min_size=8, max_size=8))
def test_property_bad_sensors_never_reach_an_actuator(frames, fresh):
    fw, _ = _fw()
    out = _mission(fw)
    for _ in range(3):
        V.step(fw, _good(), True, out)
    for i, f in enumerate(frames):
        s = np.array(f, dtype=float)
        prev = out.copy()
        rejects = fw.input_rejects
        V.step(fw, s, fresh[i], out)
        assert np.all(np.isfinite(out))
        assert np.all(np.abs(out[:4]) <= _LIMITS) and 110.0 <= out[4] <= 750.0
        assert np.all(np.isfinite(fw.telemetry))
        if fresh[i] and fw.input_rejects > rejects and fw.mode == V.Mode.MISSION:
            assert np.array_equal(out, prev)            # a rejected frame changes nothing
        assert np.all(np.isfinite(fw.sens))


def test_adaptation_suppressed_below_one_foot_per_second():
    fw, _ = _fw(ADP_SAT_FREEZE=0)     # the 28 ft initial error saturates the actuators; keep sat_freeze out
    out = _mission(fw)
    V.step(fw, _good(u=1.4), True, out)       # slow down within the per-tick acceleration bound
    th0 = {k: c.theta.copy() for k, c in fw.ch.items()}
    for k in range(100):
        s = _good(u=0.8, z=0.01 * k)
        s[13] = 0.01 * math.sin(0.3 * k)
        V.step(fw, s, True, out)
        assert fw.telemetry[V.TELEMETRY_INDEX["adapting"]] == 0.0
    for k, c in fw.ch.items():
        assert np.array_equal(c.theta, th0[k]), k
    for u in (1.1, 1.4, 1.7):                  # speed up within the per-tick acceleration bound
        V.step(fw, _good(u=u, z=1.0), True, out)
    for k in range(100):
        s = _good(u=2.0, z=1.0 + 0.01 * k)
        s[13] = 0.01 * math.sin(0.3 * k)
        V.step(fw, s, True, out)
        assert fw.telemetry[V.TELEMETRY_INDEX["adapting"]] == 1.0
    assert any(not np.array_equal(c.theta, th0[k]) for k, c in fw.ch.items())
    assert fw.input_rejects == 0 and fw.mode == V.Mode.MISSION


def test_f32_target_keeps_firmware_arrays_in_float32():
    fw, _ = _fw(target="f32")
    for a in (fw.sens, fw.ref, fw.err, fw.cmd, fw.out, fw.seg, fw.crs.theta, fw.dep.theta, fw.spd.theta):
        assert a.dtype == np.float32
    out = _mission(fw)
    for _ in range(10):
        V.step(fw, _good(), True, out)
    assert np.all(np.isfinite(out))


def test_telemetry_layout():
    assert len(V.TELEMETRY_FIELDS) == len(V.TELEMETRY_UNITS) == len(set(V.TELEMETRY_FIELDS))
    for n in ("x_ft", "ref_x_ft", "err_y_ft", "u_cmd_fps", "r_cmd_rps", "zdot_cmd_fps", "crs_gp", "dep_track_err",
              "spd_y_model", "act_shaft_rpm", "mode", "faults_active", "input_rejects", "watchdog_trips",
              "overflow_count", "tick"):
        assert n in V.TELEMETRY_INDEX
    fw, _ = _fw()
    assert fw.telemetry.dtype == np.float64 and fw.telemetry.shape == (len(V.TELEMETRY_FIELDS),)


def _shell_fw(shell_math):
    """A firmware state in BOOT whose Python shell computes in ``shell_math`` (control.shell_math); the f32 and fw
    shells around the C channels (fast under tracemalloc)."""
    if shell_math == "fx":              # the fx32 build's integer shell
        from hil_bridge.scenarios.missions import mission_setup
        fw = V.init(mission_setup("waypoints", TS, target="c-fx32", ticks=301)[1], shell="python")
    elif shell_math == "f32":           # the f32 build's single-precision shell
        fw = V.init(_fw("c-f32")[0].image, shell="python")
    else:
        fw, _ = _fw()
    assert fw.shell_math == shell_math
    return fw


@pytest.mark.parametrize("shell_math", ("libm", "f32", "fx"))
def test_step_allocates_nothing_after_warm_up(shell_math):
    fw = _shell_fw(shell_math)
    out = _mission(fw)
    s = _good()
    for k in range(1000):                      # warm up (caches, first-call paths)
        s[8] = 0.02 * k
        s[13] = 0.01 * math.sin(0.05 * k)
        V.step(fw, s, True, out)
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        for k in range(10_000):
            s[8] = 20.0 + 0.5 * math.sin(0.01 * k)
            s[13] = 0.01 * math.sin(0.05 * k)
            s[0] = 2.0 + 0.1 * math.sin(0.02 * k)
            V.step(fw, s, k % 97 != 0, out)
        now, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert fw.mode == V.Mode.MISSION
    # a leak of even one small object per step would be >= 10000 * 16 bytes; allow tracemalloc bookkeeping
    assert now - base < 4096, f"net growth {now - base} bytes over 10000 steps"


def _sensor_fault_oracle(p, s):
    """The SNS_* rules written out from the parameter table (independent of the firmware's fast path)."""
    g = p.get
    if not all(math.isfinite(float(x)) for x in s):
        return int(V.Fault.SENSOR_NONFINITE)
    bad = (any(abs(s[i]) > g("SNS_SPEED_MAX") for i in (0, 1, 2))
           or any(abs(s[i]) > g("SNS_RATE_MAX") for i in (3, 4, 5, 13))
           or abs(s[6]) > g("SNS_POS_MAX") or abs(s[7]) > g("SNS_POS_MAX")
           or not g("SNS_DEPTH_MIN") <= s[8] <= g("SNS_DEPTH_MAX")
           or abs(s[9]) > g("SNS_TILT_MAX") or abs(s[10]) > g("SNS_TILT_MAX")
           or abs(s[11]) > 1e4 or abs(s[12]) > g("SNS_ZDOT_MAX"))
    return int(V.Fault.SENSOR_RANGE) if bad else 0


def _limit_of(p, i):
    g = p.get
    return {0: g("SNS_SPEED_MAX"), 1: g("SNS_SPEED_MAX"), 2: g("SNS_SPEED_MAX"), 3: g("SNS_RATE_MAX"),
            4: g("SNS_RATE_MAX"), 5: g("SNS_RATE_MAX"), 6: g("SNS_POS_MAX"), 7: g("SNS_POS_MAX"),
            8: g("SNS_DEPTH_MAX"), 9: g("SNS_TILT_MAX"), 10: g("SNS_TILT_MAX"), 11: 1e4, 12: g("SNS_ZDOT_MAX"),
            13: g("SNS_RATE_MAX")}[i]


# a usable frame with a few elements moved onto, just inside or just outside their limit (or non-finite)
_EDITS = st.lists(st.tuples(st.integers(0, 13), st.sampled_from([0.5, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 2.0, -1.0,
                                                               -(1.0 + 1e-12), math.inf, -math.inf, math.nan])),
                  min_size=0, max_size=3)


@settings(max_examples=400, deadline=None)
@given(_EDITS)
def test_property_sensor_check_matches_the_written_rules(edits):
    fw, p = _fw()
    vals = [1.0, 0.1, 0.1, 0.01, 0.01, 0.01, 10.0, -10.0, 5.0, 0.05, -0.05, 1.0, 0.2, 0.01]
    for i, k in edits:
        lim = _limit_of(p, i)
        vals[i] = k * lim if math.isfinite(k) else k
        if i == 8 and k == -1.0:
            vals[i] = p.get("SNS_DEPTH_MIN") - 1e-9
    s = np.array(vals, dtype=float)
    assert V.control._check_sensors(fw, s) == _sensor_fault_oracle(p, vals)


# ---------------- rooms ----------------

def _imports(path):
    import ast
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            mods.add("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
    return mods


def test_vehicle_rooms_import_no_design_and_layout_is_a_leaf():
    """The vehicle never designs images (rebuilds answer its requests from outside, design/rebuild.py), the
    control step does not know the application layer or the C shell, and the layout imports nothing."""
    import pathlib
    room = pathlib.Path(V.__file__).parent
    for f in room.glob("*.py"):
        assert not any("design" in m for m in _imports(f)), f
    for f in ("control.py", "layout.py", "mission.py"):
        assert not any(m in (".firmware", "..targets.native") or "native" in m for m in _imports(room / f)), f
    assert _imports(room / "layout.py") <= {"__future__", "enum"}


def test_sensor_layout_is_the_plant_s():
    # sim_plant may not import firmware_py (nor the reverse): the two sensor vectors are held equal here
    from hil_bridge.can import codec
    from sim_plant.sensors import SENSOR_FIELDS
    assert V.SENSOR_FIELDS == SENSOR_FIELDS and codec.SENSOR_FIELDS is V.SENSOR_FIELDS
    assert codec.ACTUATOR_FIELDS is V.ACTUATOR_FIELDS and codec.Mode is V.Mode
