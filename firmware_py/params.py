"""The vehicle parameter table: the one source of truth for every tunable (MAVLink PARAM_*, CLI flags).

Each :class:`ParamDef` has a name of at most 16 characters (the MAVLink ``param_id`` length), a unit, an
inclusive range, a default, a description and ``rebuild``: True when a DAC channel image holds a constant
that depends on the value (reference/observer bandwidth, alpha, lambda, beta, actuator limits), so a
change must rebuild that image between ticks (``firmware_py.design.rebuild.apply_params``). Other parameters
(path-follower gains, watchdog ticks, thresholds) are picked up from ``ParamTable.values`` at the start of
the next tick after the table's ``version`` changed (``firmware_py.vehicle.firmware.pull_params``).

Prefixes: ``PF_`` path follower, ``CRS_`` course-rate channel, ``DEP_`` depth-rate channel, ``SPD_`` surge
channel, ``ACT_`` actuators, ``ADP_`` adaptation, ``WD_`` watchdog, ``SNS_`` sensor plausibility limits
(static limits, and per-tick rate-of-change bounds).

Defaults reproduce the thesis's improved AUV run (ch. IV.D.4, AUVPATH1.M): Kx = 0.5, Ky = 0.1,
K_psi = 0.63, Kz = 0.5, reference models Butterworth 0.2 rad/s, observers 0.8 rad/s, weight-filter pole
alpha = 1 rad/s (AUVPATH1.M ``pole=1``), g_p bound beta = 1/5 (AUVPATH1.M ``gc/5``), surfaces +-0.4 rad,
shaft 110..750 RPM. Hopfield gains lambda: AUVPATH1.M uses 1 for every channel; here course 1,
depth 100 and surge 1e-3, because the eigenvalues of T scale with the squared regressor (course rate
~0.1 rad/s, depth rate ~0.5 ft/s, shaft ~400 RPM): lambda = 1 on the surge channel lets its estimate
jump to the poorly excited least-squares solution (shaft saturated 63 % of the schedule mission against
38 % with 1e-3), and depth 100 holds the depth error after 60 s below 0.5 ft in steady legs.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ParamDef", "PARAMS", "ParamTable", "NAME_MAX", "param_index"]

NAME_MAX = 16


@dataclass(frozen=True)
class ParamDef:
    """One tunable: name (<= 16 chars), unit, inclusive range [min, max], default, description, rebuild, and
    ``flag``: the CLI flag that sets it (``"--kx"``; None for most: ``--param NAME=VALUE`` sets any)."""

    name: str
    unit: str
    min: float
    max: float
    default: float
    description: str
    rebuild: bool = False
    flag: str | None = None


def _p(name, unit, lo, hi, default, desc, rebuild=False, flag=None):
    return ParamDef(name, unit, float(lo), float(hi), float(default), desc, rebuild, flag)


def _channel(prefix, what, sub, lambda_min, lambda_default, lambda_note=""):
    """The five design constants of one DAC channel (reference, observer, alpha, lambda, beta), all rebuild."""
    return (
        _p(f"{prefix}_REF_BW", "rad/s", 0.01, 5.0, 0.2, f"{what} reference model p*_{sub} Butterworth bandwidth", True),
        _p(f"{prefix}_OBS_BW", "rad/s", 0.01, 20.0, 0.8, f"{what} observer q_{sub} Butterworth bandwidth", True),
        _p(f"{prefix}_ALPHA", "rad/s", 0.001, 100.0, 1.0, f"{what} weight-filter pole alpha (eq. 3-11)", True),
        _p(f"{prefix}_LAMBDA", "1", lambda_min, 1e12, lambda_default, f"{what} Hopfield gain lambda{lambda_note}", True),
        _p(f"{prefix}_BETA", "1", 0.01, 1.0, 0.2, f"{what} g_p bound: |g_p| >= beta |g_p_hat|", True),
    )


#: every tunable of the vehicle firmware, in table order (``ParamTable.values`` uses this order)
PARAMS = (
    # path follower (eq. 4-8, 4-9, 4-12, 4-13)
    _p("PF_KX", "1/s", 0.0, 5.0, 0.5, "along-track gain Kx: 1/Kx is the along-track error time constant (eq. 4-8)",
       flag="--kx"),
    _p("PF_KY", "1/ft^2", 0.0, 2.0, 0.1, "cross-track gain Ky (eq. 4-8, 4-12)", flag="--ky"),
    _p("PF_KPSI", "1/ft", 0.0, 5.0, 0.63, "heading-error gain K_psi; critically damped at 2 sqrt(Ky) (eq. 4-13)",
       flag="--kpsi"),
    _p("PF_KZ", "1/s", 0.0, 5.0, 0.5, "depth gain Kz: 1/Kz is the depth error time constant (eq. 4-8)", flag="--kz"),
    _p("PF_R0", "ft", 0.0, 50.0, 0.0, "following range R0: error posture taken from a point R0 behind the reference "
       "point", flag="--look-ahead"),
    _p("PF_U_MAX", "ft/s", 0.5, 10.0, 5.0, "largest surge command (thesis: 5 ft/s)"),
    _p("PF_U_MIN", "ft/s", 0.0, 5.0, 0.0, "smallest surge command (thesis: 0 ft/s)"),
    _p("PF_R_MAX", "rad/s", 0.01, 2.0, 1.0, "course-rate command limit"),
    _p("PF_ZDOT_MAX", "ft/s", 0.1, 10.0, 5.0, "depth-rate command limit"),
    # course-rate channel: rudders -> psi_dot; depth-rate channel: planes -> z_dot
    *_channel("CRS", "course", "c", 1e-6, 1.0),
    *_channel("DEP", "depth", "d", 1e-6, 100.0),
    _p("DEP_ZDOT_MODE", "enum", 0, 1, 1, "depth rate: 0 sensor z_dot (eq. 4-10), 1 depth difference (eq. 4-11)"),
    # surge channel: shaft RPM -> u
    *_channel("SPD", "surge", "s", 1e-12, 100.0, " (in SPD_U_UNIT channel units)"),
    _p("SPD_U_UNIT", "RPM", 1.0, 1000.0, 100.0, "surge channel signal scaling: shaft RPM per channel unit, so "
       "the regressor is O(1) (conditioning for f32/fixed point)", True),
    # actuators
    _p("ACT_SURF_MAX", "rad", 0.05, 0.6, 0.4, "rudder and plane deflection limit (+-)", True),
    _p("ACT_RPM_MIN", "RPM", 0.0, 500.0, 110.0, "shaft speed minimum (also the failsafe shaft speed)", True),
    _p("ACT_RPM_MAX", "RPM", 200.0, 1500.0, 750.0, "shaft speed maximum", True),
    # adaptation
    _p("ADP_MIN_SPEED", "ft/s", 0.0, 5.0, 1.0, "no adaptation below this surge speed (ch. IV.D.3)"),
    _p("ADP_SAT_FREEZE", "bool", 0, 1, 0, "suppress updates that push a saturated actuator further "
       "(not in the thesis; a discontinuous adaptation law)", True),
    _p("ADP_INTEGRATOR", "enum", 0, 1, 1, "Hopfield integration over Ts: 0 exact (matrix exponential), "
       "1 implicit (backward-Euler sub-steps; every target)", True),
    _p("ADP_SUBSTEPS", "1", 1, 64, 1, "Hopfield sub-steps per tick for the implicit integrator", True),
    # watchdog
    _p("WD_STALE_TICKS", "ticks", 1, 100, 3, "consecutive ticks without a usable sensor frame -> FAILSAFE"),
    _p("WD_RECOV_TICKS", "ticks", 1, 1000, 10, "consecutive good frames that clear a sensor fault"),
    _p("WD_RESUME", "bool", 0, 1, 0, "after a sensor fault clears: 1 resume MISSION, 0 go to STANDBY"),
    # sensor plausibility (out of range -> frame rejected)
    _p("SNS_SPEED_MAX", "ft/s", 1.0, 100.0, 20.0, "largest plausible |u|, |v|, |w| (and rate of x, y per tick)"),
    _p("SNS_RATE_MAX", "rad/s", 0.1, 20.0, 5.0,
       "largest plausible |p|, |q|, |r|, |psi_dot| (and attitude rate per tick)"),
    _p("SNS_POS_MAX", "ft", 100.0, 1e7, 1e5, "largest plausible |x|, |y|"),
    _p("SNS_DEPTH_MIN", "ft", -100.0, 0.0, -10.0, "smallest plausible depth z (above the surface)"),
    _p("SNS_DEPTH_MAX", "ft", 10.0, 20000.0, 1000.0, "largest plausible depth z"),
    _p("SNS_TILT_MAX", "rad", 0.1, 1.55, 1.4, "largest plausible |roll|, |pitch|"),
    _p("SNS_ZDOT_MAX", "ft/s", 0.5, 100.0, 20.0, "largest plausible |z_dot|, measured and by depth difference"),
    # sensor plausibility per tick (a change from the last accepted frame beyond rate * n Ts + tolerance -> frame
    # rejected, SENSOR_JUMP); the NPS AUV's envelope under bang-bang surfaces and shaft at Ts = 0.1 s: 0.6 ft/s^2,
    # 0.45 rad/s^2, 3.4 ft/s, 0.3 rad/s; the tolerances cover sensor noise and quantization per frame. Measured
    # on the 300 s thesis missions: the largest change is 0.11 of its bound, 0.39 with sensor noise (0.05 ft/s,
    # 0.005 rad/s, 0.5 ft, 0.005 rad), 0.85 with twice that noise (tests/test_sensor_plausibility.py)
    _p("SNS_ACC_MAX", "ft/s^2", 0.1, 1000.0, 5.0, "largest plausible change rate of u, v, w and z_dot"),
    _p("SNS_ANGACC_MAX", "rad/s^2", 0.01, 1000.0, 2.0, "largest plausible change rate of p, q, r and psi_dot"),
    _p("SNS_VEL_TOL", "ft/s", 0.0, 100.0, 0.5, "per-frame tolerance (noise) on a change of u, v, w, z_dot"),
    _p("SNS_RATE_TOL", "rad/s", 0.0, 20.0, 0.1, "per-frame tolerance (noise) on a change of p, q, r, psi_dot"),
    _p("SNS_POS_TOL", "ft", 0.0, 1e5, 5.0, "per-frame tolerance (noise, fix updates) on a change of x, y; "
       "the rate is SNS_SPEED_MAX (depth: its difference rate within SNS_ZDOT_MAX)"),
    _p("SNS_ATT_TOL", "rad", 0.0, 6.3, 0.1, "per-frame tolerance (noise) on a change of roll, pitch, heading; "
       "the rate is SNS_RATE_MAX"),
)

_INDEX = {p.name: i for i, p in enumerate(PARAMS)}


def param_index(name: str) -> int:
    """Index of ``name`` in :data:`PARAMS` (KeyError if unknown)."""
    return _INDEX[name]


def _check_defs(defs) -> None:
    flags = [p.flag for p in defs if p.flag]
    if len(flags) != len(set(flags)):
        raise ValueError(f"a CLI flag names two parameters: {sorted(flags)}")
    seen = set()
    for p in defs:
        if not (1 <= len(p.name) <= NAME_MAX):
            raise ValueError(f"parameter name {p.name!r} must have 1..{NAME_MAX} characters")
        if p.name in seen:
            raise ValueError(f"duplicate parameter name {p.name!r}")
        seen.add(p.name)
        if not (p.min <= p.default <= p.max):
            raise ValueError(f"parameter {p.name}: default {p.default} outside [{p.min}, {p.max}]")


_check_defs(PARAMS)


class ParamTable:
    """Current values of :data:`PARAMS`, range-checked, with a change counter.

    Attributes
    ----------
    values : numpy.ndarray
        float64, one value per parameter in :data:`PARAMS` order (read by the step code; write only
        through :meth:`set`).
    version : int
        Incremented by every successful :meth:`set` (and :meth:`load`), so the firmware sees a change at
        its next tick.
    """

    def __init__(self, defs=PARAMS):
        self.defs = tuple(defs)
        _check_defs(self.defs)
        self._index = {p.name: i for i, p in enumerate(self.defs)}
        self.values = np.array([p.default for p in self.defs], dtype=np.float64)
        self.version = 0

    def names(self) -> tuple:
        """Parameter names in table order."""
        return tuple(p.name for p in self.defs)

    def index(self, name: str) -> int:
        """Index of ``name``; KeyError naming the parameter if unknown."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown parameter {name!r}") from None

    def definition(self, name: str) -> ParamDef:
        """The :class:`ParamDef` of ``name``."""
        return self.defs[self.index(name)]

    def get(self, name: str) -> float:
        """Current value of ``name``."""
        return float(self.values[self.index(name)])

    def set(self, name: str, value) -> tuple:
        """Set ``name`` to ``value`` if it is finite and in range.

        Returns
        -------
        (bool, str)
            (True, "") on success (``version`` incremented); (False, reason) otherwise, value unchanged.
        """
        i = self._index.get(name)
        if i is None:
            return False, f"unknown parameter {name!r}"
        try:
            v = float(value)
        except (TypeError, ValueError):
            return False, f"{name}: value {value!r} is not a number"
        p = self.defs[i]
        if not math.isfinite(v):
            return False, f"{name}: value {v!r} is not finite"
        if v < p.min or v > p.max:
            return False, f"{name}: {v:g} {p.unit} is outside [{p.min:g}, {p.max:g}]"
        if p.unit in ("ticks", "bool", "enum") and v != int(v):
            return False, f"{name}: {v:g} must be a whole number"
        self.values[i] = v
        self.version += 1
        return True, ""

    def reset_defaults(self) -> None:
        """All values back to their defaults (one version increment)."""
        self.values[:] = [p.default for p in self.defs]
        self.version += 1

    def copy(self) -> "ParamTable":
        """An independent table with the same definitions, values and version."""
        t = ParamTable(self.defs)
        t.values[:] = self.values
        t.version = self.version
        return t

    def to_dict(self) -> dict:
        """{name: value}."""
        return {p.name: float(v) for p, v in zip(self.defs, self.values)}

    def save(self, path) -> None:
        """Write the values as JSON ``{"params": {name: value}}`` (floats round-trip exactly)."""
        with open(path, "w", encoding="utf-8") as fh:
            json.dump({"params": self.to_dict()}, fh, indent=1, sort_keys=True)
            fh.write("\n")

    def load(self, path) -> None:
        """Read a file written by :meth:`save`; every entry is range-checked first.

        Raises
        ------
        ValueError
            Unknown name or a value out of range (nothing is changed then).
        """
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
        items = d.get("params", d) if isinstance(d, dict) else None
        if not isinstance(items, dict):
            raise ValueError(f"{path}: expected a JSON object of parameters")
        trial = self.copy()
        for name, v in items.items():
            ok, why = trial.set(name, v)
            if not ok:
                raise ValueError(f"{path}: {why}")
        self.values[:] = trial.values
        self.version += 1
