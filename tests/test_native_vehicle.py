"""The C vehicle shells (firmware_py/c/vehicle.c: c-f32; vehicle_fx32.c: c-fx32, integer only) against the Python
vehicle step on the same native image.

Independent paths: ``vehicle.init(image)`` on a c-f32 / c-fx32 image runs the whole vehicle step in C (one ctypes
call); ``vehicle.init(image, shell="python")`` runs firmware_py/vehicle/control.py around the same C channel
steps. Both get the same inputs and commands; every tick the actuator outputs, the telemetry vector (all 66
fields: range_ft too) and the state's attributes (c-fx32: the words too) must be identical
bit for bit, over the full 300 s missions, a scripted run through every mode and fault path, and random frames.
"""
import math
import sys
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from firmware_py import vehicle
from firmware_py.fx_words import fx_from_double, fx_to_double
from firmware_py.vehicle.fx_formats import F_SPEED_FPS, SENSOR_FRAC
from firmware_py.design import rebuild
from firmware_py.design.vehicle_image import build_channel_image as _build_channel_image
from firmware_py.targets import c_build, c_vehicle
from firmware_py.vehicle import Fault, Mode, control_fx
from hil_bridge.runner import make_plant, run_lockstep
from hil_bridge.scenarios.missions import MISSION_COMMANDS, build_mission, mission_setup
from test_sensor_plausibility import STEPS as PLAUS_STEPS, TS as PLAUS_TS, _groups, _jump_oracle, _step_frame

pytestmark = pytest.mark.skipif(c_build.shutil.which("gcc") is None, reason="the native targets need gcc")

TARGETS = ("c-f32", "c-fx32")
#: state attributes every reader may look at (hil_bridge, tests), compared value and type
ATTRS = ("mode", "armed", "faults_active", "faults_latched", "tick", "mission_t", "mission_ticks", "mission_clock",
         "mission_index", "failsafe_from_mission", "bad_ticks", "good_ticks", "input_rejects", "stale_ticks",
         "watchdog_trips", "overflow_count", "adapting", "have_z", "z_prev", "z_age", "y_crs", "y_dep", "y_spd",
         "param_version", "rebuild_pending", "zdot_mode", "kx", "ky", "surf_max", "rpm_min", "wd_stale", "wd_recov",
         "wd_resume", "n_seg", "mission_kind", "ts", "spd_unit")
ARRAYS = ("sens", "ref", "err", "cmd", "out", "telemetry", "seg", "sns_lim")
#: the integer shell's word state (c-fx32): arrays and scalars
WORDS = ("sens_q", "ref_q", "err_q", "cmd_q", "out_q", "telemetry_q", "tel_frac", "seg_q", "sns_lim_q",
         "sns_jrate_q", "sns_jtol_q")
WORD_ATTRS = ("z_prev_q", "y_crs_q", "y_dep_q", "y_spd_q", "ts_q40", "kx_q", "r0_q", "surf_max_q", "rpm_min_q",
              "spd_unit_q", "sns_zdot_q")
CH_ATTRS = ("u", "u_raw", "y_model", "track_err", "sat", "faults", "tick", "input_rejects", "gp_bound_hits",
            "sat_freezes", "adapt_ticks")


@pytest.fixture(scope="module")
def images():
    return {(tg, kind): mission_setup(kind, 0.1, target=tg)[1] for tg in TARGETS for kind in ("waypoints", "schedule")}


def _pair(img):
    c = vehicle.init(img, img.params.copy())
    p = vehicle.init(img, img.params.copy(), shell="python")
    assert isinstance(c, c_vehicle.NativeVehicleState)
    assert c.native_step is (c_vehicle.step_vehicle_fx if img.target == "c-fx32" else c_vehicle.step_vehicle)
    assert type(p) is vehicle.VehicleState and p.native_step is None
    return c, p


def _norm(v):
    # int and Fault (IntFlag) bit sets are the same value; everything else must match in type too
    return int(v) if isinstance(v, Fault) else v


def _assert_same(c, p, where=""):
    for a in ATTRS:
        vc, vp = _norm(getattr(c, a)), _norm(getattr(p, a))
        assert type(vc) is type(vp) and (vc == vp or (vc != vc and vp != vp)), (where, a, vc, vp)
    for a in ARRAYS:
        x, y = getattr(c, a), getattr(p, a)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), (where, a, x, y)
    if c.shell_math == "fx":                 # the integer shells' words (C struct views == Python lists)
        for a in WORDS:
            assert np.array_equal(np.asarray(getattr(c, a)), np.asarray(getattr(p, a))), (where, a)
        for a in WORD_ATTRS:
            assert getattr(c, a) == getattr(p, a), (where, a)
    for name in ("course", "depth", "surge"):
        cc, cp = c.ch[name], p.ch[name]
        assert np.array_equal(cc.theta, cp.theta), (where, name)
        for a in CH_ATTRS:
            assert getattr(cc, a) == getattr(cp, a), (where, name, a)
    assert c.crs is c.ch["course"] and c.dep is c.ch["depth"] and c.spd is c.ch["surge"]


# ------------------------------------------------------------------------------------------- the missions
@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("kind", ("waypoints", "schedule"))
def test_full_mission_bit_identical(images, target, kind):
    """300 s thesis missions in-process: actuators and telemetry of the C shell == the Python shell's, every tick."""
    img = images[(target, kind)]
    runs = []
    for fw in _pair(img):
        plant, sens = make_plant(2.0)
        runs.append((fw, run_lockstep(plant, sens, fw, ticks=3001, commands=list(MISSION_COMMANDS))))
    (c, rc), (p, rp) = runs
    assert np.array_equal(rc.actuators, rp.actuators)
    assert np.array_equal(rc.telemetry, rp.telemetry)
    _assert_same(c, p, "end")
    mode = rc.telem("mode")
    assert np.count_nonzero(mode == Mode.MISSION) == 3000 and c.mode is Mode.MISSION
    assert np.all(np.isfinite(rc.telemetry)) and rc.telem("range_ft").max() > 0.0
    assert c.tick == 3001 and c.mission_ticks == 3000


# ------------------------------------------------------------------------------------------ scripted run
def _both(c, p, fn, *args):
    rc, rp = fn(c, *args), fn(p, *args)
    assert rc == rp, (fn, args, rc, rp)
    return rc


def _rebuild_as_c_f32(params, channel, model, ts, target):
    # a c-f32 channel rebuild: the f32 design, then the c-f32 target image of it
    from firmware_py.design.target_image import build_target_image
    return build_target_image(_build_channel_image(params, channel, model, ts, "f32"), target)


@pytest.mark.parametrize("target", TARGETS)
def test_scripted_modes_and_faults(images, target):
    """BOOT -> STANDBY -> MISSION, rejected frames (NaN, inf, out of range), sensor loss -> FAILSAFE in 3 ticks,
    recovery, WD_RESUME, mission_current, parameter changes (pull, rebuild), DEP_ZDOT_MODE 0/1, failsafe_test,
    reset, STANDBY/disarm, a mission upload: the C shell equals the Python shell every tick."""
    img = images[(target, "waypoints")]
    c, p = _pair(img)
    plant, sm = make_plant(2.0)
    ts = c.ts
    sens = np.zeros(14)
    act_c, act_p = np.zeros(5), np.zeros(5)
    modes = []
    results = []
    bad_frames = {20: (3, math.nan), 21: (6, math.inf), 22: (0, 50.0), 100: (8, -50.0), 101: (10, 1.5),
                  102: (13, -math.inf), 103: (12, 30.0), 104: (7, 2e5), 230: (11, 2e4)}
    stale = {0, 1, 50, 51, 52, 150, 160, 161}
    before_reset = {}

    def cmd(name, value=None):
        results.append(_both(c, p, vehicle.command, name, value))

    def param(name, value):
        assert c.params.set(name, value)[0] and p.params.set(name, value)[0]

    for k in range(260):
        # --- between ticks: commands and parameter changes, the same on both ---
        if k == 4:
            cmd("mode", "MISSION")             # refused: not armed
            cmd("arm")
            cmd("mode", "MISSION")
        elif k == 40:
            cmd("arm")
            cmd("mode", 2)
        elif k == 45:
            param("WD_RESUME", 1)
        elif k == 70:
            for v in (99, "x", 1.5, -1):
                cmd("mission_current", v)      # refused
            cmd("mission_current", 3)
        elif k == 80:
            param("PF_KX", 1.0)
        elif k == 85:
            assert _both(c, p, rebuild.apply_params) == (True, "")     # nothing to rebuild: channels re-bound
        elif k == 90:
            param("DEP_ZDOT_MODE", 0)
        elif k == 110:
            param("DEP_ZDOT_MODE", 1)
        elif k == 120:
            param("ACT_SURF_MAX", 0.3)         # a rebuild parameter: rebuild_pending, the new guard limit now
        elif k == 125:
            ok, why = _both(c, p, rebuild.apply_params)
            if target == "c-f32":
                # a c-f32 rebuild (the f32 design, then its c-f32 image): new channel states for course and depth,
                # pointers re-bound; the same as the independent construction below
                assert (ok, why) == (True, "rebuilt course, depth")
                assert not c.rebuild_pending and c.crs is c.ch["course"] and c.ch_images["course"].target == "c-f32"
                ref = _rebuild_as_c_f32(c.params, "course", c.models["course"], c.ts, "c-f32")
                np.testing.assert_array_equal(np.asarray(c.crs.theta), np.asarray(ref.channel.theta0, np.float32))
            else:
                assert not ok and "range-analysis" in why    # fixed point: formats need a reference run
        elif k == 140:
            cmd("failsafe_test")
        elif k == 145:
            cmd("arm")                          # refused: active fault TEST
            cmd("mode", "MISSION")              # refused
            cmd("mode", "STANDBY")              # refused in FAILSAFE
        elif k == 150:
            before_reset = {a: getattr(c, a) for a in ("watchdog_trips", "input_rejects", "stale_ticks",
                                                       "faults_latched")}
            cmd("reset")
        elif k == 155:
            cmd("arm")
            cmd("mode", "MISSION")
        elif k == 170:
            cmd("mode", "STANDBY")
        elif k == 175:
            cmd("mode", "MISSION")
        elif k == 185:
            cmd("disarm")
        elif k == 190:
            assert _both(c, p, vehicle.apply_mission, build_mission("schedule")) == (True, "")
            cmd("arm")
            cmd("mode", "MISSION")
            assert _both(c, p, vehicle.apply_mission, build_mission("waypoints"))[0] is False   # in MISSION
        elif k == 200:
            cmd("bogus")
        # --- the frame ---
        sm.measure(plant.x, ts_s=ts, out=sens)
        frame = sens.copy()
        if k in bad_frames:
            i, v = bad_frames[k]
            frame[i] = v
        fresh = k not in stale
        vehicle.step(c, frame, fresh, act_c)
        vehicle.step(p, frame, fresh, act_p)
        assert np.array_equal(act_c, act_p), k
        _assert_same(c, p, k)
        modes.append(c.mode)
        plant.command(act_c)
        plant.step(ts)
    # the script went where it says
    assert modes[0] is Mode.BOOT and modes[2] is Mode.STANDBY and modes[5] is Mode.MISSION
    assert modes[21] is Mode.MISSION and modes[22] is Mode.FAILSAFE                   # 3 rejected frames
    assert modes[51] is Mode.MISSION and modes[52] is Mode.FAILSAFE                   # 3 stale ticks
    assert modes[61] is Mode.FAILSAFE and modes[62] is Mode.MISSION                   # WD_RESUME: back to MISSION
    assert Mode.STANDBY in modes[32:40]                                               # WD_RESUME 0: STANDBY
    assert all(m is Mode.FAILSAFE for m in modes[140:150]) and modes[150] is Mode.BOOT
    assert modes[180] is Mode.MISSION and modes[186] is Mode.STANDBY and modes[195] is Mode.MISSION
    assert modes[102] is Mode.FAILSAFE and modes[114] is Mode.MISSION                 # rejects -> loss -> resume
    assert before_reset == {"watchdog_trips": 3, "input_rejects": 8, "stale_ticks": 5, "faults_latched": 31}
    # since the reset at 150: one rejected frame (psi 2e4 rad), three stale ticks, no trip
    assert (c.watchdog_trips, c.input_rejects, c.stale_ticks) == (0, 1, 3)
    assert c.faults_latched == int(Fault.SENSOR_STALE | Fault.SENSOR_RANGE)
    assert c.mission_kind == 0 and c.kx == 1.0 and c.zdot_mode == 1
    oks = [ok for ok, _ in results]
    assert oks.count(False) == 9 and oks.count(True) >= 10      # the refusals the script asks for


# --------------------------------------------------------------------------------------- random frames
_BASE = np.array([2.0, 0.1, -0.05, 0.01, -0.02, 0.03, 40.0, -12.0, 20.0, 0.02, -0.03, 0.4, 0.1, 0.03])
_SPECIAL = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e6, -1e6, 25.0, -25.0, 6.0, -11.0, 1.5e4, 3e38, 1e-320)


@pytest.fixture(scope="module")
def pairs(images):
    return {tg: _pair(images[(tg, "waypoints")]) for tg in TARGETS}


_frame = hs.tuples(hs.booleans() | hs.just(True),
                   hs.lists(hs.floats(-0.5, 0.5), min_size=14, max_size=14),
                   hs.lists(hs.tuples(hs.integers(0, 13), hs.sampled_from(_SPECIAL) | hs.floats()), max_size=2))


@pytest.mark.parametrize("target", TARGETS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=hs.lists(_frame, min_size=1, max_size=40), mission=hs.booleans(), zdot_mode=hs.sampled_from((0, 1)))
def test_random_frames_identical(pairs, target, frames, mission, zdot_mode):
    """Random sensor vectors (non-finite, out-of-range, huge, subnormal values) and fresh flags: identical outputs."""
    c, p = pairs[target]
    for fw in (c, p):
        if fw.params.get("DEP_ZDOT_MODE") != zdot_mode:
            fw.params.set("DEP_ZDOT_MODE", zdot_mode)
        vehicle.reset(fw)
        fw.sens[...] = 0.0
    _assert_same(c, p, "reset")
    act_c, act_p = np.zeros(5), np.zeros(5)
    for k, (fresh, noise, bad) in enumerate(frames):
        if mission and k == 1:
            _both(c, p, vehicle.command, "arm")
            _both(c, p, vehicle.command, "mode", "MISSION")
        frame = _BASE * (1.0 + np.array(noise))
        for i, v in bad:
            frame[i] = v
        vehicle.step(c, frame, fresh, act_c)
        vehicle.step(p, frame, fresh, act_p)
        assert np.array_equal(act_c, act_p), k
        assert np.all(np.isfinite(act_c))
        _assert_same(c, p, k)


def _jump_oracle_f32(p, ref, s, n_ticks, ts=PLAUS_TS) -> bool:
    """_jump_oracle as the f32 build decides it: the frame rounded to float32 on entry, the bounds and differences
    in float32 (numpy float32 scalars: an arithmetic of its own, not the firmware's rounding helper)."""
    f = np.float32
    s, ref = np.asarray(s, np.float64).astype(np.float32), np.asarray(ref, np.float32)
    dt = f(ts) * f(n_ticks)
    if abs((s[8] - ref[8]) / dt) > f(p.get("SNS_ZDOT_MAX")):
        return True
    pi = f(math.pi)
    for i, gr in enumerate(_groups(p)):
        if gr is None:
            continue
        d = s[i] - ref[i]
        if i == 11:                          # Python's % sign rule on float32: fmod, then + 2 pi if negative
            m = np.fmod(d + pi, f(2) * pi)
            d = (m + f(2) * pi if m < 0 else m) - pi
        if abs(d) > f(gr[0]) * dt + f(gr[1]):
            return True
    return False


@pytest.mark.parametrize("target", TARGETS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(steps=hs.lists(PLAUS_STEPS, min_size=1, max_size=40), mission=hs.booleans(), zdot_mode=hs.sampled_from((0, 1)),
       psi0=hs.sampled_from((0.4, math.pi - 0.05, -math.pi + 0.05)))
def test_random_walk_frames_identical_and_as_the_bounds_say(pairs, target, steps, mission, zdot_mode, psi0):
    """Per-tick plausibility: frames whose fields move by up to 2x their per-tick bound from the last accepted frame
    (as stored: float32 on c-f32), with lost ticks between, so about half are jumps: the C shell accepts and rejects
    exactly the frames the Python shell does and the written-out bounds say (test_sensor_plausibility's oracle; on
    c-f32 that oracle in float32, as the single-precision build decides), with SENSOR_JUMP, and stays identical in
    every attribute."""
    c, p = pairs[target]
    for fw in (c, p):
        if fw.params.get("DEP_ZDOT_MODE") != zdot_mode:
            fw.params.set("DEP_ZDOT_MODE", zdot_mode)
        vehicle.reset(fw)
    act_c, act_p = np.zeros(5), np.zeros(5)
    start = _BASE.copy()
    start[11] = psi0
    vehicle.step(c, start, True, act_c)
    vehicle.step(p, start, True, act_p)
    if mission:
        _both(c, p, vehicle.command, "arm")
        _both(c, p, vehicle.command, "mode", "MISSION")
    _assert_same(c, p, "start")
    n_ticks = 1
    for k, (fresh, fracs, moved, turns) in enumerate(steps):
        ref = np.array(p.sens, dtype=np.float64)           # the last accepted frame as the firmware stored it
        frame = _step_frame(p.params, ref, n_ticks, fracs, set(moved), turns)
        rejects = p.input_rejects
        vehicle.step(c, frame, fresh, act_c)
        vehicle.step(p, frame, fresh, act_p)
        assert np.array_equal(act_c, act_p), k
        _assert_same(c, p, k)
        if fresh and p.shell_math == "fx":
            # the integer shell decides on the frame's words (SENSOR_FRAC): the float oracle on those words' values,
            # undecided within a few LSB of a bound (the shell rounds dt and the bound: one LSB each)
            jump = _jump_oracle_fx(p.params, ref, frame, n_ticks)
            if jump is not None:
                assert (p.input_rejects == rejects + 1) is jump, (k, n_ticks)
            if p.input_rejects == rejects:
                assert np.array_equal(p.sens, _words(frame))
            else:
                assert p.faults_latched & Fault.SENSOR_JUMP
        elif fresh:
            oracle = _jump_oracle_f32 if p.sens.dtype == np.float32 else _jump_oracle
            jump = oracle(p.params, ref, frame, n_ticks)
            assert (p.input_rejects == rejects + 1) is jump, (k, n_ticks)
            if jump:
                assert p.faults_latched & Fault.SENSOR_JUMP
            else:
                assert np.array_equal(p.sens, frame.astype(p.sens.dtype))
        n_ticks = 1 if fresh and p.input_rejects == rejects else n_ticks + 1
        assert p.z_age == n_ticks - 1


def _words(frame):
    """The frame as the integer shell stores it: the Euler angles wrapped (the host boundary, as the wire), each value
    rounded to its SENSOR_FRAC word (exact floats)."""
    x = [control_fx.host_angle(float(v)) if i in control_fx.HOST_ANGLES else float(v) for i, v in enumerate(frame)]
    return np.array([fx_to_double(fx_from_double(v, f), f) for v, f in zip(x, SENSOR_FRAC)])


def _jump_oracle_fx(p, ref, s, n_ticks, ts=PLAUS_TS):
    """:func:`test_sensor_plausibility._jump_oracle` on the word values of ``s`` (``ref``: the stored words' values);
    None when a decision lies within 4 LSB (of the field; of F_SPEED_FPS for the depth rate) of its bound."""
    w = _words(s)
    dt = ts * n_ticks
    near = False
    zd = abs((w[8] - ref[8]) / dt)
    lim = p.get("SNS_ZDOT_MAX")
    if abs(zd - lim) <= 4 * 2.0 ** -F_SPEED_FPS + 4 * 2.0 ** -SENSOR_FRAC[8] / dt:
        near = True
    elif zd > lim:
        return True
    for i, gr in enumerate(_groups(p)):
        if gr is None:
            continue
        d = w[i] - ref[i]
        if i == 11:
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
        bound = gr[0] * dt + gr[1]
        if abs(abs(d) - bound) <= 4 * 2.0 ** -SENSOR_FRAC[i]:
            near = True
        elif abs(d) > bound:
            return True
    return None if near else False


# ------------------------------------------------------------------------------------------- allocation
@pytest.mark.parametrize("target", TARGETS)
def test_c_shell_allocates_nothing(images, target):
    """100 000 C-shell steps (MISSION, recorded frames, every 50th stale) under tracemalloc: no net growth in
    what firmware_py code allocates (4-frame tracebacks), nor in live Python memory blocks."""
    import gc
    img = images[(target, "waypoints")]
    fw = vehicle.init(img)
    plant, sm = make_plant(2.0)
    frames = []
    act = np.zeros(5)
    for k in range(300):
        s = np.zeros(14)
        sm.measure(plant.x, ts_s=fw.ts, out=s)
        frames.append(s)
        if k == 1:
            vehicle.command(fw, "arm")
            vehicle.command(fw, "mode", "MISSION")
        vehicle.step(fw, s, True, act)
        plant.command(act)
        plant.step(fw.ts)
    step = vehicle.step
    gc.collect()
    blocks0 = sys.getallocatedblocks()
    tracemalloc.start(4)
    s0 = tracemalloc.take_snapshot()
    for k in range(100_000):
        step(fw, frames[k % 300], k % 50 != 0, act)
    s1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    mine = (tracemalloc.Filter(True, "*/firmware_py/*", all_frames=True),)
    s0, s1 = s0.filter_traces(mine), s1.filter_traces(mine)
    growth = sum(d.size_diff for d in s1.compare_to(s0, "filename") if d.size_diff > 0)
    del s0, s1
    gc.collect()
    assert growth < 4096, growth
    assert sys.getallocatedblocks() - blocks0 < 64
    assert fw.tick == 100_300 and np.all(np.isfinite(fw.telemetry)) and fw.stale_ticks == 2000


# ------------------------------------------------------------------------------------------------- API
def test_shell_selection_and_attribute_types(images):
    img = images[("c-f32", "waypoints")]
    fw = vehicle.init(img)
    assert isinstance(fw, c_vehicle.NativeVehicleState) and fw.sens.dtype == np.float32
    assert type(fw.mode) is Mode and type(fw.armed) is bool and type(fw.tick) is int
    assert type(vehicle.init(img, shell="python")) is vehicle.VehicleState
    with pytest.raises(ValueError, match="shell"):
        vehicle.init(img, shell="fortran")
    f64 = mission_setup("waypoints", 0.1, target="f64")[1]
    assert type(vehicle.init(f64)) is vehicle.VehicleState
    with pytest.raises(ValueError, match="C vehicle shell"):
        vehicle.init(f64, shell="c")
    # a c-f32 image with float64 arrays (the f64 design, c-f32 channels): the f32 build has no double shell; the
    # accuracy runs fly float targets on their own dtype (scenarios.accuracy._target_vehicle_image)
    import dataclasses

    from firmware_py.design.target_image import build_target_image
    img64 = dataclasses.replace(f64, target="c-f32", channels={
        ch: build_target_image(i, "c-f32") for ch, i in f64.channels.items()})
    with pytest.raises(ValueError, match="float32 arrays"):
        vehicle.init(img64)
    c, p = _pair(img)
    # assigning a channel of the wrong build, or an array of the wrong dtype, is refused
    with pytest.raises(TypeError):
        c.crs = p.ch["course"].image
    with pytest.raises(TypeError):
        c.ref = np.zeros(7, np.float64)
