"""Reference-point generators: Table 4-4 style rate schedules and Table 4-5 style timed waypoints.

Both kinds become one **segment table** at mission-load time (:func:`build_segments`, may allocate):
row i holds [t_i, x_i, y_i, z_i, psi_i, u_i, r_i, zdot_i]: from t_i on, the point starts at
(x_i, y_i, z_i, psi_i) and moves at speed u_i (ft/s) with course rate r_i (rad/s) and depth rate
zdot_i (ft/s). The per-tick :func:`reference_at` (step code, allocation-free) evaluates the posture in
closed form at the mission time t, so no integration error accumulates and a jump of the mission clock
(set-current) is exact.

- Schedule: segment starts are found by integrating each row's constant rates exactly (circular arcs:
  psi = psi_i + r dt, x = x_i + u/r (sin psi - sin psi_i), y = y_i - u/r (cos psi - cos psi_i)).
- Waypoints: leg i goes from waypoint i to i+1 with r = 0, heading atan2(dy, dx) (the previous heading
  for a purely vertical leg), speed sqrt(dx^2 + dy^2) / dt, depth rate dz / dt, so the point arrives at
  each waypoint at its time. After the last waypoint the last leg's velocity is kept; before the first
  waypoint's time the point waits at the first waypoint (speed 0).
"""
from __future__ import annotations

import math

import numpy as np

from ..fw_math import f32, sincos_f32

__all__ = ["build_segments", "reference_at", "reference_at_f32", "SEG_COLS"]

_F_1E9 = f32(1e-9)

SEG_COLS = ("t_s", "x_ft", "y_ft", "z_ft", "psi_rad", "u_fps", "r_rps", "zdot_fps")


def _arc(x, y, z, psi, u, r, zd, dt):
    if abs(r) * dt > 1e-9:
        p1 = psi + r * dt
        return (x + u / r * (math.sin(p1) - math.sin(psi)), y - u / r * (math.cos(p1) - math.cos(psi)),
                z + zd * dt, p1)
    return x + u * dt * math.cos(psi), y + u * dt * math.sin(psi), z + zd * dt, psi + r * dt


def build_segments(kind: int, items, start=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """Segment table (n, 8) float64 for a schedule (kind 0) or waypoint (kind 1) mission.

    Parameters
    ----------
    kind : int
        0 schedule rows (t_s, course_rate_rps, depth_rate_fps, speed_fps); 1 waypoints (t_s, x, y, z).
    items : sequence of 4-tuples
        Already validated (see :mod:`firmware_py.vehicle.mission`).
    start : 4-tuple
        Schedule start posture (x_ft, y_ft, z_ft, psi_rad); ignored for waypoints.
    """
    rows = []
    if kind == 0:
        x, y, z, psi = (float(v) for v in start)
        for i, (t, r, zd, u) in enumerate(items):
            if i:
                tp, rp, zdp, up = items[i - 1]
                x, y, z, psi = _arc(x, y, z, psi, up, rp, zdp, t - tp)
            rows.append((t, x, y, z, psi, u, r, zd))
    else:
        psi = 0.0
        wps = list(items)
        for i in range(len(wps) - 1):
            t0, x0, y0, z0 = wps[i]
            t1, x1, y1, z1 = wps[i + 1]
            dx, dy, dt = x1 - x0, y1 - y0, t1 - t0
            dist = math.hypot(dx, dy)
            if dist > 1e-9:
                psi = math.atan2(dy, dx)
            rows.append((t0, x0, y0, z0, psi, dist / dt, 0.0, (z1 - z0) / dt))
        tl, xl, yl, zl = wps[-1]
        last = rows[-1]
        rows.append((tl, xl, yl, zl, last[4], last[5], 0.0, last[7]))
    return np.array(rows, dtype=np.float64).reshape(-1, 8)


def reference_at(seg, n_seg: int, t_s: float, out, sin=math.sin, cos=math.cos) -> int:
    """Reference posture and rates at mission time ``t_s`` (step code).

    Parameters
    ----------
    seg : numpy.ndarray
        Segment table (capacity >= n_seg rows, 8 columns).
    n_seg : int
        Rows in use.
    t_s : float
        Mission time (s).
    out : numpy.ndarray
        (7,) receives [x, y, z, psi, u_ref, r_ref, zdot_ref].
    sin, cos : callable
        The sine and cosine (default :mod:`math`'s; the fx32 build: :mod:`firmware_py.fw_math`'s).

    Returns
    -------
    int
        Index of the active segment.
    """
    i = 0
    while i + 1 < n_seg and t_s >= float(seg[i + 1, 0]):
        i += 1
    t0 = float(seg[i, 0])
    x, y, z, psi = float(seg[i, 1]), float(seg[i, 2]), float(seg[i, 3]), float(seg[i, 4])
    u, r, zd = float(seg[i, 5]), float(seg[i, 6]), float(seg[i, 7])
    dt = t_s - t0
    if dt < 0.0:            # before the mission's first time: wait at the start
        dt, u, r, zd = 0.0, 0.0, 0.0, 0.0
    if abs(r) * dt > 1e-9:
        p1 = psi + r * dt
        out[0] = x + u / r * (sin(p1) - sin(psi))
        out[1] = y - u / r * (cos(p1) - cos(psi))
        out[3] = p1
    else:
        out[0] = x + u * dt * cos(psi)
        out[1] = y + u * dt * sin(psi)
        out[3] = psi
    out[2] = z + zd * dt
    out[4] = u
    out[5] = r
    out[6] = zd
    return i


def reference_at_f32(seg, n_seg: int, t_s: float, out, cache) -> int:
    """:func:`reference_at` in float32 (``seg`` and ``out`` float32, ``t_s`` a float32 value), as vehicle.c's f32
    instance; ``cache`` a list [segment index, sin psi_i, cos psi_i, sin psi_ref, cos psi_ref] the caller keeps
    (index -1: empty; reset it when the table changes): the segment heading's sine and cosine are computed once
    per segment (the same bits as every tick: the kernel is deterministic), those of the returned heading
    ``out[3]`` are left in it for the error posture."""
    i = 0
    while i + 1 < n_seg and t_s >= float(seg[i + 1, 0]):
        i += 1
    t0 = float(seg[i, 0])
    x, y, z, psi = float(seg[i, 1]), float(seg[i, 2]), float(seg[i, 3]), float(seg[i, 4])
    u, r, zd = float(seg[i, 5]), float(seg[i, 6]), float(seg[i, 7])
    dt = f32(t_s - t0)
    if dt < 0.0:            # before the mission's first time: wait at the start
        dt, u, r, zd = 0.0, 0.0, 0.0, 0.0
    if cache[0] != i:
        cache[0] = i
        cache[1], cache[2] = sincos_f32(psi)
    s0, c0 = cache[1], cache[2]
    if f32(abs(r) * dt) > _F_1E9:
        p1 = f32(psi + f32(r * dt))
        s1, c1 = sincos_f32(p1)
        q = f32(u / r)
        out[0] = x + f32(q * f32(s1 - s0))      # the store into float32 rounds the last operation
        out[1] = y - f32(q * f32(c1 - c0))
        out[3] = p1
        cache[3], cache[4] = s1, c1
    else:
        ud = f32(u * dt)
        out[0] = x + f32(ud * c0)
        out[1] = y + f32(ud * s0)
        out[3] = psi
        cache[3], cache[4] = s0, c0
    out[2] = z + f32(zd * dt)
    out[4] = u
    out[5] = r
    out[6] = zd
    return i
