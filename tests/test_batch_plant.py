"""The batched plant (sim_plant.batch) against B scalar plants with B parameter sets, actuators and sensors."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sim_plant.actuators import ActuatorModel
from sim_plant.auv import AuvPlant, auv_derivatives, nps_auv, rigid_body_only
from sim_plant.batch import BatchActuators, BatchParams, BatchPlant, BatchSensors, batch_derivatives
from sim_plant.sensors import SensorModel
from sim_plant.trim import trim_point
from tests.batch_helpers import dispersed_current, dispersed_limits, dispersed_params

TS_S = 0.1
POS_TOL_FT = 1e-12


def _commands(rng, n, u0):
    """A command sequence that turns, dives and changes speed, with saturating and non-finite elements."""
    t = np.arange(n) * TS_S
    c = np.zeros((n, 5))
    c[:, 0] = 0.3 * np.sin(2 * np.pi * t / rng.uniform(20, 60)) + 0.05 * rng.standard_normal(n)
    c[:, 1] = -c[:, 0]
    c[:, 2] = 0.2 * np.sign(np.sin(2 * np.pi * t / rng.uniform(15, 40))) + 0.3 * (rng.random(n) < 0.02)
    c[:, 3] = -0.5 * c[:, 2]
    c[:, 4] = u0[4] + 150 * np.sin(2 * np.pi * t / 90.0) + (rng.random(n) < 0.01) * 900
    c[rng.random((n, 5)) < 0.002] = np.nan        # node mode: replaced by the last valid command
    return c


def _fly_both(params, limits, currents, n, rng):
    """States (n+1, B, 12) and applied commands of B scalar plants and of one batch, same command sequences."""
    B = len(params)
    inits = [trim_point(p, 2.0) for p in params]
    cmds = [_commands(rng, n, u0) for _, u0 in inits]
    scal = [AuvPlant(p, x0=x0, actuators=ActuatorModel(lim, strict=False, initial=u0), current_ned_fps=cur)
            for p, lim, cur, (x0, u0) in zip(params, limits, currents, inits)]
    batch = BatchPlant(params, np.array([x for x, _ in inits]),
                       BatchActuators(limits, initial=np.array([u for _, u in inits])), current_ned_fps=currents)
    xs_s = np.zeros((n + 1, B, 12))
    xs_b = np.zeros((n + 1, B, 12))
    ap_s = np.zeros((n, B, 5))
    ap_b = np.zeros((n, B, 5))
    xs_s[0] = [p.x for p in scal]
    xs_b[0] = batch.x
    for k in range(n):
        for i, p in enumerate(scal):
            ap_s[k, i] = p.command(cmds[i][k])
            p.step(TS_S)
            xs_s[k + 1, i] = p.x
        ap_b[k] = batch.command(np.array([c[k] for c in cmds]))
        batch.step(TS_S)
        xs_b[k + 1] = batch.x
    counts = (np.array([p.actuators.nonfinite_count for p in scal]), np.array([p.actuators.saturated_count for p in scal]),
              batch.actuators.nonfinite_count, batch.actuators.saturated_count)
    return xs_s, xs_b, ap_s, ap_b, counts


def _check(xs_s, xs_b, ap_s, ap_b, counts):
    assert np.all(np.isfinite(xs_s))
    np.testing.assert_array_equal(ap_b, ap_s)                  # commands: same saturation and replacement
    pos = np.abs(xs_b[..., 6:9] - xs_s[..., 6:9]).max()
    assert pos <= POS_TOL_FT, pos
    scale = np.maximum(1.0, np.abs(xs_s))
    assert (np.abs(xs_b - xs_s) / scale).max() <= 1e-12
    np.testing.assert_array_equal(counts[0], counts[2])
    np.testing.assert_array_equal(counts[1], counts[3])


@pytest.mark.slow
def test_batch_equals_scalar_over_a_mission():
    """Three dispersed vehicles (coefficients, mass, zG, xB, drag, lag, rate limits, current) over 300 s."""
    rng = np.random.default_rng(15)
    params = [nps_auv()] + [dispersed_params(rng) for _ in range(2)]
    limits = [dispersed_limits(rng) for _ in range(3)]
    currents = np.array([(0.0, 0.0, 0.0)] + [dispersed_current(rng) for _ in range(2)])
    res = _fly_both(params, limits, currents, 3000, rng)      # about 15 s on one idle core
    _check(*res)
    xs_s = res[0]
    # the dispersions matter: the vehicles end far apart (the comparison is not of B equal vehicles)
    assert np.ptp(xs_s[-1, :, 6]) > 10.0


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(0.0, 0.4), B=st.integers(1, 5))
def test_batch_equals_scalar_any_dispersion(seed, frac, B):
    rng = np.random.default_rng(seed)
    params = [dispersed_params(rng, frac) for _ in range(B)]
    limits = [dispersed_limits(rng) for _ in range(B)]
    currents = np.array([dispersed_current(rng) for _ in range(B)])
    _check(*_fly_both(params, limits, currents, 60, rng))


def test_derivatives_mixed_switches():
    """Vehicles with the cross-flow, propulsion or wash switched off, the drag-only bow rudder and the free
    rigid body, side by side in one batch, at random states: each column equals the scalar derivative."""
    base = nps_auv()
    params = [base, nps_auv(crossflow=False), nps_auv(prop_wash=False), nps_auv(bow_rudder="drag_only"),
              rigid_body_only(), dataclasses.replace(base, propulsion=False)]
    rng = np.random.default_rng(3)
    bp = BatchParams(params)
    B = len(params)
    for _ in range(50):
        x = rng.normal(0, 1, (12, B))
        x[0] = rng.choice([rng.uniform(-3, 3), 0.0, 5e-4])      # also |u| below the wash threshold
        x[1:3] *= rng.choice([1.0, 0.0])                         # and no cross-flow velocity
        u = np.vstack([rng.uniform(-0.4, 0.4, (4, B)), rng.uniform(-750, 750, (1, B))])
        cur = rng.normal(0, 0.3, (3, B))
        out = batch_derivatives(bp, x, u, np.empty((12, B)), cur)
        for i, p in enumerate(params):
            ref = auv_derivatives(p, x[:, i], u[:, i], None, tuple(cur[:, i]))
            np.testing.assert_allclose(out[:, i], ref, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("mode", ["analytic", "difference"])
def test_sensors_equal_scalar_models(mode):
    """Vehicle i's measurements (noise stream, bias, current, z_dot mode) equal a scalar SensorModel's with
    vehicle i's seed, across the noise blocks' boundaries."""
    rng = np.random.default_rng(8)
    B, n = 4, 40
    stds = [None, {"x_ft": 0.5, "psi_rad": 0.01, "zdot_fps": 0.02}, rng.uniform(0, 0.1, 14), {"u_fps": 0.05}]
    biases = [None, {"z_ft": 0.3}, rng.uniform(-0.1, 0.1, 14), None]
    seeds = [1, 2, np.random.SeedSequence(77).spawn(1)[0], 4]
    curs = np.array([dispersed_current(rng) for _ in range(B)])
    scal = [SensorModel(noise_std=s, seed=sd, zdot_mode=mode, current_ned_fps=c, bias=b)
            for s, b, sd, c in zip(stds, biases, seeds, curs)]
    std_rows = np.array([m.noise_std for m in scal])
    bias_rows = np.array([m.bias if m.bias is not None else np.zeros(14) for m in scal])
    bat = BatchSensors(B, noise_std=std_rows, bias=bias_rows, seeds=seeds, zdot_mode=mode, current_ned_fps=curs,
                       block_ticks=7)
    for _ in range(2):                      # and again after reset: the streams restart from the seeds
        for k in range(n):
            x = rng.normal(0, 1, (12, B))
            got = bat.measure(x, ts_s=TS_S)
            for i, m in enumerate(scal):
                np.testing.assert_array_equal(got[:, i], m.measure(x[:, i], ts_s=TS_S))
        bat.reset()
        for m in scal:
            m.reset()


def test_scalar_sensor_bias_default_off_and_checked():
    x = np.arange(12, dtype=float) * 0.01
    a = SensorModel(seed=1).measure(x)
    b = SensorModel(seed=1, bias={"z_ft": 0.25}).measure(x)
    assert b[8] - a[8] == pytest.approx(0.25, abs=1e-15)
    assert np.array_equal(np.delete(a, 8), np.delete(b, 8))
    with pytest.raises(ValueError, match="unknown sensor field 'depth'"):
        SensorModel(bias={"depth": 1.0})
    with pytest.raises(ValueError, match="finite"):
        SensorModel(bias=[np.nan] * 14)


def test_bad_batch_input():
    with pytest.raises(ValueError, match="at least one vehicle"):
        BatchParams([])
    with pytest.raises(ValueError, match="x0 must have shape"):
        BatchPlant([nps_auv()] * 2, np.zeros((3, 12)), BatchActuators(B=2))
    with pytest.raises(ValueError, match="actuators are for 3 vehicles"):
        BatchPlant([nps_auv()] * 2, np.zeros(12), BatchActuators(B=3))
    with pytest.raises(ValueError, match="shape"):
        BatchActuators(B=2).command(np.zeros((2, 5)))


def test_diverged_vehicle_stays_in_its_column():
    """A vehicle whose state became non-finite does not touch the others (they still equal the scalar plant)."""
    params = [nps_auv()] * 3
    inits = [trim_point(p, 2.0) for p in params]
    batch = BatchPlant(params, np.array([x for x, _ in inits]), BatchActuators(B=3, initial=inits[0][1]))
    ref = AuvPlant(params[0], x0=inits[0][0], actuators=ActuatorModel(initial=inits[0][1], strict=False))
    cmd = np.array([0.2, -0.2, 0.1, -0.05, 500.0])
    batch.X[:, 1] = np.nan
    batch.X[0, 2] = np.inf
    for _ in range(20):
        batch.command(np.tile(cmd, (3, 1)))
        ref.command(cmd)
        batch.step(TS_S)
        ref.step(TS_S)
    np.testing.assert_array_equal(batch.x[0], ref.x)
    assert not np.all(np.isfinite(batch.x[1])) and not np.all(np.isfinite(batch.x[2]))
