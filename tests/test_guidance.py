"""Path follower (eq. 4-8, 4-9, 4-12, 4-13) and reference-point generators."""
import math

import numpy as np
import pytest

from firmware_py.guidance import build_segments, commands, error_posture, reference_at, wrap_pi
from firmware_py.vehicle.mission import thesis_schedule, thesis_waypoints


def test_error_posture_is_the_rotated_difference():
    out = np.zeros(4)
    psi = 0.7
    error_posture(1.0, 2.0, 3.0, psi, 11.0, -3.0, 8.0, psi + 0.2, 0.0, out)
    dx, dy = 10.0, -5.0
    assert out[0] == pytest.approx(math.cos(psi) * dx + math.sin(psi) * dy, abs=1e-12)
    assert out[1] == pytest.approx(-math.sin(psi) * dx + math.cos(psi) * dy, abs=1e-12)
    assert out[2] == pytest.approx(0.2, abs=1e-12)
    assert out[3] == pytest.approx(5.0, abs=1e-12)
    # the rotation keeps the distance
    assert math.hypot(out[0], out[1]) == pytest.approx(math.hypot(dx, dy), rel=1e-12)


def test_look_ahead_point_is_r0_behind_along_the_reference_heading():
    out = np.zeros(4)
    error_posture(0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 6.0, out)
    assert out[0] == pytest.approx(4.0) and out[1] == pytest.approx(0.0, abs=1e-12)
    error_posture(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.0, math.pi / 2, 6.0, out)
    assert out[1] == pytest.approx(4.0) and out[0] == pytest.approx(0.0, abs=1e-12)


def test_heading_error_is_wrapped():
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    out = np.zeros(4)
    error_posture(0, 0, 0, -3.0, 0, 0, 0, 3.0, 0.0, out)
    assert out[2] == pytest.approx(6.0 - 2 * math.pi)


def test_commands_match_eq_4_8_and_limits():
    err = np.array([2.0, -3.0, 0.3, 4.0])
    out = np.zeros(3)
    commands(err, 2.0, 0.05, 0.1, 0.5, 0.1, 0.63, 0.5, 0.0, 5.0, 1.0, 5.0, out)
    assert out[0] == pytest.approx(2.0 * math.cos(0.3) + 0.5 * 2.0)
    assert out[1] == pytest.approx(0.05 + 2.0 * (0.1 * -3.0 + 0.63 * math.sin(0.3)))
    assert out[2] == pytest.approx(0.1 + 0.5 * 4.0)
    commands(np.array([-100.0, 100.0, 0.0, -100.0]), 2.0, 0.0, 0.0, 0.5, 0.1, 0.63, 0.5, 0.0, 5.0, 1.0, 5.0, out)
    assert list(out) == [0.0, 1.0, -5.0]


def test_cross_track_error_follows_the_critically_damped_closed_form():
    # unicycle that follows u and r exactly; a straight reference along x at v; eq. 4-12 with K_psi = 2 sqrt(Ky)
    v, ky = 2.0, 0.1
    kpsi = 2 * math.sqrt(ky)
    h = 0.001
    x, y, psi = 0.0, 0.5, 0.0    # small offset, aligned heading: y(0) = y0, y'(0) = 0
    xr = 0.0
    err = np.zeros(4)
    cmd = np.zeros(3)
    a = v * math.sqrt(ky)
    worst = 0.0
    for k in range(int(30 / h)):
        t = k * h
        error_posture(x, y, 0.0, psi, xr, 0.0, 0.0, 0.0, 0.0, err)
        commands(err, v, 0.0, 0.0, 0.5, ky, kpsi, 0.5, 0.0, 5.0, 10.0, 5.0, cmd)
        y_cf = 0.5 * (1 + a * t) * math.exp(-a * t)
        worst = max(worst, abs(y - y_cf))
        x += cmd[0] * math.cos(psi) * h
        y += cmd[0] * math.sin(psi) * h
        psi += cmd[1] * h
        xr += v * h
    assert worst < 0.02 * 0.5          # within 2 % of the initial offset (linearization, Euler h = 1 ms)
    assert abs(y) < 1e-3


def test_schedule_segments_match_a_fine_numerical_integration():
    rows = thesis_schedule()
    seg = build_segments(0, rows, (20.0, 20.0, 20.0, 0.0))
    out = np.zeros(7)
    # independent path: Euler integration of the rates at 1 ms
    h = 0.001
    x, y, z, psi = 20.0, 20.0, 20.0, 0.0
    checks = {int(t * 1000): None for t in (10, 80, 100, 107, 150, 230, 299)}
    for k in range(300_000):
        t = k * h
        i = max(j for j, r in enumerate(rows) if r.t_s <= t + 1e-12)
        _, r_, zd, u = rows[i]
        if k in checks:
            idx = reference_at(seg, seg.shape[0], t, out)
            assert idx == i
            assert out[0] == pytest.approx(x, abs=0.02) and out[1] == pytest.approx(y, abs=0.02)
            assert out[2] == pytest.approx(z, abs=1e-6) and out[3] == pytest.approx(psi, abs=1e-6)
        psi_mid = psi + 0.5 * r_ * h
        x += u * math.cos(psi_mid) * h
        y += u * math.sin(psi_mid) * h
        z += zd * h
        psi += r_ * h


def test_waypoints_are_reached_at_their_times_and_the_last_leg_continues():
    wps = thesis_waypoints()
    seg = build_segments(1, wps)
    out = np.zeros(7)
    for w in wps:
        reference_at(seg, seg.shape[0], w.t_s, out)
        assert (out[0], out[1], out[2]) == pytest.approx((w.x_ft, w.y_ft, w.z_ft), abs=1e-9)
    reference_at(seg, seg.shape[0], 40.0, out)           # first leg: 140 ft in 75 s along +x
    assert out[4] == pytest.approx(140 / 75) and out[3] == pytest.approx(0.0)
    assert out[6] == pytest.approx(5 / 75)
    reference_at(seg, seg.shape[0], 260.0, out)          # beyond the last: 150 ft in 50 s toward -y
    assert out[1] == pytest.approx(-80.0 - 3.0 * 10.0) and out[3] == pytest.approx(-math.pi / 2)
