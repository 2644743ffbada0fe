"""Batched NPS AUV: the 6-DOF plant, actuators and sensors of B vehicles evaluated at once, numpy over the batch.

Each vehicle has its own parameter set (every :class:`sim_plant.auv.AuvParams` field may differ), its own
actuator limits and lag, its own water current, its own sensor noise, bias and random stream. The batch is
the scalar models of :mod:`sim_plant.auv`, :mod:`sim_plant.actuators` and :mod:`sim_plant.sensors` written
over arrays with the same operations in the same order, so vehicle i of a batch reproduces a scalar
:class:`~sim_plant.auv.AuvPlant` / :class:`~sim_plant.sensors.SensorModel` with vehicle i's settings (bit for
bit where numpy's ``sin``, ``cos``, ``sqrt`` and ``exp`` round as the C library does, as on x86-64 without
AVX-512; within 1e-12 otherwise: ``tests/test_batch_plant.py`` checks it).

Layout: states are stored as (12, B) and actuator vectors as (5, B), so one state component of all vehicles
is one contiguous row; the public accessors (:attr:`BatchPlant.x`, :meth:`BatchPlant.command`) take and give
(B, 12) and (B, 5) like a stack of scalar vectors.
"""
from __future__ import annotations

import math

import numpy as np

from .actuators import ActuatorLimits
from .auv import AuvParams, nps_auv
from .integrators import Rk4
from .sensors import SENSOR_FIELDS, SENSOR_INDEX

__all__ = ["BatchParams", "batch_derivatives", "BatchActuators", "BatchSensors", "BatchPlant"]

# _Derived attributes stacked per vehicle: name -> length of the tuple (0: a scalar)
_STACKED = {
    "q2": 0, "q3": 0, "q4": 0, "q5": 0, "half_rho": 0, "m": 0, "xG": 0, "yG": 0, "zG": 0,
    "Ix": 0, "Iy": 0, "Iz": 0, "Ixy": 0, "Iyz": 0, "Ixz": 0, "WmB": 0, "xGB": 0, "yGB": 0, "zGB": 0,
    "X3": 3, "X4": 4, "X2": 2, "Xc3": 3, "Xc2": 6, "Xn": 3,
    "Y2": 2, "Y3": 5, "Y4": 2, "Ydr": 0,
    "Z2": 2, "Z3": 3, "Z4": 3, "Zc": 2, "Zn": 3,
    "K3": 2, "K4": 5, "K5": 2, "Kn": 0, "Kc": 2,
    "M3": 2, "M4": 3, "M5": 3, "Mn": 3, "Mc": 2,
    "N3": 2, "N4": 5, "N5": 2, "Nc": 2,
    "Ydb": 0, "Ndb": 0, "prop_k": 0, "prop_c": 0, "Ct1": 0, "eps_den": 0,
}


class BatchParams:
    """The derived constants of B parameter sets stacked over the batch (last axis = vehicle).

    Parameters
    ----------
    params : sequence of AuvParams
        One parameter set per vehicle (B >= 1).

    Notes
    -----
    Scalars become arrays (B,), the coefficient tuples arrays (k, B) (so ``X3[0]`` is a row), the inverse
    mass matrix (6, 6, B) and the cross-flow stations (n_stations, B); vehicles with fewer stations (or with
    the cross-flow off) are padded with zero-weight stations and masked.
    """

    def __init__(self, params):
        params = list(params)
        if not params:
            raise ValueError("a batch needs at least one vehicle")
        for p in params:
            if not isinstance(p, AuvParams):
                raise ValueError(f"batch parameters must be AuvParams, not {type(p).__name__}")
        self.B = len(params)
        ds = [p._d for p in params]
        for name, n in _STACKED.items():
            if n == 0:
                arr = np.array([float(getattr(d, name)) for d in ds])
            else:
                arr = np.array([[float(v) for v in getattr(d, name)] for d in ds]).T.copy()
            setattr(self, name, arr)
        self.minv = np.ascontiguousarray(np.stack([d.minv for d in ds], axis=-1))   # (6, 6, B)
        self.propulsion = np.array([d.propulsion for d in ds])
        self.prop_wash = np.array([d.prop_wash for d in ds])
        self.crossflow = np.array([d.crossflow for d in ds])
        self.any_propulsion = bool(self.propulsion.any())
        self.all_propulsion = bool(self.propulsion.all())
        self.any_crossflow = bool(self.crossflow.any())
        self.hr = np.where(self.crossflow, self.half_rho, 0.0)      # 0: that vehicle's cross-flow is off
        nst = max((len(d.xf) for d in ds if d.crossflow), default=0)
        xf = np.zeros((4, nst, self.B))           # xs, Cdy h, Cdz b, weight; padding has weight 0
        for j, d in enumerate(ds):
            if d.crossflow:
                for s, row in enumerate(d.xf):
                    xf[:, s, j] = row
        self.xf = (xf[0].copy(), xf[1].copy(), xf[2].copy(), xf[3].copy())       # each (n_stations, B)


def batch_derivatives(bp: BatchParams, x, u_act, out, current_ned_fps):
    """State derivatives of B vehicles: :func:`sim_plant.auv.auv_derivatives` over the batch.

    Parameters
    ----------
    bp : BatchParams
    x : ndarray (12, B)
        States, one column per vehicle.
    u_act : ndarray (5, B)
        Actual actuator positions (rad, RPM).
    out : ndarray (12, B)
        Written in place and returned.
    current_ned_fps : ndarray (3, B)
        Earth-frame water current per vehicle (zeros: none).

    Notes
    -----
    The expressions are the scalar function's, term for term and in its order, so each column rounds as the
    scalar evaluation does; the scalar branches become masks.
    """
    d = bp
    u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    phi, th, psi = x[9], x[10], x[11]
    dr, db, ds, dbow, n = u_act[0], u_act[1], u_act[2], u_act[3], u_act[4]
    dbp = 2.0 * dbow

    sph, cph = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(th), np.cos(th)
    sps, cps = np.sin(psi), np.cos(psi)
    m, xG, yG, zG = d.m, d.xG, d.yG, d.zG
    Ix, Iy, Iz, Ixy, Iyz, Ixz = d.Ix, d.Iy, d.Iz, d.Ixy, d.Iyz, d.Ixz
    uu = u * u

    if d.any_propulsion:
        cn = d.prop_c * n
        Xprop = d.prop_k * (cn * np.abs(cn) - u * np.abs(u))
        wash = d.prop_wash & (np.abs(u) > 1e-3)
        eta = cn / np.where(wash, u, 1.0)
        Ct = d.Ct1 * np.abs(eta) * eta
        sgn = np.where(n >= 0.0, 1.0, -1.0) * np.where(u >= 0.0, 1.0, -1.0)
        eps = -1.0 + sgn * (np.sqrt(np.maximum(Ct + 1.0, 0.0)) - 1.0) / d.eps_den
        if d.all_propulsion:
            eps = np.where(wash, eps, 0.0)
        else:
            eps = np.where(wash & d.propulsion, eps, 0.0)
            Xprop = np.where(d.propulsion, Xprop, 0.0)
    else:
        Xprop = eps = np.zeros_like(u)

    if d.any_crossflow:
        # all stations at once (n_stations, B); the sums over the stations then run station by station as the
        # scalar loop does (a reduction over the outer axis is sequential; -sum equals the scalar's 0 - t0 - t1 ...)
        xs, ch, cb, wt = d.xf
        vx = v + xs * r
        wx = w - xs * q
        ucf = np.sqrt(vx * vx + wx * wx)
        live = ucf > 1e-9
        if live.all():
            dd = (ch * vx * vx + cb * wx * wx) * wt / ucf
        else:
            dd = np.where(live, (ch * vx * vx + cb * wx * wx) * wt / np.where(live, ucf, 1.0), 0.0)
        ty = dd * vx
        tz = dd * wx
        hr = d.hr
        Ycf = -np.add.reduce(ty, axis=0) * hr
        Zcf = -np.add.reduce(tz, axis=0) * hr
        Mcf = np.add.reduce(tz * xs, axis=0) * hr
        Ncf = -np.add.reduce(ty * xs, axis=0) * hr
    else:
        Ycf = Zcf = Mcf = Ncf = 0.0

    X3, X4, X2, Xc3, Xc2, Xn = d.X3, d.X4, d.X2, d.Xc3, d.Xc2, d.Xn
    fX = (m * (v * r - w * q + xG * (q * q + r * r) - yG * p * q - zG * p * r)
          + X3[0] * v * r + X3[1] * w * q + X3[2] * v * p
          + X4[0] * q * q + X4[1] * r * r + X4[2] * p * r + X4[3] * p * p
          + X2[0] * v * v + X2[1] * w * w
          - d.WmB * sth
          + Xc3[0] * u * r * dr + (Xc3[1] * ds + Xc3[2] * dbp) * u * q
          + Xc2[0] * u * v * dr + (Xc2[1] * ds + Xc2[2] * dbp) * u * w
          + (Xc2[3] * ds * ds + Xc2[4] * db * db + Xc2[5] * dr * dr) * uu
          + eps * (Xn[0] * u * q * ds + Xn[1] * u * w * ds + Xn[2] * uu * ds * ds)
          + Xprop)
    Y2, Y3, Y4 = d.Y2, d.Y3, d.Y4
    fY = (-m * (u * r - w * p + xG * p * q - yG * (p * p + r * r) + zG * q * r)
          + Y2[0] * u * v + Y2[1] * v * w
          + Y3[0] * u * p + Y3[1] * u * r + Y3[2] * v * q + Y3[3] * w * p + Y3[4] * w * r
          + Y4[0] * p * q + Y4[1] * q * r
          + d.WmB * cth * sph
          + (d.Ydr * dr + d.Ydb * db) * uu + Ycf)
    Z2, Z3, Z4, Zc, Zn = d.Z2, d.Z3, d.Z4, d.Zc, d.Zn
    fZ = (-m * (v * p - u * q + xG * p * r + yG * q * r - zG * (p * p + q * q))
          + Z2[0] * u * w + Z2[1] * v * v
          + Z3[0] * u * q + Z3[1] * v * p + Z3[2] * v * r
          + Z4[0] * p * p + Z4[1] * p * r + Z4[2] * r * r
          + d.WmB * cth * cph
          + (Zc[0] * ds + Zc[1] * dbp) * uu
          + eps * (Zn[0] * u * q + Zn[1] * u * w + Zn[2] * uu * ds)
          + Zcf)
    K3, K4, K5, Kc = d.K3, d.K4, d.K5, d.Kc
    fK = ((Iy - Iz) * q * r - Ixy * p * r - Iyz * (r * r - q * q) + Ixz * p * q
          - m * (yG * (v * p - u * q) - zG * (u * r - w * p))
          + K3[0] * u * v + K3[1] * v * w
          + K4[0] * u * p + K4[1] * u * r + K4[2] * v * q + K4[3] * w * p + K4[4] * w * r
          + K5[0] * p * q + K5[1] * q * r
          + d.yGB * cth * cph - d.zGB * cth * sph
          + eps * d.Kn * u * p + Kc[0] * uu + Kc[1] * uu * dbp)
    M3, M4, M5, Mn, Mc = d.M3, d.M4, d.M5, d.Mn, d.Mc
    fM = ((Iz - Ix) * p * r + Ixy * q * r - Iyz * p * q - Ixz * (p * p - r * r)
          + m * (xG * (v * p - u * q) - zG * (w * q - v * r))
          + M3[0] * u * w + M3[1] * v * v
          + M4[0] * u * q + M4[1] * v * p + M4[2] * v * r
          + M5[0] * p * p + M5[1] * p * r + M5[2] * r * r
          - d.xGB * cth * cph - d.zGB * sth
          + eps * (Mn[0] * u * q + Mn[1] * u * w + Mn[2] * uu * ds)
          + (Mc[0] * ds + Mc[1] * dbp) * uu + Mcf)
    N3, N4, N5, Nc = d.N3, d.N4, d.N5, d.Nc
    fN = ((Ix - Iy) * p * q + Ixy * (p * p - q * q) + Iyz * p * r - Ixz * q * r
          - m * (xG * (u * r - w * p) - yG * (w * q - v * r))
          + N3[0] * u * v + N3[1] * v * w
          + N4[0] * u * p + N4[1] * u * r + N4[2] * v * q + N4[3] * w * p + N4[4] * w * r
          + N5[0] * p * q + N5[1] * q * r
          + d.xGB * cth * sph + d.yGB * sth
          + Nc[0] * uu + (Nc[1] * dr + d.Ndb * db) * uu + Ncf)

    mi = d.minv
    for i in range(6):
        row = mi[i]
        out[i] = row[0] * fX + row[1] * fY + row[2] * fZ + row[3] * fK + row[4] * fM + row[5] * fN

    xd = cps * cth * u + (cps * sth * sph - sps * cph) * v + (sps * sph + cps * cph * sth) * w
    yd = sps * cth * u + (cps * cph + sph * sth * sps) * v + (sth * sps * cph - cps * sph) * w
    zd = -sth * u + cth * sph * v + cth * cph * w
    out[6] = xd + current_ned_fps[0]
    out[7] = yd + current_ned_fps[1]
    out[8] = zd + current_ned_fps[2]
    tth = sth / cth
    out[9] = p + sph * tth * q + cph * tth * r
    out[10] = cph * q - sph * r
    out[11] = (sph * q + cph * r) / cth
    return out


def _stack_rows(values, n: int, what: str, B: int) -> np.ndarray:
    """(B, n) float array from None (zeros), one length-n vector (for all) or B of them."""
    if values is None:
        return np.zeros((B, n))
    arr = np.array(values, dtype=float)
    if arr.shape == (n,):
        arr = np.tile(arr, (B, 1))
    if arr.shape != (B, n):
        raise ValueError(f"{what} must have shape ({n},) or ({B}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite")
    return arr


class BatchActuators:
    """:class:`sim_plant.actuators.ActuatorModel` of B vehicles in node mode (``strict=False``).

    Parameters
    ----------
    limits : ActuatorLimits or sequence of B ActuatorLimits, optional
    initial : array_like (5,) or (B, 5), optional
        Initial commanded and actual positions (default surfaces 0, shaft ``rpm_min``); saturated.
    B : int
        Batch size (needed when ``limits`` is one object).

    Attributes
    ----------
    commanded, actual : ndarray (5, B)
    nonfinite_count, saturated_count : ndarray of int (B,)
    nonfinite_by_channel, saturated_by_channel : ndarray of int (B, 5)
    """

    def __init__(self, limits=None, initial=None, B: int | None = None):
        if limits is None or isinstance(limits, ActuatorLimits):
            if B is None:
                raise ValueError("BatchActuators needs B with a single ActuatorLimits")
            limits = [ActuatorLimits() if limits is None else limits] * int(B)
        limits = list(limits)
        self.B = len(limits)
        self.limits = limits
        self._lo = np.array([lim.lower() for lim in limits]).T.copy()          # (5, B)
        self._hi = np.array([lim.upper() for lim in limits]).T.copy()
        self._rate = np.array([[lim.surface_rate_rps] * 4 + [lim.rpm_rate_rpm_s] for lim in limits]).T.copy()
        self._tau = np.array([[lim.surface_tau_s] * 4 + [lim.rpm_tau_s] for lim in limits]).T.copy()
        if np.any(self._rate <= 0) or np.any(self._tau < 0):
            raise ValueError("actuator rate limits must be > 0 and time constants >= 0")
        self._lagged = self._tau > 0.0
        self._any_lag = bool(self._lagged.any())
        self._any_rate = bool(np.isfinite(self._rate).any())
        self._decay = {}                                  # dt -> exp(-dt / tau), by math.exp as the scalar
        if initial is None:
            init = np.array([[0.0, 0.0, 0.0, 0.0, lim.rpm_min] for lim in limits])
        else:
            init = _stack_rows(initial, 5, "initial actuator state", self.B)
        self.commanded = np.clip(init.T, self._lo, self._hi)
        self.actual = self.commanded.copy()
        self.nonfinite_count = np.zeros(self.B, dtype=np.int64)
        self.nonfinite_by_channel = np.zeros((self.B, 5), dtype=np.int64)
        self.saturated_count = np.zeros(self.B, dtype=np.int64)
        self.saturated_by_channel = np.zeros((self.B, 5), dtype=np.int64)

    def command(self, u_cmd) -> np.ndarray:
        """Replace non-finite elements by the last valid command, saturate, store; returns commanded (5, B)."""
        c = np.array(u_cmd, dtype=float)
        if c.shape != (5, self.B):
            raise ValueError(f"batch actuator command must have shape (5, {self.B}), got {c.shape}")
        bad = ~np.isfinite(c)
        if bad.any():
            rows = bad.any(axis=0)
            self.nonfinite_count += rows
            self.nonfinite_by_channel += bad.T
            c[bad] = self.commanded[bad]
        sat = (c < self._lo) | (c > self._hi)
        if sat.any():
            self.saturated_count += sat.any(axis=0)
            self.saturated_by_channel += sat.T
            np.clip(c, self._lo, self._hi, out=c)
        self.commanded[:] = c
        return self.commanded

    def update(self, dt: float) -> np.ndarray:
        """Advance the actual positions by ``dt`` s toward the command (exact lag, then rate limit)."""
        a, c = self.actual, self.commanded
        target = c
        if self._any_lag:
            dec = self._decay.get(dt)
            if dec is None:
                dec = np.where(self._lagged, 0.0, 1.0)
                for i, j in zip(*np.nonzero(self._lagged)):
                    dec[i, j] = math.exp(-dt / self._tau[i, j])
                self._decay[dt] = dec
            target = np.where(self._lagged, c + (a - c) * dec, c)
        step = target - a
        if self._any_rate:
            lim = self._rate * dt
            step = np.where(step > lim, lim, np.where(step < -lim, -lim, step))
        a += step
        return a


class BatchSensors:
    """:class:`sim_plant.sensors.SensorModel` of B vehicles, each with its own noise, bias and generator.

    Parameters
    ----------
    B : int
    noise_std : None, dict, array (14,) or array (B, 14), optional
        Per-field standard deviations (dict ``{field: std}`` for all vehicles, or per vehicle rows).
    bias : None, dict, array (14,) or array (B, 14), optional
        Constant per-field offsets (added after the noise, as :class:`SensorModel` does).
    seeds : sequence of B seeds or numpy Generators, optional
        Vehicle i's noise equals a scalar ``SensorModel(seed=seeds[i])`` (a Generator is used as it is).
    zdot_mode : {"analytic", "difference"}
    current_ned_fps : array (3,) or (B, 3), optional
    block_ticks : int
        Noise is drawn ``block_ticks`` vectors at a time per vehicle (the same stream as one call per tick).
    """

    def __init__(self, B: int, noise_std=None, bias=None, seeds=None, zdot_mode: str = "analytic",
                 current_ned_fps=None, block_ticks: int = 256):
        if zdot_mode not in ("analytic", "difference"):
            raise ValueError(f"zdot_mode must be 'analytic' or 'difference', not {zdot_mode!r}")
        self.B = int(B)
        self.zdot_mode = zdot_mode
        self.noise_std = self._per_field(noise_std, "noise_std")
        if np.any(self.noise_std < 0):
            raise ValueError("noise standard deviations must be finite and >= 0")
        self.bias = self._per_field(bias, "bias")
        self._has_bias = bias is not None
        self._noisy = np.flatnonzero(np.any(self.noise_std > 0, axis=1))
        if seeds is None:
            seeds = [None] * self.B
        seeds = list(seeds)
        if len(seeds) != self.B:
            raise ValueError(f"seeds must have {self.B} entries, got {len(seeds)}")
        self._seeds = seeds
        self.current_ned_fps = _stack_rows(current_ned_fps, 3, "current_ned_fps", self.B).T.copy()
        self.block_ticks = max(1, int(block_ticks))
        self.reset()

    def _per_field(self, values, what):
        n = len(SENSOR_FIELDS)
        if isinstance(values, dict):
            row = np.zeros(n)
            for k, v in values.items():
                if k not in SENSOR_INDEX:
                    raise ValueError(f"unknown sensor field {k!r}; fields are {SENSOR_FIELDS}")
                row[SENSOR_INDEX[k]] = float(v)
            values = row
        return _stack_rows(values, n, what, self.B)

    def reset(self):
        """Forget the previous depths and restart every noise stream from its seed."""
        self._z_prev = None
        self._rngs = [s if isinstance(s, np.random.Generator) else np.random.default_rng(s) for s in self._seeds]
        self._block = np.zeros((len(self._noisy), self.block_ticks, len(SENSOR_FIELDS)))
        self._pos = self.block_ticks

    def _noise(self) -> np.ndarray:
        """Next noise vectors (n_noisy, 14), already scaled."""
        if self._pos == self.block_ticks:
            for j, i in enumerate(self._noisy):
                self._rngs[i].standard_normal(out=self._block[j])
            self._block *= self.noise_std[self._noisy][:, None, :]
            self._pos = 0
        k = self._pos
        self._pos += 1
        return self._block[:, k, :]

    def measure(self, x, ts_s: float | None = None, out=None) -> np.ndarray:
        """Sensor vectors (14, B) from the true states ``x`` (12, B) (a non-finite state measures silently)."""
        if out is None:
            out = np.empty((len(SENSOR_FIELDS), self.B))
        with np.errstate(all="ignore"):
            return self._measure(x, ts_s, out)

    def _measure(self, x, ts_s, out):
        u, v, w, q, r = x[0], x[1], x[2], x[4], x[5]
        z, phi, th = x[8], x[9], x[10]
        out[:12] = x[:12]
        sph, cph, sth, cth = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
        if self.zdot_mode == "difference" and self._z_prev is not None:
            if ts_s is None or not ts_s > 0.0:
                raise ValueError("zdot_mode='difference' needs ts_s > 0")
            out[12] = (z - self._z_prev) / ts_s
        else:
            out[12] = -sth * u + cth * sph * v + cth * cph * w + self.current_ned_fps[2]
        self._z_prev = z.copy()
        out[13] = (sph * q + cph * r) / cth
        if len(self._noisy):
            out[:, self._noisy] += self._noise().T
        if self._has_bias:
            out += self.bias.T
        return out


class BatchPlant:
    """B NPS AUVs with actuators, integrated at a fixed step: :class:`sim_plant.auv.AuvPlant` over a batch.

    Parameters
    ----------
    params : sequence of B AuvParams
    x0 : array_like (B, 12) or (12,)
        Initial states.
    actuators : BatchActuators
    h_max_s : float
        Largest RK4 sub-step (one value for the batch: every vehicle takes the same sub-steps).
    current_ned_fps : array (3,) or (B, 3), optional
        Constant earth-frame water current per vehicle.

    Attributes
    ----------
    X : ndarray (12, B)
        States (updated in place); :attr:`x` is its (B, 12) view.
    """

    def __init__(self, params, x0, actuators: BatchActuators, h_max_s: float = 0.05, current_ned_fps=None):
        self.bp = params if isinstance(params, BatchParams) else BatchParams(params)
        self.B = self.bp.B
        if actuators.B != self.B:
            raise ValueError(f"actuators are for {actuators.B} vehicles, the plant has {self.B}")
        self.actuators = actuators
        self.X = np.ascontiguousarray(_stack_rows(x0, 12, "x0", self.B).T)
        if not h_max_s > 0.0:
            raise ValueError("h_max_s must be positive")
        self.h_max_s = float(h_max_s)
        self.current = np.ascontiguousarray(_stack_rows(current_ned_fps, 3, "current_ned_fps", self.B).T)
        self.t = 0.0
        self._ua = np.zeros((5, self.B))      # actual actuator positions, held over one RK4 sub-step
        bp, cur, ua = self.bp, self.current, self._ua
        self._rk4 = Rk4(lambda _t, x, out: batch_derivatives(bp, x, ua, out, cur), (12, self.B))

    @classmethod
    def from_settings(cls, params=None, x0=None, u0=None, limits=None, currents=None, h_max_s: float = 0.05,
                      B: int | None = None, speed_fps: float = 2.0):
        """A batch from per-vehicle settings, as :func:`hil_bridge.runner.make_plant` builds one plant.

        Parameters
        ----------
        params : sequence of AuvParams, optional
            Default ``B`` times :func:`sim_plant.auv.nps_auv`.
        x0, u0 : array (B, 12) / (B, 5) or one vector, optional
            Initial states and actuator positions; default each vehicle's trim at ``speed_fps``
            (:func:`sim_plant.trim.trim_point` of its own parameters).
        limits : ActuatorLimits or sequence of B, optional
        currents : array (3,) or (B, 3), optional
        """
        from .trim import trim_point

        if params is None:
            if B is None:
                raise ValueError("from_settings needs params or B")
            params = [nps_auv()] * int(B)
        params = list(params)
        n = len(params)
        if x0 is None or u0 is None:
            trims = {}
            xs, us = [], []
            for p in params:
                if id(p) not in trims:
                    trims[id(p)] = trim_point(p, speed_fps)
                xs.append(trims[id(p)][0])
                us.append(trims[id(p)][1])
            x0 = np.array(xs) if x0 is None else x0
            u0 = np.array(us) if u0 is None else u0
        if limits is None or isinstance(limits, ActuatorLimits):
            limits = [ActuatorLimits() if limits is None else limits] * n
        act = BatchActuators(limits, initial=u0)
        return cls(params, x0, act, h_max_s=h_max_s, current_ned_fps=currents)

    @property
    def x(self) -> np.ndarray:
        """States (B, 12) (a view of :attr:`X`)."""
        return self.X.T

    def command(self, u_cmd) -> np.ndarray:
        """Commanded inputs (B, 5) to the actuator models; returns the stored commanded vectors (B, 5) view."""
        return self.actuators.command(np.asarray(u_cmd, dtype=float).T).T

    def derivatives(self, out=None):
        """State derivatives (12, B) at the current states and actual actuator positions."""
        out = np.empty((12, self.B)) if out is None else out
        return batch_derivatives(self.bp, self.X, self.actuators.actual, out, self.current)

    def step(self, dt: float):
        """Advance by ``dt`` s: actuators and RK4 sub-steps (actuators held over each), as AuvPlant.step."""
        nsub = max(1, int(math.ceil(dt / self.h_max_s - 1e-9)))
        h = dt / nsub
        with np.errstate(all="ignore"):       # a diverged vehicle (inf, nan) stays in its column, silently
            self._substeps(nsub, h)
        return self.x

    def _substeps(self, nsub: int, h: float):
        for _ in range(nsub):
            self._ua[...] = self.actuators.update(h)
            self._rk4.step(self.t, self.X, h)       # the scalar plant's integrator, over the batch
            self.t += h
