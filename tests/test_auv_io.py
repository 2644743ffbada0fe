"""Actuator and sensor models of the NPS AUV plant: limits, bad input, lag, noise, current."""
import math

import numpy as np
import pytest

from sim_plant.actuators import ActuatorLimits, ActuatorModel
from sim_plant.auv import AuvPlant, nps_auv
from sim_plant.sensors import SENSOR_FIELDS, SENSOR_INDEX, SensorModel, current_ned

TRIM = np.array([0.0, 0.0, 0.0, 0.0, 436.64])


def test_strict_rejects_nonfinite():
    act = ActuatorModel(initial=TRIM, strict=True)
    for bad in (math.nan, math.inf, -math.inf):
        cmd = TRIM.copy()
        cmd[2] = bad
        with pytest.raises(ValueError, match="stern_planes_rad is not finite"):
            act.command(cmd)
    assert np.array_equal(act.commanded, np.clip(TRIM, -1e9, 1e9))
    with pytest.raises(ValueError, match="5 elements"):
        act.command([0.0, 0.0])


def test_plant_api_rejects_nonfinite():
    plant = AuvPlant(nps_auv())
    with pytest.raises(ValueError):
        plant.command([math.nan, 0, 0, 0, 400])
    assert np.all(np.isfinite(plant.step(0.5)))


def test_node_mode_replaces_with_last_valid_and_counts():
    act = ActuatorModel(initial=TRIM, strict=False)
    act.command([0.1, 0.0, 0.2, 0.0, 400.0])
    out = act.command([math.nan, 0.05, math.inf, 0.0, 500.0])
    assert out[0] == 0.1 and out[2] == 0.2  # last valid values of those channels
    assert out[1] == 0.05 and out[4] == 500.0  # valid ones pass
    assert act.nonfinite_count == 1
    assert list(act.nonfinite_by_channel) == [1, 0, 1, 0, 0]
    act.command([math.nan] * 5)
    assert act.nonfinite_count == 2
    assert np.all(np.isfinite(act.commanded))


def test_saturation_counted():
    act = ActuatorModel(initial=TRIM)
    out = act.command([0.9, -0.5, 0.4, -0.4, 2000.0])
    assert list(out) == [0.4, -0.4, 0.4, -0.4, 750.0]
    assert act.saturated_count == 1
    assert list(act.saturated_by_channel) == [1, 1, 0, 0, 1]
    out = act.command([0.0, 0.0, 0.0, 0.0, 50.0])
    assert out[4] == 110.0 and act.saturated_count == 2
    act.command(TRIM)
    assert act.saturated_count == 2
    assert np.array_equal(act.update(0.1), act.commanded)  # no lag, no rate limit: actual = commanded


def test_rate_limit_and_lag_against_closed_form():
    lim = ActuatorLimits(surface_rate_rps=0.1, rpm_tau_s=2.0)
    act = ActuatorModel(lim, initial=TRIM)
    act.command([0.4, 0.0, -0.4, 0.0, 636.64])
    for _ in range(10):
        act.update(0.1)
    assert act.actual[0] == pytest.approx(0.1, abs=1e-12)  # 1 s at 0.1 rad/s
    assert act.actual[2] == pytest.approx(-0.1, abs=1e-12)
    assert act.actual[4] == pytest.approx(636.64 - 200.0 * math.exp(-0.5), rel=1e-12)
    assert act.commanded[0] == 0.4  # commanded kept apart from actual
    for _ in range(100):
        act.update(0.1)
    assert act.actual[0] == pytest.approx(0.4, abs=1e-12)


def test_plant_with_lag_is_slower():
    fast = AuvPlant(nps_auv())
    slow = AuvPlant(nps_auv(), actuators=ActuatorModel(ActuatorLimits(surface_tau_s=5.0), initial=fast.actuators.actual))
    for pl in (fast, slow):
        c = pl.actuators.commanded.copy()
        c[0] = 0.4
        pl.command(c)
        for _ in range(10):
            pl.step(0.5)
    assert slow.x[5] > fast.x[5]  # less negative yaw rate so far
    assert slow.actuators.actual[0] == pytest.approx(0.4 * (1 - math.exp(-1.0)), rel=1e-9)


def test_sensor_fields_and_derived_rates():
    assert len(SENSOR_FIELDS) == 14 and SENSOR_FIELDS[12] == "zdot_fps" and SENSOR_FIELDS[13] == "psidot_rps"
    plant = AuvPlant(nps_auv())
    c = plant.actuators.commanded.copy()
    c[0], c[2] = 0.3, 0.2
    plant.command(c)
    for _ in range(40):
        plant.step(0.5)
    sens = SensorModel()
    y = sens.measure(plant.x)
    xd = plant.derivatives()
    assert np.array_equal(y[:12], plant.x)
    assert y[SENSOR_INDEX["zdot_fps"]] == pytest.approx(xd[8], rel=1e-12)
    assert y[SENSOR_INDEX["psidot_rps"]] == pytest.approx(xd[11], rel=1e-12)


def test_zdot_difference_matches_analytic_in_steady_dive():
    plant = AuvPlant(nps_auv(zG_ft=0.0806))  # the reference's section-5 numbers use pure scaling
    c = plant.actuators.commanded.copy()
    c[2] = 0.05
    plant.command(c)
    diff = SensorModel(zdot_mode="difference")
    ana = SensorModel(zdot_mode="analytic")
    ts = 0.1
    for _ in range(3000):
        plant.step(ts)
        yd = diff.measure(plant.x, ts)
    ya = ana.measure(plant.x)
    # steady dive, reference section 5: z_dot 0.113 ft/s
    assert ya[12] == pytest.approx(0.113, rel=0.05)
    assert yd[12] == pytest.approx(ya[12], rel=1e-3)
    with pytest.raises(ValueError):
        diff.measure(plant.x)  # difference mode needs ts_s


def test_sensor_noise_seeded():
    std = {"z_ft": 0.1, "psidot_rps": 0.01}
    a = SensorModel(noise_std=std, seed=3)
    b = SensorModel(noise_std=std, seed=3)
    x = np.zeros(12)
    x[0] = 2.0
    ya = np.array([a.measure(x) for _ in range(4000)])
    yb = np.array([b.measure(x) for _ in range(4000)])
    assert np.array_equal(ya, yb)
    assert ya[:, SENSOR_INDEX["z_ft"]].std() == pytest.approx(0.1, rel=0.05)
    assert ya[:, SENSOR_INDEX["psidot_rps"]].std() == pytest.approx(0.01, rel=0.05)
    assert np.all(ya[:, SENSOR_INDEX["u_fps"]] == 2.0)
    with pytest.raises(ValueError):
        SensorModel(noise_std={"depth": 1.0})


def test_water_current_drifts_the_vehicle():
    cur = current_ned(0.5, math.pi / 2, 0.1)  # 0.5 ft/s to the east, 0.1 ft/s down
    calm = AuvPlant(nps_auv())
    drift = AuvPlant(nps_auv(), current_ned_fps=cur)
    for pl in (calm, drift):
        for _ in range(100):
            pl.step(0.5)
    assert drift.x[7] - calm.x[7] == pytest.approx(25.0, rel=1e-9)
    assert drift.x[8] - calm.x[8] == pytest.approx(5.0, rel=1e-9)
    assert drift.x[6] == pytest.approx(calm.x[6], rel=1e-12)
    assert SensorModel(current_ned_fps=cur).measure(drift.x)[12] == pytest.approx(0.1, abs=1e-12)
