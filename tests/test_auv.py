"""NPS AUV plant: equilibrium, linear gains against closed forms, nonlinear turn, integrator, energy."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_plant.auv import (SDV_COEFFICIENTS, AuvPlant, auv_derivatives, kinetic_energy, nps_auv,
                           rigid_body_only)
from sim_plant.integrators import Rk4
from sim_plant.trim import channel_transfer_functions, steady_turn, trim_point, trim_rpm

C = SDV_COEFFICIENTS
M_PRIME = 0.073276
L_FT = 7.0
U0 = 2.0


@pytest.fixture(scope="module")
def params():
    return nps_auv()


@pytest.fixture(scope="module")
def tfs(params):
    return channel_transfer_functions(params, U0)


def test_trim_is_exact_equilibrium(params):
    x0, u0 = trim_point(params, U0)
    assert u0[4] == pytest.approx(U0 / 0.0045804, rel=1e-12)  # u = c n
    xd = auv_derivatives(params, x0, u0)
    # every derivative but x_dot = u vanishes
    assert xd[6] == pytest.approx(U0, abs=1e-15)
    assert np.abs(np.delete(xd, 6)).max() < 1e-9
    # and the vehicle holds it over 100 s of simulation
    plant = AuvPlant(params, speed_fps=U0)
    for _ in range(200):
        plant.step(0.5)
    assert plant.x[0] == pytest.approx(U0, abs=1e-9)
    assert np.abs(plant.x[[1, 2, 3, 4, 5, 7, 8, 9, 10, 11]]).max() < 1e-9
    assert plant.x[6] == pytest.approx(100.0 * U0, abs=1e-7)


def test_trim_speeds_match_c_times_n(params):
    # reference section 5: 0.504, 2.00, 3.435 ft/s at 110, 437, 750 rpm
    for u, n in ((0.504, 110.0), (3.435, 750.0)):
        assert trim_rpm(params, u) == pytest.approx(n, rel=2e-3)
    with pytest.raises(ValueError):
        trim_rpm(params, -1.0)


def test_course_dc_gain_matches_closed_form(tfs):
    num = C["Ndr"] * C["Yv"] - C["Nv"] * C["Ydr"]
    den = C["Nr"] * C["Yv"] - C["Nv"] * (C["Yr"] - M_PRIME)
    closed = -num / den * U0 / L_FT
    assert closed == pytest.approx(-0.33484, rel=1e-4)
    assert tfs["course"]["dc_gain"] == pytest.approx(closed, rel=1e-4)
    assert tfs["course"]["dc_gain"] == pytest.approx(-0.3348, rel=0.02)
    # the reduced transfer function keeps the DC gain and the sway-yaw poles -0.1500, -0.5490
    n, d = tfs["course"]["num"], tfs["course"]["den"]
    assert n[-1] / d[-1] == pytest.approx(tfs["course"]["dc_gain"], rel=1e-3)
    poles = sorted(p[0] for p in tfs["course"]["poles"] if abs(p[1]) < 1e-9)
    assert poles == pytest.approx([-0.5490, -0.1500], abs=2e-3)


def _depth_closed_form(zg):
    g = 32.174
    zs, zw, ms, muw = C["Zds"], C["Zw"], C["Mds"], C["Muw"]
    return -U0 * zs / zw - U0 ** 3 * (ms - muw * zs / zw) / (zg * M_PRIME * g)


@pytest.mark.parametrize("zg, expected", [(0.0864, 2.080), (0.0806, 2.265)])
def test_depth_dc_gain(zg, expected):
    tf = channel_transfer_functions(nps_auv(zG_ft=zg), U0)
    assert tf["depth"]["dc_gain"] == pytest.approx(expected, rel=0.03)
    # closed form neglects only the small product-of-inertia coupling
    assert tf["depth"]["dc_gain"] == pytest.approx(_depth_closed_form(zg), rel=2e-3)


def test_surge_dc_gain_and_pole(tfs):
    assert tfs["surge"]["dc_gain"] == pytest.approx(0.0045804, rel=0.01)
    assert tfs["surge"]["dc_gain"] == pytest.approx(0.0045804, rel=1e-6)
    # closed-form surge pole 2 Cd0 U / (L (m' - X'udot)) = 0.1566 (thesis fit)
    pole = 2 * 0.022164 * U0 / (L_FT * (M_PRIME - C["Xudot"]))
    assert pole == pytest.approx(0.1566, rel=2e-3)
    real = [p[0] for p in tfs["surge"]["poles"] if abs(p[1]) < 1e-9]
    assert min(abs(r + pole) for r in real) < 2e-3 * pole


def test_signs_nonlinear(params):
    # +stern rudder turns to port; +stern planes dive; +bow planes rise
    for idx, check in ((0, lambda x, xd: xd[11] < -0.01), (2, lambda x, xd: xd[8] > 0.05),
                       (3, lambda x, xd: xd[8] < -0.01)):
        plant = AuvPlant(params, speed_fps=U0)
        cmd = plant.actuators.commanded.copy()
        cmd[idx] = 0.1
        plant.command(cmd)
        for _ in range(60):
            plant.step(0.5)
        assert check(plant.x, plant.derivatives()), idx


def test_bow_rudder_assumption(params):
    # mirror: +bow rudder alone yaws opposite to +stern rudder; bow = -stern adds, same direction
    base = channel_transfer_functions(params, U0)["course"]["dc_gain"]
    comb = channel_transfer_functions(params, U0, bow="opposite")["course"]["dc_gain"]
    assert comb < base < 0
    # the side forces cancel, so the yaw DC is N'-only: -(N'dr - N'db) Y'v / den
    ndb = 0.283 * C["Ydr"]
    den = C["Nr"] * C["Yv"] - C["Nv"] * (C["Yr"] - M_PRIME)
    assert comb == pytest.approx(-(C["Ndr"] - ndb) * C["Yv"] / den * U0 / L_FT, rel=1e-3)
    drag_only = nps_auv(bow_rudder="drag_only")
    assert channel_transfer_functions(drag_only, U0, bow="opposite")["course"]["dc_gain"] == \
        pytest.approx(base, rel=1e-6)
    with pytest.raises(ValueError):
        nps_auv(bow_rudder="sideways")


def test_steady_turn_full_rudder(params):
    st = steady_turn(params, U0, 0.4)
    assert st["residual"] < 1e-8
    assert st["turn_rate_rad_s"] == pytest.approx(-0.0919, rel=0.02)
    assert st["u_fps"] == pytest.approx(1.79, abs=0.01)
    small = steady_turn(params, U0, 0.05)
    assert small["turn_rate_rad_s"] == pytest.approx(-0.0160, rel=0.02)
    # cross-flow off (reference: -0.107)
    assert steady_turn(nps_auv(crossflow=False), U0, 0.4)["turn_rate_rad_s"] == pytest.approx(-0.107, rel=0.02)
    # combined bow = -stern turns the same way, harder
    comb = steady_turn(params, U0, 0.4, bow="opposite")
    assert comb["turn_rate_rad_s"] < st["turn_rate_rad_s"] < 0


def test_reference_nonlinear_values_pure_scaling():
    # reference section 5 was computed with zG = 0.0806 ft
    p = nps_auv(zG_ft=0.0806)
    st = steady_turn(p, U0, 0.4)
    assert st["turn_rate_rad_s"] == pytest.approx(-0.0919, rel=0.01)
    assert st["phi_rad"] == pytest.approx(0.034, abs=0.001)
    assert st["theta_rad"] == pytest.approx(-0.058, abs=0.001)
    for ds, zdot, theta in ((0.05, 0.113, -0.069), (0.4, 0.82, -0.53)):
        plant = AuvPlant(p, speed_fps=U0)
        c = plant.actuators.commanded.copy()
        c[2] = ds
        plant.command(c)
        for _ in range(300):
            plant.step(1.0)
        assert plant.derivatives()[8] == pytest.approx(zdot, rel=0.01)
        assert plant.x[10] == pytest.approx(theta, abs=0.005)


def _square(t, amp, w):
    return amp if math.sin(w * t) >= 0.0 else -amp


def test_rk4_against_solve_ivp_300s(params):
    ts = 0.5
    nper = 600
    x0, u0 = trim_point(params, U0)
    cmds = []
    for k in range(nper):
        t = k * ts
        u = u0.copy()
        u[0] = _square(t, 0.4, 0.075)
        u[2] = _square(t, 0.2, 0.025)
        cmds.append(u)
    # RK4, 10 sub-steps per control period
    ua = np.zeros(5)
    rk = Rk4(lambda t, x, out: auv_derivatives(params, x, ua, out), 12)
    x = x0.copy()
    for k in range(nper):
        ua[:] = cmds[k]
        rk.step(k * ts, x, ts, nsub=10)
    # solve_ivp over the constant-input segments
    xr = x0.copy()
    k = 0
    while k < nper:
        j = k
        while j + 1 < nper and np.array_equal(cmds[j + 1], cmds[k]):
            j += 1
        uk = cmds[k]
        sol = solve_ivp(lambda t, xx: auv_derivatives(params, xx, uk), (k * ts, (j + 1) * ts), xr,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success
        xr = sol.y[:, -1]
        k = j + 1
    pos_err = float(np.linalg.norm(x[6:9] - xr[6:9]))
    print(f"RK4 (h=0.05 s) vs DOP853 rtol 1e-10 after 300 s: position error {pos_err:.3e} ft")
    assert pos_err < 0.01
    assert abs(x[11] - xr[11]) < 1e-4
    # it was a manoeuvre: the vehicle turned and dived
    assert abs(xr[8]) > 1.0 and np.ptp([c[0] for c in cmds]) == pytest.approx(0.8)


def test_rigid_body_kinetic_energy_conserved():
    p = rigid_body_only()
    rng = np.random.default_rng(7)
    x = np.zeros(12)
    x[:3] = rng.normal(0, 1.0, 3)
    x[3:6] = rng.normal(0, 0.3, 3)
    ua = np.zeros(5)
    assert np.abs(auv_derivatives(p, np.zeros(12), ua)).max() == 0.0
    e0 = kinetic_energy(p, x)
    rk = Rk4(lambda t, xx, out: auv_derivatives(p, xx, ua, out), 12)
    h = 0.01
    energies = []
    for k in range(10000):
        rk.step(k * h, x, h)
        if k % 1000 == 999:
            energies.append(kinetic_energy(p, x))
    rel = max(abs(e - e0) for e in energies) / e0
    print(f"rigid body: relative kinetic-energy drift over 100 s {rel:.2e}")
    assert rel < 1e-6
    # the motion is not trivial: the body rates changed
    assert np.linalg.norm(x[3:6]) > 0.05


def test_rigid_body_energy_catches_coriolis_sign_slip():
    # an independent check that the energy test is sensitive: flip one Coriolis term (S2's heave slip)
    p = rigid_body_only()
    d = p._d
    rng = np.random.default_rng(7)
    x = np.zeros(12)
    x[:3] = rng.normal(0, 1.0, 3)
    x[3:6] = rng.normal(0, 0.3, 3)
    ua = np.zeros(5)

    def slipped(t, xx, out):
        auv_derivatives(p, xx, ua, out)
        u, v, w, pp, q, r = xx[:6]
        dz = 2.0 * d.m * (v * pp - u * q)  # -m(vp - uq) written as +m(vp - uq)
        out[:6] += d.minv[:, 2] * dz
        return out

    e0 = kinetic_energy(p, x)
    rk = Rk4(slipped, 12)
    for k in range(2000):
        rk.step(k * 0.01, x, 0.01)
    assert abs(kinetic_energy(p, x) - e0) / e0 > 1e-3


def test_mass_matrix_symmetric_positive(params):
    m = params.mass_matrix
    assert np.allclose(m, m.T, rtol=0, atol=1e-12 * np.abs(m).max())
    assert np.all(np.linalg.eigvalsh(m) > 0)
    assert np.allclose(params.minv @ m, np.eye(6), atol=1e-12)
    assert params.m_slug == pytest.approx(24.380, rel=1e-4)
    assert params.Ix == pytest.approx(15.890, rel=1e-3)
    assert params.Iy == pytest.approx(105.93, rel=1e-3)


def test_rho_cancels_for_neutral_vehicle():
    a = channel_transfer_functions(nps_auv(rho_slug_ft3=1.94), U0)
    b = channel_transfer_functions(nps_auv(rho_slug_ft3=1.99), U0)
    for ch in ("course", "depth", "surge"):
        assert a[ch]["dc_gain"] == pytest.approx(b[ch]["dc_gain"], rel=1e-6)


def test_params_variants():
    p = nps_auv()
    q = dataclasses.replace(p, zG_ft=0.0806)
    assert q._d.zG == 0.0806 and p._d.zG == 0.0864
    with pytest.raises(ValueError):
        dataclasses.replace(p, coef={"Xbogus": 1.0})
