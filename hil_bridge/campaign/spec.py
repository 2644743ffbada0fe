"""The campaign specification: what is dispersed, how, and what counts as a failure; checked once.

A spec is a TOML file (``tomllib``; ``tomli`` on Python 3.10) of three tables::

    [campaign]                      # what is flown
    runs = 1000
    seed = 1
    mission = "waypoints"           # or "schedule"
    duration_s = 300.0
    ts_s = 0.1
    target = "f64"                  # any registry target
    estimator = "hopfield"          # "hopfield", "rls" or "fixed"
    rls_p0 = 1e4                    # rls: initial covariance P0 = rls_p0 I
    models = "identified"           # initial channel models: "identified" or "thesis"

    [dispersion]                    # parameter = distribution (see PARAMETERS for the names)
    added_mass_factor = {normal = 10, unit = "%"}
    current_speed_fps = {uniform = [0.0, 0.3]}
    current_towards_deg = {uniform = [0.0, 360.0]}
    noise_x_ft = 0.5                # a bare number: fixed
    target = {choice = ["f64", "f32"]}

    [failure]                       # a run fails when any of these holds
    failsafe = true                 # the vehicle entered FAILSAFE
    nonfinite = true                # a non-finite state, sensor, actuator or telemetry value
    unresolved = true               # the path never resolved (range < 5 ft, then < 10 ft for 20 s)
    range_after_resolve_max_ft = 50.0
    cross_track_max_ft = 60.0       # optional bounds on other metrics

Distributions (one key each, plus options): ``normal = SIGMA`` with ``unit = "%"`` (of the nominal) or
``unit = "abs"`` (the parameter's own unit, the default) and optional ``mean`` (default the nominal);
``uniform = [LOW, HIGH]``; ``choice = [A, B, ...]`` with optional ``weights``; ``fixed = VALUE`` or a bare
value. A normal draw is clipped to the parameter's physical bounds (a time constant or a noise level is
never negative); a uniform range or a fixed value outside them, a sigma < 0, an unknown name or key is a
:class:`CampaignSpecError`: one line naming the key, raised before any run starts.

Parameters (:data:`PARAMETERS`; nominal values are the thesis vehicle's, factors are 1):

- hydrodynamic coefficients by group, multiplicative factors on the primed derivatives of
  :data:`sim_plant.auv.SDV_COEFFICIENTS` (one factor per group and run): ``added_mass_factor`` (the ``...dot``
  derivatives), ``linear_damping_factor`` (Yv Yp Yr Zw Zq Kv Kp Kr Muw Muq Nv Np Nr),
  ``control_derivatives_factor`` (every derivative in a surface deflection, ``dr``/``ds``/``db``),
  ``crossflow_drag_factor`` (Cdy and Cdz); one coefficient alone: ``coef_NAME_factor`` (e.g.
  ``coef_Zw_factor``), applied on top of its group's factor;
- ``mass_slug`` (weight follows, W = m g; inertias unchanged), ``buoyancy_lb``, ``zG_ft``, ``xB_ft``;
- actuators: ``surface_tau_s``, ``rpm_tau_s`` (first-order lags), ``surface_rate_rps``,
  ``rpm_rate_rpm_s`` (rate limits; nominal none: uniform or fixed only);
- sensors: ``noise_FIELD`` (standard deviation) and ``bias_FIELD`` for every field of
  :data:`sim_plant.sensors.SENSOR_FIELDS` (``noise_x_ft``, ``bias_psi_rad``, ...);
- water current: ``current_speed_fps`` and ``current_towards_deg`` (direction it flows to, from north);
- initial state: ``x0_ft``, ``y0_ft``, ``z0_ft`` (north, east, down), ``psi0_deg``;
- error of the initial channel models the firmware is built from (factors on the identified first-order
  model b / (s + a)): ``model_course_gain_factor``, ``model_course_pole_factor``, ...;
- controller: ``param_NAME`` for any parameter of :data:`firmware_py.params.PARAMS` (gains ``param_PF_KX``,
  R0 ``param_PF_R0``, lambda ``param_CRS_LAMBDA``, ...), checked against the table's range;
- ``target`` and ``estimator``: choice or fixed.

``estimator = "fixed"`` is the identified model's controller with adaptation off: the firmware's own
switch, ``ADP_MIN_SPEED`` (no adaptation below this surge speed) at its table maximum 5 ft/s, above the
NPS AUV's top speed (3.4 ft/s at 750 RPM), so theta stays theta0 (the case checks the ``adapting``
telemetry is never set and reports ``adapting_pct``). ``rls`` is the channels' least-squares estimator
(the Python float targets f64 and f32 only).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

from firmware_py.params import PARAMS
from firmware_py.targets.registry import get_target
from sim_plant.sensors import SENSOR_FIELDS

__all__ = ["CampaignSpecError", "CampaignSpec", "Dist", "PARAMETERS", "ESTIMATORS", "COEF_GROUPS",
           "load_spec", "parse_spec", "default_spec", "nominal_value", "MAX_RUNS"]

ESTIMATORS = ("hopfield", "rls", "fixed")
MISSION_KINDS = ("schedule", "waypoints")
MAX_RUNS = 1_000_000


class CampaignSpecError(ValueError):
    """A bad campaign spec: one line naming the key."""


# --- coefficient groups -------------------------------------------------------------------------------------

def _coef_groups() -> dict:
    from sim_plant.auv import SDV_COEFFICIENTS

    names = tuple(SDV_COEFFICIENTS)
    added = tuple(n for n in names if n.endswith("dot"))
    linear = ("Yv", "Yp", "Yr", "Zw", "Zq", "Kv", "Kp", "Kr", "Muw", "Muq", "Nv", "Np", "Nr")
    control = tuple(n for n in names if not n.endswith("dot") and any(s in n[1:] for s in ("dr", "ds", "db")))
    return {"added_mass": added, "linear_damping": linear, "control_derivatives": control}


#: group name -> the primed derivatives it scales (``crossflow_drag`` scales AuvParams.Cdy and Cdz)
COEF_GROUPS = _coef_groups()
CHANNELS = ("course", "depth", "surge")


@dataclass(frozen=True)
class ParamInfo:
    """One dispersible parameter: nominal value (None: a name, not a number), bounds, kind."""

    name: str
    nominal: object
    lo: float = -math.inf
    hi: float = math.inf
    kind: str = "number"          # "number", "target", "estimator"
    help: str = ""


def _params() -> dict:
    from sim_plant.auv import SDV_COEFFICIENTS, nps_auv

    nom = nps_auv()
    out = {}

    def add(name, nominal, lo=-math.inf, hi=math.inf, kind="number", help=""):
        out[name] = ParamInfo(name, nominal, lo, hi, kind, help)

    for g in COEF_GROUPS:
        add(f"{g}_factor", 1.0, 0.0, 10.0, help=f"factor on the {g.replace('_', ' ')} derivatives")
    add("crossflow_drag_factor", 1.0, 0.0, 10.0, help="factor on the cross-flow drag coefficients Cdy, Cdz")
    for c in SDV_COEFFICIENTS:
        add(f"coef_{c}_factor", 1.0, -10.0, 10.0, help=f"factor on {c}")
    add("mass_slug", nom.m_slug, 0.5 * nom.m_slug, 2.0 * nom.m_slug, help="mass (weight W = m g)")
    add("buoyancy_lb", nom.B_lb, 0.5 * nom.B_lb, 2.0 * nom.B_lb, help="buoyancy B")
    add("zG_ft", nom.zG_ft, 0.0, 1.0, help="centre of gravity below the centre of buoyancy")
    add("xB_ft", nom.xB_ft, -1.0, 1.0, help="centre of buoyancy, forward")
    add("surface_tau_s", 0.0, 0.0, 10.0, help="rudder and plane lag time constant")
    add("rpm_tau_s", 0.0, 0.0, 30.0, help="shaft lag time constant")
    add("surface_rate_rps", math.inf, 1e-3, math.inf, help="rudder and plane rate limit")
    add("rpm_rate_rpm_s", math.inf, 1e-3, math.inf, help="shaft rate limit")
    for f in SENSOR_FIELDS:
        add(f"noise_{f}", 0.0, 0.0, 1e3, help=f"sensor noise standard deviation of {f}")
        add(f"bias_{f}", 0.0, -1e3, 1e3, help=f"sensor bias of {f}")
    add("current_speed_fps", 0.0, 0.0, 5.0, help="water current speed")
    add("current_towards_deg", 0.0, -720.0, 720.0, help="direction the current flows to, from north")
    add("x0_ft", 0.0, -1e4, 1e4, help="initial north position")
    add("y0_ft", 0.0, -1e4, 1e4, help="initial east position")
    add("z0_ft", 0.0, 0.0, 1e3, help="initial depth")
    add("psi0_deg", 0.0, -720.0, 720.0, help="initial heading")
    for ch in CHANNELS:
        add(f"model_{ch}_gain_factor", 1.0, 0.05, 20.0, help=f"factor on the {ch} initial model's gain b")
        add(f"model_{ch}_pole_factor", 1.0, 0.05, 20.0, help=f"factor on the {ch} initial model's pole a")
    for d in PARAMS:
        add(f"param_{d.name}", d.default, d.min, d.max, help=d.description)
    add("target", None, kind="target", help="firmware arithmetic target (registry name)")
    add("estimator", None, kind="estimator", help="hopfield, rls or fixed")
    return out


#: every dispersible parameter by name
PARAMETERS = _params()


def nominal_value(name: str):
    """The nominal value of a parameter (what a run without dispersion uses)."""
    return PARAMETERS[name].nominal


# --- distributions ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dist:
    """One parameter's distribution: kind ``normal``, ``uniform``, ``choice`` or ``fixed`` and its numbers."""

    name: str
    kind: str
    sigma: float = 0.0            # normal, in the parameter's unit (a % sigma is converted at parse time)
    mean: object = None
    low: float = 0.0
    high: float = 0.0
    values: tuple = ()
    weights: tuple | None = None
    value: object = None

    def to_dict(self) -> dict:
        """The distribution as written in a spec (a normal's sigma in the parameter's unit)."""
        if self.kind == "normal":
            return {"normal": self.sigma, "mean": self.mean}
        if self.kind == "uniform":
            return {"uniform": [self.low, self.high]}
        if self.kind == "choice":
            out = {"choice": list(self.values)}
            if self.weights is not None:
                out["weights"] = list(self.weights)
            return out
        return {"fixed": self.value}

    def stream_key(self) -> int:
        """This parameter's own sub-stream key (its draws do not depend on which other parameters exist)."""
        return zlib.crc32(self.name.encode())

    def draw(self, rng):
        """One value from the numpy Generator ``rng`` (clipped to the parameter's bounds for a normal)."""
        info = PARAMETERS[self.name]
        if self.kind == "fixed":
            return self.value
        if self.kind == "normal":
            v = float(self.mean) + self.sigma * float(rng.standard_normal())
            return float(min(max(v, info.lo), info.hi))
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        i = int(rng.choice(len(self.values), p=self.weights))
        return self.values[i]


def _num(key, v, what="a number"):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignSpecError(f"{key}: {what} must be a finite number, got {v!r}")
    return float(v)


def _check_value(key, info: ParamInfo, v):
    """A fixed or choice value of ``info``: inside its bounds, or a known target / estimator."""
    if info.kind == "target":
        if not isinstance(v, str):
            raise CampaignSpecError(f"{key}: a target name, got {v!r}")
        try:
            return get_target(v).name
        except ValueError as exc:
            raise CampaignSpecError(f"{key}: {str(exc).splitlines()[0]}") from None
    if info.kind == "estimator":
        if v not in ESTIMATORS:
            raise CampaignSpecError(f"{key}: estimator must be one of {', '.join(ESTIMATORS)}, got {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
        raise CampaignSpecError(f"{key}: a number, got {v!r}")
    v = float(v)
    if not info.lo <= v <= info.hi:
        raise CampaignSpecError(f"{key}: {v:g} is outside the parameter's range [{info.lo:g}, {info.hi:g}]")
    return v


_DIST_KEYS = {"normal": {"unit", "mean"}, "uniform": set(), "choice": {"weights"}, "fixed": set()}


def parse_dist(name: str, raw) -> Dist:
    """The :class:`Dist` of parameter ``name`` from its TOML value (CampaignSpecError naming the key)."""
    key = f"dispersion.{name}"
    if name not in PARAMETERS:
        raise CampaignSpecError(f"{key}: unknown parameter {name!r} (see hil_bridge.campaign.spec.PARAMETERS)")
    info = PARAMETERS[name]
    if not isinstance(raw, dict):
        return Dist(name, "fixed", value=_check_value(key, info, raw))
    kinds = [k for k in raw if k in _DIST_KEYS]
    if len(kinds) != 1:
        raise CampaignSpecError(f"{key}: give exactly one of normal, uniform, choice, fixed, got {sorted(raw)}")
    kind = kinds[0]
    extra = set(raw) - {kind} - _DIST_KEYS[kind]
    if extra:
        raise CampaignSpecError(f"{key}: unknown key {sorted(extra)[0]!r} for a {kind} distribution")
    arg = raw[kind]
    if kind == "fixed":
        return Dist(name, "fixed", value=_check_value(key, info, arg))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise CampaignSpecError(f"{key}: choice takes a non-empty list, got {arg!r}")
        values = tuple(_check_value(key, info, v) for v in arg)
        w = raw.get("weights")
        if w is not None:
            if not isinstance(w, list) or len(w) != len(values):
                raise CampaignSpecError(f"{key}: weights must be a list of {len(values)} numbers, got {w!r}")
            w = [_num(key, x, "a weight") for x in w]
            if any(x < 0 for x in w) or sum(w) <= 0:
                raise CampaignSpecError(f"{key}: weights must be >= 0 with a positive sum, got {w!r}")
            w = tuple(x / sum(w) for x in w)
        return Dist(name, "choice", values=values, weights=w)
    if info.kind != "number":
        raise CampaignSpecError(f"{key}: {info.kind} takes choice or fixed, not {kind}")
    if kind == "uniform":
        if not isinstance(arg, list) or len(arg) != 2:
            raise CampaignSpecError(f"{key}: uniform takes [low, high], got {arg!r}")
        lo, hi = (_num(key, v, "a uniform bound") for v in arg)
        if not lo <= hi:
            raise CampaignSpecError(f"{key}: uniform range [{lo:g}, {hi:g}] is empty (low > high)")
        if lo < info.lo or hi > info.hi:
            raise CampaignSpecError(f"{key}: uniform range [{lo:g}, {hi:g}] leaves the parameter's range "
                                    f"[{info.lo:g}, {info.hi:g}]")
        return Dist(name, "uniform", low=lo, high=hi)
    sigma = _num(key, arg, "sigma")
    if sigma < 0:
        raise CampaignSpecError(f"{key}: sigma must be >= 0, got {sigma:g}")
    unit = raw.get("unit", "abs")
    if unit not in ("%", "abs"):
        raise CampaignSpecError(f"{key}: unit must be '%' (of the nominal) or 'abs', got {unit!r}")
    mean = _num(key, raw.get("mean", info.nominal), "mean") if math.isfinite(info.nominal) else None
    if mean is None:
        raise CampaignSpecError(f"{key}: nominal is {info.nominal:g}; give a uniform range or a fixed value")
    if not info.lo <= mean <= info.hi:
        raise CampaignSpecError(f"{key}: mean {mean:g} is outside the parameter's range [{info.lo:g}, {info.hi:g}]")
    if unit == "%":
        if mean == 0.0 and sigma > 0:
            raise CampaignSpecError(f"{key}: sigma in % of a zero nominal; give unit = 'abs'")
        sigma = abs(mean) * sigma / 100.0
    return Dist(name, "normal", sigma=sigma, mean=mean)


# --- the spec -----------------------------------------------------------------------------------------------

#: default bound on the range after the path resolved: the nominal waypoint mission peaks at 21.7 ft after
#: resolving (its corners), so 50 ft is "lost the path", not "took a corner wide"
DEFAULT_RANGE_AFTER_RESOLVE_MAX_FT = 50.0

#: failure criteria: key -> kind ("flag": bool, "bound": a metric column's upper bound)
FAILURE_FLAGS = ("failsafe", "nonfinite", "unresolved")
FAILURE_BOUNDS = {
    "range_after_resolve_max_ft": "range_max_after_resolve_ft",
    "range_max_ft": "range_max_ft",
    "range_mean_ft": "range_mean_ft",
    "cross_track_max_ft": "cross_track_max_ft",
    "depth_err_max_after_60s_ft": "depth_err_max_after_60s_ft",
    "divergence_max_ft": "divergence_max_ft",
    "overflow_count": "overflow_count",
}

_CAMPAIGN_KEYS = ("runs", "seed", "mission", "duration_s", "ts_s", "target", "estimator", "models", "batch_size",
                  "rls_p0")
#: initial RLS covariance P0 = rls_p0 I of estimator rls: the channel image's default (ChannelSpec.rls_p0)
DEFAULT_RLS_P0 = 1e4


@dataclass(frozen=True)
class CampaignSpec:
    """A checked campaign (build with :func:`parse_spec` / :func:`load_spec`).

    Attributes
    ----------
    runs, seed : int
    mission : str
    duration_s, ts_s : float
    target, estimator, models : str
        Defaults of every run (a ``target`` / ``estimator`` dispersion overrides them per run).
    dispersion : tuple of Dist
        In the order given (each draws from its own sub-stream, so the order does not matter).
    failure : dict
        Flags (``failsafe``, ``nonfinite``, ``unresolved``: bool) and bounds (``range_after_resolve_max_ft``,
        ...: float or None).
    batch_size : int
        Runs per executor task, flown at once on the batched plant; 0 (default): :func:`auto_batch_size`.
    rls_p0 : float
        Initial covariance P0 = rls_p0 I of the ``rls`` estimator in every channel (default the channel
        image's 1e4; the nominal waypoint mission goes to FAILSAFE with it at 20 s, it flies with 1).
    """

    runs: int = 100
    seed: int = 0
    mission: str = "waypoints"
    duration_s: float = 300.0
    ts_s: float = 0.1
    target: str = "f64"
    estimator: str = "hopfield"
    models: str = "identified"
    dispersion: tuple = ()
    failure: dict = field(default_factory=dict)
    batch_size: int = 0
    rls_p0: float = DEFAULT_RLS_P0

    @property
    def ticks(self) -> int:
        """Ticks of one run."""
        return int(round(self.duration_s / self.ts_s)) + 1

    def dist_names(self) -> tuple:
        """Names of the dispersed parameters, in spec order."""
        return tuple(d.name for d in self.dispersion)

    def replace(self, **kw) -> "CampaignSpec":
        """A copy with fields changed, checked again (the quick flags override the file)."""
        d = {k: getattr(self, k) for k in _CAMPAIGN_KEYS}
        d.update(kw)
        disp = {x.name: x for x in d.pop("dispersion", self.dispersion)}
        return _build(d, disp, dict(self.failure))

    def to_dict(self) -> dict:
        """JSON-ready description (summary.json)."""
        return {"runs": self.runs, "seed": self.seed, "mission": self.mission, "duration_s": self.duration_s,
                "ts_s": self.ts_s, "target": self.target, "estimator": self.estimator, "models": self.models,
                "batch_size": self.batch_size, "rls_p0": self.rls_p0, "failure": dict(self.failure),
                "dispersion": {d.name: d.to_dict() for d in self.dispersion}}


def _int(key, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise CampaignSpecError(f"{key}: a whole number in [{lo}, {hi}], got {v!r}")
    return v


def _build(c: dict, disp: dict, failure: dict) -> CampaignSpec:
    runs = _int("campaign.runs", c.get("runs", 100), 1, MAX_RUNS)
    seed = _int("campaign.seed", c.get("seed", 0), 0, 2 ** 63 - 1)
    batch = _int("campaign.batch_size", c.get("batch_size", 0), 0, 10_000)
    mission = c.get("mission", "waypoints")
    if mission not in MISSION_KINDS:
        raise CampaignSpecError(f"campaign.mission: one of {', '.join(MISSION_KINDS)}, got {mission!r}")
    dur = _num("campaign.duration_s", c.get("duration_s", 300.0))
    ts = _num("campaign.ts_s", c.get("ts_s", 0.1))
    if not (0 < ts <= 1.0):
        raise CampaignSpecError(f"campaign.ts_s: in (0, 1] s, got {ts:g}")
    if not (dur > 0) or dur / ts > 2_000_000:
        raise CampaignSpecError(f"campaign.duration_s: positive and at most 2e6 ticks, got {dur:g}")
    target = _check_value("campaign.target", PARAMETERS["target"], c.get("target", "f64"))
    est = _check_value("campaign.estimator", PARAMETERS["estimator"], c.get("estimator", "hopfield"))
    rls_p0 = _num("campaign.rls_p0", c.get("rls_p0", DEFAULT_RLS_P0))
    if not rls_p0 > 0:
        raise CampaignSpecError(f"campaign.rls_p0: a positive covariance, got {rls_p0:g}")
    models = c.get("models", "identified")
    if models not in ("identified", "thesis"):
        raise CampaignSpecError(f"campaign.models: 'identified' or 'thesis', got {models!r}")
    fail = {"failsafe": True, "nonfinite": True, "unresolved": True,
            "range_after_resolve_max_ft": DEFAULT_RANGE_AFTER_RESOLVE_MAX_FT}
    for k, v in failure.items():
        if k in FAILURE_FLAGS:
            if not isinstance(v, bool):
                raise CampaignSpecError(f"failure.{k}: true or false, got {v!r}")
        elif k in FAILURE_BOUNDS:
            if v is not None:
                v = _num(f"failure.{k}", v, "a bound")
                if v < 0:
                    raise CampaignSpecError(f"failure.{k}: a bound >= 0, got {v:g}")
        else:
            raise CampaignSpecError(f"failure.{k}: unknown criterion (flags {', '.join(FAILURE_FLAGS)}; bounds "
                                    f"{', '.join(FAILURE_BOUNDS)})")
        fail[k] = v
    spec = CampaignSpec(runs=runs, seed=seed, mission=mission, duration_s=dur, ts_s=ts, target=target,
                        estimator=est, models=models, dispersion=tuple(disp.values()), failure=fail,
                        batch_size=batch, rls_p0=rls_p0)
    _check_combinations(spec)
    return spec


def _choices(spec, name, default):
    for d in spec.dispersion:
        if d.name == name:
            return d.values if d.kind == "choice" else (d.value,)
    return (default,)


def _check_combinations(spec: CampaignSpec) -> None:
    """Target x estimator pairs the firmware cannot build fail here, not in run 537."""
    for t in _choices(spec, "target", spec.target):
        tgt = get_target(t)
        for e in _choices(spec, "estimator", spec.estimator):
            if e == "rls" and not (tgt.is_float and not tgt.native):
                raise CampaignSpecError(f"estimator: rls runs on the Python float targets (f64, f32) only, not {t}")


def parse_spec(doc: dict) -> CampaignSpec:
    """A :class:`CampaignSpec` from a parsed TOML document (CampaignSpecError: one line naming the key)."""
    if not isinstance(doc, dict):
        raise CampaignSpecError("spec: a TOML table")
    unknown = set(doc) - {"campaign", "dispersion", "failure"}
    if unknown:
        raise CampaignSpecError(f"{sorted(unknown)[0]}: unknown table (campaign, dispersion, failure)")
    c, disp, fail = (doc.get(k, {}) for k in ("campaign", "dispersion", "failure"))
    for k, t in (("campaign", c), ("dispersion", disp), ("failure", fail)):
        if not isinstance(t, dict):
            raise CampaignSpecError(f"{k}: a table, got {t!r}")
    bad = set(c) - set(_CAMPAIGN_KEYS)
    if bad:
        raise CampaignSpecError(f"campaign.{sorted(bad)[0]}: unknown key ({', '.join(_CAMPAIGN_KEYS)})")
    return _build(c, {name: parse_dist(name, raw) for name, raw in disp.items()}, fail)


def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:          # Python 3.10
        import tomli as tomllib
    return tomllib


def load_spec(path: str) -> CampaignSpec:
    """Read and check a spec file (CampaignSpecError for a missing file, bad TOML or a bad key)."""
    tomllib = _toml()
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise CampaignSpecError(f"{path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignSpecError(f"{path}: not valid TOML: {str(exc).splitlines()[0]}") from None
    return parse_spec(doc)


#: the default dispersion of ``hopfield-auv campaign`` without a spec file (and of campaigns/dispersed.toml):
#: coefficients +-20 % (one sigma 10 %, so 95 % of the draws within +-20 %), sensor noise at the level the
#: sensor plausibility checks are sized for, small biases, a current up to 0.3 ft/s from any direction
DEFAULT_DISPERSION = {
    "added_mass_factor": {"normal": 10.0, "unit": "%"},
    "linear_damping_factor": {"normal": 10.0, "unit": "%"},
    "control_derivatives_factor": {"normal": 10.0, "unit": "%"},
    "crossflow_drag_factor": {"normal": 10.0, "unit": "%"},
    "noise_u_fps": 0.05, "noise_v_fps": 0.05, "noise_w_fps": 0.05,
    "noise_p_rps": 0.005, "noise_q_rps": 0.005, "noise_r_rps": 0.005,
    "noise_x_ft": 0.5, "noise_y_ft": 0.5, "noise_z_ft": 0.05,
    "noise_phi_rad": 0.005, "noise_theta_rad": 0.005, "noise_psi_rad": 0.005,
    "bias_psi_rad": {"normal": 0.01},
    "bias_z_ft": {"normal": 0.1},
    "current_speed_fps": {"uniform": [0.0, 0.3]},
    "current_towards_deg": {"uniform": [0.0, 360.0]},
}


def auto_batch_size(runs: int, workers: int) -> int:
    """Runs per task when the spec leaves it open: the runs shared evenly over the workers, at most 500 per
    task (the batched plant's per-operation overhead is spread over the batch: 0.7 ms per derivative call at
    100 vehicles, about 22 us per vehicle-tick at 500; a 300 s batch of 500 holds about 300 MB of records).
    A worker lost mid-campaign costs its batch, which another worker reruns."""
    return max(1, min(500, -(-int(runs) // max(1, int(workers)))))


def default_spec(**campaign) -> CampaignSpec:
    """The spec of ``hopfield-auv campaign`` without a file: :data:`DEFAULT_DISPERSION` and ``campaign`` keys."""
    return parse_spec({"campaign": campaign, "dispersion": dict(DEFAULT_DISPERSION)})
