"""Sensor model of the NPS AUV: what the vehicle measures, as one flat float64 vector.

Field order (:data:`SENSOR_FIELDS`, names carry the units): body velocities u v w (ft/s), body rates
p q r (rad/s), earth position x y z (ft, z = depth, down), attitude phi theta psi (rad), depth rate
z_dot (ft/s) and course rate psi_dot (rad/s).

Depth rate (thesis eq. 4-10 and 4-11): ``zdot_mode="analytic"`` uses the kinematics
z_dot = -u sin(theta) + v cos(theta) sin(phi) + w cos(theta) cos(phi) (eq. 4-10 as printed swaps the v and w
factors; this is the zyx kinematic form), plus the current's vertical component;
``zdot_mode="difference"`` uses (z(k) - z(k-1)) / Ts of the true depths (eq. 4-11); its first sample after
construction or ``reset()`` has no previous depth and uses the analytic value.
Course rate psi_dot = (sin(phi) q + cos(phi) r) / cos(theta) (zyx kinematics).

Noise: optional independent Gaussian noise per field, standard deviations in the field's units, from a
seeded ``numpy.random.Generator``; it is added after the derived fields are computed. Bias: an optional
constant offset per field (a miscalibrated sensor), added after the noise; default none.

Water current: a constant earth-frame (NED) current velocity; :class:`sim_plant.auv.AuvPlant` adds it to the
position rates (pass the same vector there), and this model adds its vertical part to the analytic z_dot.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["SENSOR_FIELDS", "SENSOR_INDEX", "SensorModel", "current_ned"]

SENSOR_FIELDS = ("u_fps", "v_fps", "w_fps", "p_rps", "q_rps", "r_rps", "x_ft", "y_ft", "z_ft",
                 "phi_rad", "theta_rad", "psi_rad", "zdot_fps", "psidot_rps")
#: field name -> index into the sensor vector
SENSOR_INDEX = {name: i for i, name in enumerate(SENSOR_FIELDS)}


def current_ned(speed_fps: float, towards_rad: float, down_fps: float = 0.0) -> tuple:
    """Earth-frame current (north, east, down) in ft/s from a horizontal speed and the direction it flows to."""
    return (speed_fps * math.cos(towards_rad), speed_fps * math.sin(towards_rad), float(down_fps))


def _per_field(values, what: str) -> np.ndarray:
    """Length-14 float vector from None (zeros), a dict ``{field name: value}`` or a length-14 array."""
    vec = np.zeros(len(SENSOR_FIELDS))
    if values is None:
        return vec
    if isinstance(values, dict):
        for k, v in values.items():
            if k not in SENSOR_INDEX:
                raise ValueError(f"unknown sensor field {k!r}; fields are {SENSOR_FIELDS}")
            vec[SENSOR_INDEX[k]] = float(v)
        return vec
    arr = np.asarray(values, dtype=float)
    if arr.shape != vec.shape:
        raise ValueError(f"{what} must have {len(SENSOR_FIELDS)} elements")
    vec[:] = arr
    return vec


class SensorModel:
    """Measurements from the 12-state AUV state.

    Parameters
    ----------
    noise_std : dict or array_like, optional
        Per-field standard deviations: a dict ``{field name: std}`` or a length-14 array (field order).
    seed : int, optional
        Seed of the noise generator (deterministic runs).
    zdot_mode : {"analytic", "difference"}
        Depth-rate estimate: eq. 4-10 (kinematics) or eq. 4-11 (finite difference of depth).
    current_ned_fps : sequence of 3 float, optional
        Constant earth-frame water current (only its down component enters the analytic z_dot).
    bias : dict or array_like, optional
        Per-field constant offsets in the field's units, as ``noise_std`` (default: none).
    """

    def __init__(self, noise_std=None, seed=None, zdot_mode: str = "analytic", current_ned_fps=None, bias=None):
        if zdot_mode not in ("analytic", "difference"):
            raise ValueError(f"zdot_mode must be 'analytic' or 'difference', not {zdot_mode!r}")
        self.zdot_mode = zdot_mode
        std = _per_field(noise_std, "noise_std")
        if not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ValueError("noise standard deviations must be finite and >= 0")
        self.noise_std = std
        self.bias = None if bias is None else _per_field(bias, "bias")
        if self.bias is not None and not np.all(np.isfinite(self.bias)):
            raise ValueError("sensor biases must be finite")
        self._noisy = bool(np.any(std > 0))
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(len(SENSOR_FIELDS))
        cur = (0.0, 0.0, 0.0) if current_ned_fps is None else tuple(float(c) for c in current_ned_fps)
        if len(cur) != 3:
            raise ValueError("current_ned_fps must have 3 elements")
        self.current_ned_fps = cur
        self._z_prev = None

    def reset(self):
        """Forget the previous depth and restart the noise sequence from the seed."""
        self._z_prev = None
        self._rng = np.random.default_rng(self._seed)

    def measure(self, x, ts_s: float | None = None, out=None) -> np.ndarray:
        """Sensor vector (14,) from the true state ``x`` (12,).

        Parameters
        ----------
        x : array_like (12,)
        ts_s : float, optional
            Time since the previous call; needed by ``zdot_mode="difference"``.
        out : ndarray (14,), optional
        """
        if out is None:
            out = np.empty(len(SENSOR_FIELDS))
        u, v, w, p, q, r = float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]), float(x[5])
        z, phi, th = float(x[8]), float(x[9]), float(x[10])
        out[:12] = x[:12]
        sph, cph, sth, cth = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        if self.zdot_mode == "difference" and self._z_prev is not None:
            if ts_s is None or not ts_s > 0.0:
                raise ValueError("zdot_mode='difference' needs ts_s > 0")
            zdot = (z - self._z_prev) / ts_s  # eq. 4-11
        else:
            zdot = -sth * u + cth * sph * v + cth * cph * w + self.current_ned_fps[2]  # eq. 4-10
        self._z_prev = z
        out[12] = zdot
        out[13] = (sph * q + cph * r) / cth
        if self._noisy:
            self._rng.standard_normal(out=self._noise)
            self._noise *= self.noise_std
            out += self._noise
        if self.bias is not None:
            out += self.bias
        return out
