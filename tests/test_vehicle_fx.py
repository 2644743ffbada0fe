"""The integer-only fx32 vehicle shell (firmware_py/vehicle/control_fx.py, firmware_py/c/vehicle_fx32.c) and the
c-fx32 channel's word interface (targets/fixed.py step_q, channel_fx32.c cfx_step_q).

Independent paths: the Python fx32 target (Python shell, Python integer channels) against the c-fx32 target (the
C shell and C channels, one ctypes call a step) over a mission, word for word; the channels' word entries Python
against C on random words; the shell's time and depth-rate arithmetic against exact rational oracles
(fractions.Fraction) with stated bounds; the parameter pick-up's refusal.
"""
import math
import shutil
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from firmware_py import vehicle
from firmware_py.fx_words import FX_MAX, FX_NAN, fx_to_double
from firmware_py.targets import c_channel, fixed
from firmware_py.vehicle import control_fx
from firmware_py.vehicle.fx_formats import F_DEPTH_FT, F_SPEED_FPS, F_TIME_S, F_TS_HI
from hil_bridge.runner import make_plant, run_lockstep
from hil_bridge.scenarios.missions import MISSION_COMMANDS, mission_setup

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="the c-fx32 target needs gcc")
TS = 0.1


@pytest.fixture(scope="module")
def images():
    return {t: mission_setup("waypoints", TS, target=t)[1] for t in ("fx32", "c-fx32")}


@needs_gcc
def test_python_fx32_equals_c_fx32_word_for_word(images):
    """60 s waypoint mission: the Python fx32 target and the C c-fx32 target give the same actuators and telemetry
    (the words' values) every tick, and the same telemetry words and fractions at the end."""
    runs = []
    for t in ("fx32", "c-fx32"):
        fw = vehicle.init(images[t])
        assert fw.shell_math == "fx"
        plant, sens = make_plant(2.0)
        runs.append((fw, run_lockstep(plant, sens, fw, ticks=601, commands=list(MISSION_COMMANDS))))
    (p, rp), (c, rc) = runs
    assert type(c).__name__ == "NativeVehicleStateFx" and type(p).__name__ == "VehicleState"
    assert np.array_equal(rp.actuators, rc.actuators)
    assert np.array_equal(rp.telemetry, rc.telemetry)           # every tick: the words' values
    assert list(map(int, p.telemetry_q)) == list(map(int, c.telemetry_q))
    assert list(map(int, p.tel_frac)) == list(map(int, c.tel_frac))
    assert p.mission_ticks == c.mission_ticks == 600 and rp.telem("range_ft").max() > 0


@needs_gcc
@settings(max_examples=150, deadline=None)
@given(seq=hs.lists(hs.tuples(hs.integers(-2**31, 2**31 - 1), hs.integers(10, 34), hs.integers(-2**31, 2**31 - 1),
                              hs.integers(10, 34), hs.booleans(), hs.integers(18, 32),
                              hs.one_of(hs.none(), hs.integers(-2**31 + 1, 2**31 - 1))),
                    min_size=1, max_size=25),
       channel=hs.sampled_from(("course", "depth", "surge")))
def test_channel_word_entry_python_equals_c(images, seq, channel):
    """fixed.step_q / set_u_q == cfx_step_q / cfx_set_u_q on random words of random fractions (FX_NAN included:
    rejected), adapting or not: the returned words, the word views and the overflow counters, every call."""
    img = images["c-fx32"].channels[channel]
    p, c = fixed.init(img), c_channel.init_fx32(img)
    for y, fy, v, fv, adapt, fu, u_set in seq:
        y = FX_NAN if y == -2**31 + 1 else y
        a, b = fixed.step_q(p, y, fy, v, fv, adapt, fu), c_channel.step_q_fx32(c, y, fy, v, fv, adapt, fu)
        assert a == b
        for name in ("u_q", "u_raw_q", "y_model_q", "track_err_q", "sat", "faults", "input_rejects", "tick"):
            assert getattr(p, name) == getattr(c, name), name
        assert np.array_equal(p.theta_q, c.theta_q) and p.ovf_total_q == c.ovf_total_q
        assert np.array_equal(p.overflow.counts, c.overflow.counts)
        if u_set is not None:
            fixed.set_u_q(p, u_set, fu)
            c_channel.set_u_q_fx32(c, u_set, fu)
            assert (p.u_q, p.u_raw_q, p.sat) == (c.u_q, c.u_raw_q, c.sat)


def test_mission_time_does_not_drift(images):
    """t = ticks Ts from Ts in Q40: the word is within 1/2 LSB + 2^-40 ticks of the exact ticks Ts at every tick
    count up to 36 h at 400 Hz (a rounded-Ts accumulation would be off by ~ticks x 2^-15 s)."""
    fw = vehicle.init(images["fx32"])
    ts = Fraction(fw.ts)
    for ticks in [0, 1, 2, 3, 10, 999, 12345, 10**6, 5 * 10**7] + list(range(0, 400_000, 9973)):
        got = Fraction(control_fx.time_q(fw, ticks), 2**F_TIME_S)
        err = abs(got - ticks * ts)
        if got * 2**F_TIME_S < FX_MAX:
            assert err <= Fraction(1, 2**(F_TIME_S + 1)) + ticks * Fraction(1, 2**(F_TS_HI + 1)), ticks


@settings(max_examples=400, deadline=None)
@given(dz=hs.integers(-2**32 + 2, 2**32 - 2), n=hs.integers(1, 2**22))
def test_depth_rate_by_difference_is_nearest(images, dz, n):
    """eq. 4-11 in words: dz / (n Ts) within 1 LSB of F_SPEED_FPS of the exact quotient (the denominator n Ts is
    rounded to 22..36 fraction bits first: a relative error <= 2^-23 / (n Ts) of the rate, stated below), and
    saturated where the exact value leaves the word."""
    fw = images.get("_fw")
    if fw is None:
        fw = images["_fw"] = vehicle.init(images["fx32"])
    got = control_fx._zdot_q(fw, dz, n)
    exact = Fraction(dz, 2**F_DEPTH_FT) / (n * Fraction(fw.ts_q40, 2**F_TS_HI)) * 2**F_SPEED_FPS
    if abs(exact) >= FX_MAX:
        assert abs(got) >= FX_MAX - 1 or abs(got - exact) <= 1 + abs(exact) * Fraction(1, 2**22)
    else:
        b = abs(dz).bit_length()
        fd = min(40, 59 - b) + F_DEPTH_FT - F_SPEED_FPS           # the denominator's fraction bits
        rel = Fraction(1, 2**fd) / (n * Fraction(fw.ts_q40, 2**F_TS_HI))
        assert abs(got - exact) <= 1 + abs(exact) * rel, (dz, n, got, float(exact))


def test_a_parameter_that_does_not_fit_is_refused(images):
    """The pick-up into words: a value beyond its word (PF_R0 of 50 000 ft in F_POS_FT) is a ValueError that names
    the parameter; a plausibility limit beyond its word is the word range instead (SNS_POS_MAX of 1e7 ft)."""
    fw = vehicle.init(images["fx32"])
    ok, _ = fw.params.set("SNS_POS_MAX", 1e7)
    assert ok
    vehicle.step(fw, np.zeros(14), False, np.zeros(5))           # the pick-up runs
    assert fw.sns_lim_q[6] == FX_MAX - 1
    with pytest.raises(ValueError, match="PF_KX"):
        control_fx.pull_words(fw, lambda name: 1e6 if name == "PF_KX" else fw.params.get(name))


def test_float_boundary_round_trip(images):
    """control.step's boundary: a NaN sensor is FX_NAN (SENSOR_NONFINITE), the actuators are the words' exact
    values, the float telemetry is each word's value."""
    fw = vehicle.init(images["fx32"])
    out = np.zeros(5)
    s = np.zeros(14)
    s[0] = 2.0
    vehicle.step(fw, s, True, out)
    assert fw.mode == vehicle.Mode.STANDBY
    s[3] = math.nan
    vehicle.step(fw, s, True, out)
    assert fw.faults_latched & vehicle.Fault.SENSOR_NONFINITE and fw.input_rejects == 1
    assert [fx_to_double(int(q), int(f)) for q, f in zip(fw.telemetry_q, fw.tel_frac)] == fw.telemetry.tolist()
    assert out[4] == fw.rpm_min and fw.act_q[4] == fw.rpm_min_q


@needs_gcc
@pytest.mark.parametrize("target", ["fx32", "c-fx32"])
def test_an_unwrapped_heading_is_wrapped_at_the_boundary(images, target):
    """An in-process heading beyond the word's 8 rad (k turns of 2 pi) flies as the wrapped one, in both
    host boundaries (as the CAN transmitter wraps it); beyond the float shells' 1e4 rad it is out of range."""
    runs = []
    plant, sens = make_plant(2.0)
    frames = []
    for k in range(40):
        s = np.zeros(14)
        sens.measure(plant.x, ts_s=TS, out=s)
        s[0], s[11] = 2.0, 0.3 + 0.01 * k
        frames.append(s)
    for turns in (0, 3, -5):
        fw = vehicle.init(images[target])
        out = np.zeros(5)
        words = []
        for s in frames:
            s2 = s.copy()
            s2[11] += turns * 2 * math.pi
            vehicle.step(fw, s2, True, out)
            words.append([int(w) for w in fw.telemetry_q])
        assert fw.input_rejects == 0 and abs(fw.telemetry[vehicle.TELEMETRY_INDEX["psi_rad"]] - 0.69) < 1e-6
        runs.append(words)
    assert runs[0] == runs[1] == runs[2]
    fw = vehicle.init(images[target])
    out = np.zeros(5)
    s = frames[0].copy()
    vehicle.step(fw, s, True, out)
    s[11] = 2e4
    vehicle.step(fw, s, True, out)
    assert fw.faults_latched & vehicle.Fault.SENSOR_RANGE and fw.input_rejects == 1
