"""Per-tick sensor plausibility (issue #12): rate-of-change bounds from the vehicle's physics, SENSOR_JUMP.

A rogue sender with valid E2E protection can put any in-range value on the bus; the static SNS_* limits pass
depth 999 ft, +300 ft positions or a one-tick u = 19.9 ft/s. The firmware compares every frame with the last
*accepted* one, scaled by the ticks since it. Independent paths here: the bounds written out from the
parameter table (the oracle) against the firmware's decision; a rejected frame against a lost frame (the
same actuators tick for tick); a mission with the jump against the mission without it; the recorded
sensors of nominal missions (with and without sensor noise) against the bounds.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from firmware_py import vehicle as V
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.params import ParamTable
from hil_bridge.runner import InProcessLink, make_plant, run_lockstep
from hil_bridge.scenarios.missions import MISSION_COMMANDS, mission_params, mission_setup, run_mission

TS = 0.1
JUMP = int(V.Fault.SENSOR_JUMP)
#: a plausible frame of the vehicle at 2 ft/s (SENSOR_FIELDS order)
BASE = np.array([2.0, 0.1, -0.05, 0.01, -0.02, 0.03, 40.0, -12.0, 20.0, 0.02, -0.03, 0.4, 0.1, 0.03])


def _groups(p: ParamTable):
    """Per-field (rate, tolerance) of the per-tick bound, from the parameter table (depth: None)."""
    g = p.get
    vel = (g("SNS_ACC_MAX"), g("SNS_VEL_TOL"))
    ang = (g("SNS_ANGACC_MAX"), g("SNS_RATE_TOL"))
    pos = (g("SNS_SPEED_MAX"), g("SNS_POS_TOL"))
    att = (g("SNS_RATE_MAX"), g("SNS_ATT_TOL"))
    return (vel, vel, vel, ang, ang, ang, pos, pos, None, att, att, att, vel, ang)


def _bound(p, i, n_ticks, ts=TS):
    """The largest plausible change of field i over n_ticks ticks (depth: SNS_ZDOT_MAX n Ts)."""
    gr = _groups(p)[i]
    if gr is None:
        return p.get("SNS_ZDOT_MAX") * (n_ticks * ts)
    rate, tol = gr
    return rate * (ts * n_ticks) + tol


def _jump_oracle(p, ref, s, n_ticks, ts=TS) -> bool:
    """True when frame ``s`` breaks a per-tick bound against ``ref``, accepted ``n_ticks`` ticks ago."""
    dt = ts * n_ticks
    if abs((float(s[8]) - float(ref[8])) / dt) > p.get("SNS_ZDOT_MAX"):
        return True
    for i, gr in enumerate(_groups(p)):
        if gr is None:
            continue
        d = float(s[i]) - float(ref[i])
        if i == 11:
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
        if abs(d) > gr[0] * dt + gr[1]:
            return True
    return False


_CACHE = {}


def _fw(target="f64", **params):
    """A firmware state in BOOT just after ``reset`` (one image per target and parameter set, reused)."""
    key = (target, tuple(sorted(params.items())))
    if key not in _CACHE:
        p = mission_params(**params)
        img = build_vehicle_image(p, V.MissionStore.waypoints(V.thesis_waypoints()), TS, target=target,
                                  models=THESIS_MODELS)
        _CACHE[key] = (V.init(img), p)
    fw, p = _CACHE[key]
    assert fw.params is p
    if any(p.get(q.name) != (params[q.name] if q.name in params else q.default) for q in p.defs):
        p.reset_defaults()                       # a test changed the table: back to what the key says
        for name, value in params.items():
            assert p.set(name, value)[0]
    assert V.command(fw, "reset")[0]
    return fw, p


def _standby(fw, frame=BASE):
    out = np.zeros(5)
    V.step(fw, frame, True, out)
    assert fw.mode == V.Mode.STANDBY and fw.input_rejects == 0
    return out


def _mission(fw):
    out = _standby(fw)
    assert V.command(fw, "arm")[0] and V.command(fw, "mode", "MISSION")[0]
    V.step(fw, BASE, True, out)
    assert fw.mode == V.Mode.MISSION and fw.input_rejects == 0
    return out


def test_parameters_are_in_the_table_with_physical_defaults():
    p = ParamTable()
    for name, unit in (("SNS_ACC_MAX", "ft/s^2"), ("SNS_ANGACC_MAX", "rad/s^2"), ("SNS_VEL_TOL", "ft/s"),
                       ("SNS_RATE_TOL", "rad/s"), ("SNS_POS_TOL", "ft"), ("SNS_ATT_TOL", "rad")):
        d = p.definition(name)
        assert d.unit == unit and not d.rebuild and d.min <= d.default <= d.max
    # the NPS AUV under bang-bang surfaces and shaft reaches 0.6 ft/s^2 and 0.45 rad/s^2: the defaults keep
    # a margin of more than 4x (measured; the reasoning is in params.py)
    assert p.get("SNS_ACC_MAX") >= 4 * 0.6 and p.get("SNS_ANGACC_MAX") >= 4 * 0.45
    # a one-tick u = 19.9 ft/s from 2 ft/s (the adversarial case) must break the default bound
    assert _bound(p, 0, 1) < 19.9 - 2.0


# ------------------------------------------------------------------------------- the adversarial cases
@pytest.mark.parametrize("target", ("f64", "c-f32"))
def test_one_tick_speed_jump_is_rejected_and_the_mission_flies_as_without_it(target):
    """u = 19.9 ft/s for one tick (inside the static limit, 20 ft/s) in the 300 s waypoint mission: on main it
    was used and raised the mean range from 5.73 to 15.2 ft. Now it is rejected (counted, SENSOR_JUMP), the
    tick is handled as a lost frame (the same actuators tick for tick as a run that drops that frame) and the
    mean range stays within 0.05 ft of the run without it (measured +0.013 ft on f64 and c-f32)."""
    tick = 1500

    def rogue(k, buf):
        if k == tick:
            buf[0] = 19.9

    s0, _ = run_mission("waypoints", target=target)
    s1, r1 = run_mission("waypoints", target=target, link_obj=InProcessLink(sensor_filter=rogue))
    s2, r2 = run_mission("waypoints", target=target, link_obj=InProcessLink(drop_sensor_ticks={tick}))
    assert s0["faults"]["input_rejects"] == 0 and s0["faults"]["latched"] == []
    assert s1["faults"]["input_rejects"] == 1 and s1["faults"]["latched"] == ["SENSOR_JUMP"]
    assert s1["faults"]["watchdog_trips"] == 0 and s1["faults"]["active"] == 0
    rej = r1.telem("input_rejects")
    assert rej[tick - 1] == 0 and rej[tick] == 1
    assert np.array_equal(r1.actuators, r2.actuators) and np.array_equal(r1.state, r2.state)
    assert abs(s1["range_ft"]["mean"] - s0["range_ft"]["mean"]) < 0.05, (s0["range_ft"], s1["range_ft"])


def test_rogue_depth_and_positions_are_rejected_and_a_persistent_rogue_ends_in_failsafe_then_recovers():
    """A rogue node feeding depth 999 ft (static limit 1000 ft) or +300 ft in x or y (static limit 1e5 ft):
    single frames are rejected as jumps without a watchdog trip; a rogue that persists for 5 ticks trips
    SENSOR_LOSS -> FAILSAFE on its 3rd tick; genuine frames afterwards are consistent with the last accepted one
    (the bound grows with the ticks since it), so the vehicle recovers and, with WD_RESUME = 1, flies on."""
    edits = {600: (8, 999.0), 700: (6, 300.0), 800: (7, -300.0)}
    persist = range(1000, 1005)

    def rogue(k, buf):
        if k in edits:
            i, dv = edits[k]
            buf[i] = dv if i == 8 else buf[i] + dv
        elif k in persist:
            buf[8] = 999.0

    p = mission_params(WD_RESUME=1)
    s, r = run_mission("waypoints", duration=150.0, params=p, link_obj=InProcessLink(sensor_filter=rogue))
    rej = r.telem("input_rejects")
    mode = r.telem("mode")
    assert rej[599] == 0 and rej[600] == 1 and rej[700] == 2 and rej[800] == 3 and rej[999] == 3
    assert rej[1004] == 8 and rej[-1] == 8
    assert np.all(mode[2:1002] == V.Mode.MISSION)                 # single rejects: no trip
    assert np.all(mode[1002:1005] == V.Mode.FAILSAFE)             # 3rd rogue tick: FAILSAFE
    n_rec = int(p.get("WD_RECOV_TICKS"))
    assert mode[1005 + n_rec - 2] == V.Mode.FAILSAFE and mode[1005 + n_rec - 1] == V.Mode.MISSION
    assert np.all(mode[1005 + n_rec:] == V.Mode.MISSION)
    assert s["faults"]["watchdog_trips"] == 1 and s["faults"]["active"] == 0
    assert set(s["faults"]["latched"]) == {"SENSOR_JUMP", "SENSOR_LOSS"}
    # the rogue values never reached the firmware's picture of the vehicle: it holds the last accepted frame, at
    # most 6 ticks (0.6 s at < 3.5 ft/s) behind the true position
    assert r.telem("z_ft").max() < 100.0
    for col, name in ((6, "x_ft"), (7, "y_ft")):
        assert np.max(np.abs(r.telem(name) - r.state[:, col])) < 2.5, name
    for k in edits:
        assert np.array_equal(r.telemetry[k, 7:12], r.telemetry[k - 1, 7:12])     # x y z psi u held


@pytest.mark.parametrize("zdot_mode", (0, 1))
def test_differenced_depth_rate_beyond_zdot_max_is_rejected(zdot_mode):
    """The depth difference over the ticks since the last accepted frame (eq. 4-11, what DEP_ZDOT_MODE 1 feeds the
    depth channel) must stay within SNS_ZDOT_MAX; the sensor's own z_dot field, inside its static limit, says
    nothing about it. Checked in both depth-rate modes (a depth jump is implausible whoever uses it)."""
    fw, p = _fw(DEP_ZDOT_MODE=zdot_mode)
    out = _mission(fw)
    zmax = p.get("SNS_ZDOT_MAX")
    s = BASE.copy()
    s[8] = BASE[8] + 1.05 * zmax * TS          # 21 ft/s by difference
    V.step(fw, s, True, out)
    assert fw.input_rejects == 1 and fw.faults_latched & JUMP and float(fw.sens[8]) == BASE[8]
    # one tick later the same depth is 1.05 zmax / 2 by difference from the last accepted frame: plausible
    V.step(fw, s, True, out)
    assert fw.input_rejects == 1 and float(fw.sens[8]) == s[8]
    expected_y_dep = 1.05 * zmax / 2 if zdot_mode == 1 else s[12]
    assert fw.y_dep == pytest.approx(expected_y_dep, rel=1e-12)
    s2 = s.copy()
    s2[8] = s[8] - 0.95 * zmax * TS           # 19 ft/s up: within
    V.step(fw, s2, True, out)
    assert fw.input_rejects == 1 and fw.mode == V.Mode.MISSION


#: (field, lost ticks): every field; depth, roll/pitch and heading only while the bound stays inside the static
#: depth window and tilt limit and below pi (beyond, the static limit or the wrap decides, not the per-tick bound)
_LOST = [(i, n) for i in (0, 1, 2, 3, 4, 5, 6, 7, 12, 13) for n in (0, 1, 4, 20)] + \
        [(8, 0), (8, 1), (8, 4), (9, 0), (10, 0), (10, 1), (11, 0), (11, 1), (11, 4)]


@pytest.mark.parametrize("field, lost", _LOST)
def test_after_lost_ticks_the_bound_scales_with_the_ticks_since_the_last_accepted_frame(field, lost):
    """After ``lost`` ticks without a frame (stale, or rejected), a change of 0.99 x the bound for lost + 1 ticks is
    accepted and 1.01 x is rejected (the vehicle may have moved lost + 1 times as far)."""
    for factor, rejected in ((1.01, True), (0.99, False), (-1.01, True), (-0.99, False)):
        fw, p = _fw(WD_STALE_TICKS=100)      # long losses without FAILSAFE, so the check alone is seen
        out = _mission(fw)
        for _ in range(lost):
            V.step(fw, BASE, False, out)
        s = BASE.copy()
        s[field] = BASE[field] + factor * _bound(p, field, lost + 1)
        assert _jump_oracle(p, BASE, s, lost + 1) is rejected
        V.step(fw, s, True, out)
        assert (fw.input_rejects == 1) is rejected, (field, lost, factor)
        assert bool(fw.faults_latched & JUMP) is rejected
        assert np.array_equal(fw.sens, BASE if rejected else s)


def test_rejected_frames_age_the_reference_like_lost_ones_and_reset_takes_a_new_reference():
    fw, p = _fw(WD_STALE_TICKS=100)
    out = _mission(fw)
    s = BASE.copy()
    s[0] = 19.9
    for k in range(5):                    # the rogue persists: every frame rejected, the reference ages
        V.step(fw, s, True, out)
    assert fw.input_rejects == 5 and fw.z_age == 5
    ok = BASE.copy()
    ok[0] = BASE[0] + 0.99 * _bound(p, 0, 6)   # genuine data 6 ticks after the last accepted frame
    V.step(fw, ok, True, out)
    assert fw.input_rejects == 5 and fw.z_age == 0 and float(fw.sens[0]) == ok[0]
    assert V.command(fw, "reset")[0]
    far = BASE.copy()
    far[6] += 5000.0
    far[8] = 500.0
    V.step(fw, far, True, out)            # the first frame after reset is the new reference
    assert fw.input_rejects == 0 and fw.mode == V.Mode.STANDBY and float(fw.sens[8]) == 500.0


@pytest.mark.parametrize("target", ("f64", "c-f32"))
def test_a_bound_changed_between_ticks_applies_at_the_next_tick(target):
    """SNS_* per-tick parameters are read like the other thresholds: the next tick after the table changed (the
    Python shell caches the bounds per age of the reference; a parameter change must not leave them stale)."""
    fw, p = _fw(target, SNS_VEL_TOL=0.5)         # its own state (this test changes its parameters)
    out = _mission(fw)
    s = BASE.copy()
    for k in range(1, 4):                         # 0.9 ft/s per tick: inside 5 ft/s^2 x 0.1 s + 0.5 ft/s
        s[0] = BASE[0] + 0.9 * k
        V.step(fw, s, True, out)
    assert fw.input_rejects == 0
    assert fw.params.set("SNS_VEL_TOL", 0.0)[0]
    s[0] += 0.9                                   # now beyond 0.5 ft/s per tick
    V.step(fw, s, True, out)
    assert fw.input_rejects == 1 and fw.faults_latched & JUMP
    assert fw.params.set("SNS_ACC_MAX", 10.0)[0]  # 1 ft/s per tick: the same frame, now 2 ticks on, is inside
    V.step(fw, s, True, out)
    assert fw.input_rejects == 1


def test_heading_change_is_taken_the_short_way_round():
    fw, _ = _fw()
    s = BASE.copy()
    s[11] = math.pi - 0.01
    out = _standby(fw, s)
    s2 = s.copy()
    s2[11] = -math.pi + 0.01                      # 0.02 rad across the wrap: plausible
    V.step(fw, s2, True, out)
    s3 = s2.copy()
    s3[11] = s2[11] + 2 * math.pi * 3 + 0.05      # the same heading three turns on, 0.05 rad further
    V.step(fw, s3, True, out)
    assert fw.input_rejects == 0 and float(fw.sens[11]) == s3[11]
    s4 = s3.copy()
    s4[11] = s3[11] + math.pi / 2                 # a quarter turn in one tick
    V.step(fw, s4, True, out)
    assert fw.input_rejects == 1 and fw.faults_latched & JUMP


# ------------------------------------------------------------------------------------------- properties
#: a change as a fraction of its bound: anywhere in +-2, or on / just beside the bound
FRACTIONS = hs.floats(-2.0, 2.0) | hs.sampled_from((1.0, -1.0, 1.0 - 1e-9, 1.0 + 1e-9, -1.0 - 1e-9))
#: per frame: fresh, a fraction per field, the fields moved by that fraction (the others by 0.15 x theirs),
#: whole turns added to the heading (an unwrapped or wrapped heading sensor)
STEPS = hs.tuples(hs.booleans() | hs.just(True), hs.lists(FRACTIONS, min_size=14, max_size=14),
                  hs.lists(hs.integers(0, 13), max_size=3), hs.integers(-2, 2))


def _step_frame(p, ref, n_ticks, fracs, moved, turns=0):
    """A frame whose moved fields change by fracs[i] x their bound for n_ticks from ``ref``; the others by 0.15 x;
    the heading ``turns`` whole turns on."""
    s = np.array(ref, dtype=float)
    for i in range(14):
        f = fracs[i] if i in moved else 0.15 * fracs[i]
        s[i] = float(ref[i]) + f * _bound(p, i, n_ticks)
    s[11] += turns * 2.0 * math.pi
    # stay inside the static limits, so only the per-tick bounds decide
    s[0:3] = np.clip(s[0:3], -19.0, 19.0)
    s[[3, 4, 5, 13]] = np.clip(s[[3, 4, 5, 13]], -4.9, 4.9)
    s[8] = min(max(s[8], -9.0), 990.0)
    s[9:11] = np.clip(s[9:11], -1.3, 1.3)
    s[12] = min(max(s[12], -19.0), 19.0)
    return s


@settings(max_examples=150, deadline=None)
@given(steps=hs.lists(STEPS, min_size=1, max_size=30), mission=hs.booleans(),
       psi0=hs.sampled_from((0.4, math.pi - 0.05, -math.pi + 0.05)))
def test_property_frames_within_the_bounds_of_the_last_accepted_are_used_beyond_are_rejected(steps, mission, psi0):
    """Random walks of frames, each field moved by up to 2x its bound from the last accepted frame (on the bound,
    just beside it, the heading across +-pi and whole turns on, lost ticks between): the firmware uses exactly the
    frames the written-out bounds accept and rejects the others, with SENSOR_JUMP, whatever the mode; the
    reference it keeps is always the last accepted frame."""
    fw, p = _fw(WD_STALE_TICKS=100)
    ref = BASE.copy()
    ref[11] = psi0
    out = _standby(fw, ref)
    if mission:
        assert V.command(fw, "arm")[0] and V.command(fw, "mode", "MISSION")[0]
    n_ticks = 1
    rejects = 0
    for fresh, fracs, moved, turns in steps:
        if not fresh:
            V.step(fw, ref, False, out)
            n_ticks += 1
            continue
        s = _step_frame(p, ref, n_ticks, fracs, set(moved), turns)
        bad = _jump_oracle(p, ref, s, n_ticks)
        V.step(fw, s, True, out)
        assert np.all(np.isfinite(out))
        if bad:
            rejects += 1
            n_ticks += 1
            assert fw.faults_latched & JUMP
        else:
            ref = s
            n_ticks = 1
        assert fw.input_rejects == rejects
        assert np.array_equal(fw.sens, ref)
        assert fw.z_age == n_ticks - 1


# ------------------------------------------------------------------------------- nominal runs never hit
_NOISE = np.array([0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.5, 0.5, 0.05, 0.005, 0.005, 0.005, 0.05, 0.005])


def _worst_fraction(p, sensors, fresh, ts=TS):
    """Largest |change| / bound over the recorded frames (per field), the ticks since the last frame counted."""
    acc = np.flatnonzero(fresh)
    s = sensors[acc]
    n = np.diff(acc)
    worst = np.zeros(14)
    for i in range(14):
        d = np.diff(s[:, i])
        if i == 11:
            d = (d + math.pi) % (2 * math.pi) - math.pi
        worst[i] = np.max(np.abs(d) / np.array([_bound(p, i, k, ts) for k in n]))
    return worst


@pytest.mark.parametrize("kind", ("waypoints", "schedule"))
@pytest.mark.parametrize("noise", (False, True))
def test_nominal_missions_stay_well_inside_the_bounds(kind, noise):
    """300 s thesis missions, two 2-tick frame losses, without and with sensor noise (u, v, w 0.05 ft/s; rates
    0.005 rad/s; x, y 0.5 ft; depth 0.05 ft; attitude 0.005 rad): no frame rejected, and the largest change is
    a fraction of its bound (measured: 0.11 clean, 0.39 noisy, worst field x/y; asserted < 0.25 and < 0.6)."""
    p, _, fw = mission_setup(kind, TS, "f64")
    kw = {"noise_std": _NOISE, "seed": 11} if noise else {}
    plant, sm = make_plant(2.0, **kw)
    link = InProcessLink(drop_sensor_ticks={700, 701, 1900, 1901})
    r = run_lockstep(plant, sm, fw, link, ticks=3001, commands=list(MISSION_COMMANDS))
    assert r.telem("input_rejects")[-1] == 0 and not int(r.telem("faults_latched")[-1]) & JUMP
    assert int(r.telem("stale_ticks")[-1]) == 4 and np.count_nonzero(r.telem("mode") == V.Mode.MISSION) == 3000
    worst = _worst_fraction(p, r.sensors, r.fresh)
    assert worst.max() < (0.6 if noise else 0.25), dict(zip(V.SENSOR_FIELDS, np.round(worst, 3)))
