"""Actuator model of the NPS AUV: limits, optional rate limits and first-order lag.

Order of the vector (as :data:`sim_plant.auv.INPUT_NAMES`): [stern rudder, bow rudder, stern planes,
bow planes, shaft RPM] in rad and RPM. The model keeps the commanded and the actual actuator state apart:
``command()`` validates, saturates and stores the commanded vector; ``update(dt)`` moves the actual
vector toward it (lag, then rate limit) and returns it.

Bad input. ``strict=True`` (plant API): a non-finite command raises ``ValueError``. ``strict=False``
(node mode): each non-finite element is replaced by the last valid command of that channel and counted.
Out-of-range elements are saturated to the limits and counted in both modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ActuatorLimits", "ActuatorModel", "CHANNEL_NAMES"]

CHANNEL_NAMES = ("stern_rudder_rad", "bow_rudder_rad", "stern_planes_rad", "bow_planes_rad", "shaft_rpm")


@dataclass(frozen=True)
class ActuatorLimits:
    """Actuator limits and dynamics.

    Attributes
    ----------
    surface_max_rad : float
        Surfaces saturate at +-this (thesis 0.4 rad).
    rpm_min, rpm_max : float
        Shaft speed range (thesis 110-750 RPM).
    surface_rate_rps, rpm_rate_rpm_s : float
        Rate limits of the actual position (inf: none).
    surface_tau_s, rpm_tau_s : float
        First-order lag time constants (0: none).
    """

    surface_max_rad: float = 0.4
    rpm_min: float = 110.0
    rpm_max: float = 750.0
    surface_rate_rps: float = math.inf
    rpm_rate_rpm_s: float = math.inf
    surface_tau_s: float = 0.0
    rpm_tau_s: float = 0.0

    def lower(self) -> np.ndarray:
        s = self.surface_max_rad
        return np.array([-s, -s, -s, -s, self.rpm_min])

    def upper(self) -> np.ndarray:
        s = self.surface_max_rad
        return np.array([s, s, s, s, self.rpm_max])


class ActuatorModel:
    """Commanded and actual actuator state with saturation, rate limits and lag.

    Parameters
    ----------
    limits : ActuatorLimits, optional
    strict : bool
        True: a non-finite command raises ValueError. False: it is replaced and counted.
    initial : array_like, shape (5,), optional
        Initial commanded and actual positions (default: surfaces 0, shaft ``rpm_min``); saturated.

    Attributes
    ----------
    commanded : ndarray (5,)
        Last accepted (saturated) command.
    actual : ndarray (5,)
        Actual actuator positions.
    nonfinite_count : int
        Commands that had at least one non-finite element (node mode; in strict mode they raise).
    nonfinite_by_channel : ndarray of int (5,)
    saturated_count : int
        Commands that had at least one element out of range.
    saturated_by_channel : ndarray of int (5,)
    """

    def __init__(self, limits: ActuatorLimits | None = None, strict: bool = True, initial=None):
        self.limits = ActuatorLimits() if limits is None else limits
        self.strict = bool(strict)
        self._lo = self.limits.lower()
        self._hi = self.limits.upper()
        lim = self.limits
        self._rate = np.array([lim.surface_rate_rps] * 4 + [lim.rpm_rate_rpm_s], dtype=float)
        self._tau = np.array([lim.surface_tau_s] * 4 + [lim.rpm_tau_s], dtype=float)
        if np.any(self._rate <= 0) or np.any(self._tau < 0):
            raise ValueError("actuator rate limits must be > 0 and time constants >= 0")
        if initial is None:
            initial = np.array([0.0, 0.0, 0.0, 0.0, lim.rpm_min])
        init = np.asarray(initial, dtype=float).reshape(5)
        if not np.all(np.isfinite(init)):
            raise ValueError("initial actuator state must be finite")
        self.commanded = np.clip(init, self._lo, self._hi)
        self.actual = self.commanded.copy()
        self.nonfinite_count = 0
        self.nonfinite_by_channel = np.zeros(5, dtype=np.int64)
        self.saturated_count = 0
        self.saturated_by_channel = np.zeros(5, dtype=np.int64)
        self._buf = np.empty(5)

    def reset(self, initial=None):
        """Set commanded and actual to ``initial`` (default the current command) and clear counters."""
        if initial is not None:
            init = np.asarray(initial, dtype=float).reshape(5)
            if not np.all(np.isfinite(init)):
                raise ValueError("initial actuator state must be finite")
            self.commanded[:] = np.clip(init, self._lo, self._hi)
        self.actual[:] = self.commanded
        self.nonfinite_count = 0
        self.nonfinite_by_channel[:] = 0
        self.saturated_count = 0
        self.saturated_by_channel[:] = 0

    def command(self, u_cmd) -> np.ndarray:
        """Validate, saturate and store a command; returns the stored commanded vector.

        Raises
        ------
        ValueError
            Wrong length; or (``strict=True``) a non-finite element.
        """
        c = np.asarray(u_cmd, dtype=float)
        if c.shape != (5,):
            raise ValueError(f"actuator command must have 5 elements "
                             f"({', '.join(CHANNEL_NAMES)}), got shape {c.shape}")
        buf = self._buf
        buf[:] = c
        bad = ~np.isfinite(buf)
        if bad.any():
            if self.strict:
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"actuator command {CHANNEL_NAMES[i]} is not finite ({buf[i]!r})")
            self.nonfinite_count += 1
            self.nonfinite_by_channel += bad
            buf[bad] = self.commanded[bad]  # last valid command of that channel
        lo_bad = buf < self._lo
        hi_bad = buf > self._hi
        sat = lo_bad | hi_bad
        if sat.any():
            self.saturated_count += 1
            self.saturated_by_channel += sat
            np.clip(buf, self._lo, self._hi, out=buf)
        self.commanded[:] = buf
        return self.commanded

    def update(self, dt: float) -> np.ndarray:
        """Advance the actual positions by ``dt`` s toward the command (exact lag, then rate limit)."""
        a, c = self.actual, self.commanded
        for i in range(5):
            target = c[i]
            tau = self._tau[i]
            if tau > 0.0:
                target = target + (a[i] - target) * math.exp(-dt / tau)
            step = target - a[i]
            lim = self._rate[i] * dt
            if step > lim:
                step = lim
            elif step < -lim:
                step = -lim
            a[i] += step
        return a
