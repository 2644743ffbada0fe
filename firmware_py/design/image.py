"""Channel specification -> immutable controller image (the thesis's "automatic generation" wish).

A :class:`ChannelSpec` says what the engineer wants (plant order, reference and observer bandwidths,
weight-filter pole, Hopfield gain, neuron, integrator, sample time, initial model). :func:`build_image`
turns it into a :class:`ChannelImage`: every discretized matrix and constant the step code needs, and
nothing it must compute at run time. Images serialize to JSON and back exactly (floats are written with
``repr``, which round-trips every float64). A :class:`TargetImage` is one target's constants derived from a
channel image (built by :mod:`.target_image` and :mod:`.analog_design`).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from fixedpoint import QFormat

from .diophantine import DesignError, find_hk
from .polynomials import as_poly, butterworth
from .realization import controllable_canonical, discretize

__all__ = ["ChannelSpec", "ChannelImage", "TargetImage", "build_image", "NEURONS", "INTEGRATORS", "ESTIMATORS"]

NEURONS = ("linear", "saturation", "sigmoid", "tanh")
INTEGRATORS = ("exact", "euler", "rk4", "rkf45", "implicit")
ESTIMATORS = ("hopfield", "rls")
IMAGE_VERSION = 1


@dataclass(frozen=True)
class ChannelSpec:
    """What a DAC channel should be (inputs of the image builder).

    Parameters
    ----------
    n_order, m_zeros : int
        Assumed plant order N and number of zeros M < N.
    ref_bw_rad_s : float
        Reference-model bandwidth w0: p*(s) is the Butterworth polynomial of order N-M.
    obs_bw_rad_s : float or None
        Observer bandwidth; None means 4 w0 (thesis ch. IV.A.2). q(s) is Butterworth of order N.
    alpha_rad_s : float
        Weight-filter pole alpha of alpha/(s+alpha) that forms T and C (eq. 3-11).
    lam : float
        Hopfield gain lambda multiplying T and C.
    neuron : str
        'linear', 'saturation', 'sigmoid' or 'tanh'.
    maxval : float
        Neuron bound for saturation/sigmoid/tanh (inf: unbounded saturation = linear).
    integrator : str
        'exact' (matrix exponential, linear/saturation only), 'euler', 'rk4', 'implicit'
        (backward-Euler sub-steps, A-stable) or 'rkf45'.
    substeps : int
        Fixed sub-steps per sample for 'euler'/'rk4'.
    rkf_tol : float
        Relative tolerance of the adaptive Runge-Kutta-Fehlberg 4(5) integrator.
    estimator : str
        'hopfield' or 'rls' (eq. 2-20, the baseline).
    rls_forget : float or None
        RLS forgetting factor; None means exp(-alpha Ts), the same memory as the weight filter.
    rls_p0 : float
        Initial RLS covariance P0 = rls_p0 * I.
    ts_s : float
        Sample time in s.
    theta0 : tuple of float or None
        Initial parameters [h1..hN, k1..kN, gp]; None: the Diophantine solution of the initial model.
    model_num, model_den : tuple of float or None
        Initial plant model r(s)/p(s); gives theta0 (if not given) and the g_p bound.
    gp_beta : float or None
        g_p bound: |g_p| is kept >= gp_beta * |g_p_hat| with the sign of g_p_hat = 1/r1; None: no bound.
    gp_hat : float or None
        Estimate of g_p for the bound; None: 1/r1 of the initial model.
    u_min, u_max : float
        Actuator limits of the control output.
    tc_hold_ticks : int
        Zero-order hold of T and C: the network sees T, C refreshed every this many ticks (1: every tick).
    sat_freeze : bool
        Suppress an estimator update that would drive a saturated actuator further into saturation.
    y_hold : str
        Reconstruction of the measured output between samples in the filters ('foh' or 'zoh').
    """

    n_order: int = 1
    m_zeros: int = 0
    ref_bw_rad_s: float = 1.0
    obs_bw_rad_s: float | None = None
    alpha_rad_s: float = 1.0
    lam: float = 1.0
    neuron: str = "linear"
    maxval: float = math.inf
    integrator: str = "exact"
    substeps: int = 10
    rkf_tol: float = 1e-6
    estimator: str = "hopfield"
    rls_forget: float | None = None
    rls_p0: float = 1e4
    ts_s: float = 0.1
    theta0: tuple | None = None
    model_num: tuple | None = None
    model_den: tuple | None = None
    gp_beta: float | None = None
    gp_hat: float | None = None
    u_min: float = -math.inf
    u_max: float = math.inf
    tc_hold_ticks: int = 1
    sat_freeze: bool = False
    y_hold: str = "foh"

    def to_dict(self) -> dict:
        """Plain dict of the specification (JSON-ready; inf written as the string 'inf')."""
        d = dataclasses.asdict(self)
        return {k: _enc(v) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ChannelSpec":
        """Inverse of :meth:`to_dict`."""
        kw = {k: _dec(v) for k, v in d.items()}
        for k in ("theta0", "model_num", "model_den"):
            if kw.get(k) is not None:
                kw[k] = tuple(kw[k])
        return cls(**kw)


def _enc(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    if isinstance(v, (tuple, list)):
        return [_enc(x) for x in v]
    return v


def _dec(v):
    if v in ("inf", "-inf", "nan"):
        return float(v)
    if isinstance(v, list):
        return [_dec(x) for x in v]
    return v


_ARRAYS = ("pstar", "q", "f_phi", "f_gy_prev", "f_gy_now", "f_gu", "q_phi", "q_gy_prev", "q_gy_now",
           "q_gu", "m_phi", "m_g", "theta0")


@dataclass(frozen=True, eq=False)
class ChannelImage:
    """Everything the DAC step code needs, discretized at ``ts_s`` (read-only arrays).

    Regressor filter 1/(p* q) (order nf = 2N - M, eq. 4-1/4-2): ``f_phi``, ``f_gy_prev``/``f_gy_now``
    for y, ``f_gu`` (ZOH) for u. Control-law filter 1/q (order N, eq. 4-3): ``q_phi``, ``q_gy_*``,
    ``q_gu``. Reference model p*(0)/p*(s) (ZOH in v): ``m_phi``, ``m_g``, output ``pstar0 * m[-1]``.
    Weight filter alpha/(s+alpha) (eq. 3-11) as ``tc_decay`` = exp(-alpha Ts), ``tc_gain`` = 1 - tc_decay.
    """

    spec: ChannelSpec
    n_order: int
    m_zeros: int
    n_filter: int
    n_params: int
    pstar: np.ndarray
    q: np.ndarray
    pstar0: float
    f_phi: np.ndarray
    f_gy_prev: np.ndarray
    f_gy_now: np.ndarray
    f_gu: np.ndarray
    q_phi: np.ndarray
    q_gy_prev: np.ndarray
    q_gy_now: np.ndarray
    q_gu: np.ndarray
    m_phi: np.ndarray
    m_g: np.ndarray
    tc_decay: float
    tc_gain: float
    theta0: np.ndarray
    gp_bound_on: bool
    gp_min_abs: float
    gp_sign: float
    rls_forget: float
    version: int = IMAGE_VERSION

    def to_json(self) -> str:
        """Serialize to a JSON string (exact round trip through :meth:`from_json`)."""
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "spec":
                v = v.to_dict()
            elif isinstance(v, np.ndarray):
                v = _enc(v.tolist())
            else:
                v = _enc(v)
            d[f.name] = v
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "ChannelImage":
        """Rebuild an image from :meth:`to_json` output."""
        d = json.loads(text)
        if d.get("version") != IMAGE_VERSION:
            raise ValueError(f"image version {d.get('version')!r} is not supported (expected {IMAGE_VERSION})")
        kw = {}
        for f in dataclasses.fields(cls):
            v = d[f.name]
            if f.name == "spec":
                v = ChannelSpec.from_dict(v)
            elif f.name in _ARRAYS:
                v = _ro(np.array(_dec(v), dtype=np.float64))
            else:
                v = _dec(v)
            kw[f.name] = v
        return cls(**kw)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.flags.writeable = False
    return a


def _check_spec(spec: ChannelSpec) -> None:
    def pos(name, v):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise DesignError(f"{name} must be positive and finite, got {v!r}")
    if int(spec.n_order) != spec.n_order or spec.n_order < 1:
        raise DesignError(f"plant order N must be an integer >= 1, got {spec.n_order!r}")
    if int(spec.m_zeros) != spec.m_zeros or spec.m_zeros < 0:
        raise DesignError(f"number of zeros M must be an integer >= 0, got {spec.m_zeros!r}")
    if spec.m_zeros >= spec.n_order:
        raise DesignError(f"M = {spec.m_zeros} zeros must be below N = {spec.n_order} poles")
    pos("reference bandwidth", spec.ref_bw_rad_s)
    if spec.obs_bw_rad_s is not None:
        pos("observer bandwidth", spec.obs_bw_rad_s)
    pos("weight-filter pole alpha", spec.alpha_rad_s)
    pos("lambda", spec.lam)
    pos("sample time", spec.ts_s)
    if not (spec.maxval > 0):
        raise DesignError(f"maxval must be positive, got {spec.maxval!r}")
    if spec.neuron not in NEURONS:
        raise DesignError(f"neuron must be one of {', '.join(NEURONS)}, got {spec.neuron!r}")
    if spec.integrator not in INTEGRATORS:
        raise DesignError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {spec.integrator!r}")
    if spec.estimator not in ESTIMATORS:
        raise DesignError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {spec.estimator!r}")
    if spec.integrator in ("exact", "implicit") and spec.neuron not in ("linear", "saturation"):
        raise DesignError(f"exact integration needs a linear or saturation neuron, not {spec.neuron!r} (use rkf45)")
    if spec.neuron in ("sigmoid", "tanh") and not math.isfinite(spec.maxval):
        raise DesignError(f"a {spec.neuron} neuron needs a finite maxval")
    if int(spec.substeps) != spec.substeps or spec.substeps < 1:
        raise DesignError(f"substeps must be an integer >= 1, got {spec.substeps!r}")
    if int(spec.tc_hold_ticks) != spec.tc_hold_ticks or spec.tc_hold_ticks < 1:
        raise DesignError(f"tc_hold_ticks must be an integer >= 1, got {spec.tc_hold_ticks!r}")
    if spec.rls_forget is not None and not (0 < spec.rls_forget <= 1):
        raise DesignError(f"RLS forgetting factor must be in (0, 1], got {spec.rls_forget!r}")
    pos("RLS initial covariance", spec.rls_p0)
    if spec.gp_beta is not None and not (math.isfinite(spec.gp_beta) and spec.gp_beta > 0):
        raise DesignError(f"g_p bound beta must be positive, got {spec.gp_beta!r}")
    if not (spec.u_min < spec.u_max):
        raise DesignError(f"actuator limits need u_min < u_max, got [{spec.u_min}, {spec.u_max}]")
    if spec.y_hold not in ("zoh", "foh"):
        raise DesignError(f"y_hold must be 'zoh' or 'foh', got {spec.y_hold!r}")


def build_image(spec: ChannelSpec) -> ChannelImage:
    """Design a DAC channel: polynomials, Diophantine initial parameters, discretized filters.

    Parameters
    ----------
    spec : ChannelSpec

    Returns
    -------
    ChannelImage

    Raises
    ------
    DesignError
        If the specification is inconsistent (message says which condition).
    """
    _check_spec(spec)
    n, m = int(spec.n_order), int(spec.m_zeros)
    nf = 2 * n - m
    npar = 2 * n + 1
    obs_bw = spec.obs_bw_rad_s if spec.obs_bw_rad_s is not None else 4.0 * spec.ref_bw_rad_s
    pstar = butterworth(n - m, spec.ref_bw_rad_s)
    q = butterworth(n, obs_bw)
    ts = float(spec.ts_s)

    sol = None
    if spec.model_num is not None or spec.model_den is not None:
        if spec.model_num is None or spec.model_den is None:
            raise DesignError("an initial plant model needs both model_num and model_den")
        num = as_poly(spec.model_num, "model numerator")
        den = as_poly(spec.model_den, "model denominator")
        if den.size - 1 != n or num.size - 1 != m:
            raise DesignError(f"initial model has N={den.size - 1}, M={num.size - 1} but the channel is N={n}, M={m}")
        den_monic = den / den[0]
        sol = find_hk(den_monic, num / den[0], pstar, q)
    if spec.theta0 is not None:
        theta0 = np.asarray(spec.theta0, dtype=np.float64)
        if theta0.shape != (npar,) or not np.all(np.isfinite(theta0)):
            raise DesignError(f"theta0 needs {npar} finite values [h1..hN, k1..kN, gp], got {list(spec.theta0)}")
    elif sol is not None:
        theta0 = sol.theta
    else:
        raise DesignError("give theta0 or an initial plant model (model_num, model_den)")

    gp_hat = spec.gp_hat if spec.gp_hat is not None else (sol.gp if sol is not None else None)
    gp_bound_on = spec.gp_beta is not None
    if gp_bound_on:
        if gp_hat is None or not math.isfinite(gp_hat) or gp_hat == 0:
            raise DesignError("the g_p bound needs gp_hat or an initial plant model")
        gp_min_abs = float(spec.gp_beta * abs(gp_hat))
        gp_sign = 1.0 if gp_hat > 0 else -1.0
    else:
        gp_min_abs, gp_sign = 0.0, (1.0 if theta0[-1] >= 0 else -1.0)

    af, bf = controllable_canonical(np.polymul(pstar, q))        # 1/(p* q), eq. 4-2
    fy = discretize(af, bf, ts, spec.y_hold)
    fu = discretize(af, bf, ts, "zoh")
    aq, bq = controllable_canonical(q)                           # 1/q, eq. 4-3
    qy = discretize(aq, bq, ts, spec.y_hold)
    qu = discretize(aq, bq, ts, "zoh")
    am, bm = controllable_canonical(pstar)                       # reference model 1/p*
    mz = discretize(am, bm, ts, "zoh")
    decay = math.exp(-spec.alpha_rad_s * ts)
    forget = spec.rls_forget if spec.rls_forget is not None else decay
    return ChannelImage(
        spec=spec, n_order=n, m_zeros=m, n_filter=nf, n_params=npar,
        pstar=_ro(pstar), q=_ro(q), pstar0=float(pstar[-1]),
        f_phi=_ro(fy.phi), f_gy_prev=_ro(fy.g_prev), f_gy_now=_ro(fy.g_now), f_gu=_ro(fu.g_prev),
        q_phi=_ro(qy.phi), q_gy_prev=_ro(qy.g_prev), q_gy_now=_ro(qy.g_now), q_gu=_ro(qu.g_prev),
        m_phi=_ro(mz.phi), m_g=_ro(mz.g_prev),
        tc_decay=decay, tc_gain=1.0 - decay, theta0=_ro(theta0),
        gp_bound_on=gp_bound_on, gp_min_abs=gp_min_abs, gp_sign=gp_sign, rls_forget=float(forget),
    )


@dataclass(frozen=True, eq=False)
class TargetImage:
    """Constants of one channel on one target (read-only; built by
    :func:`firmware_py.design.target_image.build_target_image`).

    Attributes
    ----------
    target : str
    kind : {'float', 'fixed', 'analog', 'record'}
    channel : ChannelImage
        The float64 image it was derived from.
    word_bits : int or None
    frac : dict
        Fixed point: signal name -> int64 array of per-element fraction lengths.
    consts : dict
        Fixed point: constant name -> (raw int64 array, frac int64 array).
    integrator : str
        'implicit', 'euler' or 'rk4' (fixed point), 'analog-implicit'; the float targets use the channel image's.
    substeps : int
    ranges : dict
        Signal name -> abs-max array used (JSON-ready through :meth:`summary`).
    analog : dict
        Analog target: volts per unit per signal and the circuit's error settings.
    """

    target: str
    kind: str
    channel: object
    word_bits: int | None = None
    frac: dict = field(default_factory=dict)
    consts: dict = field(default_factory=dict)
    integrator: str = "exact"
    substeps: int = 1
    margin: float = 2.0
    ranges: dict = field(default_factory=dict)
    analog: dict = field(default_factory=dict)
    capacity: int = 0

    def formats(self) -> dict:
        """{signal: [QFormat string per element]} (fixed point)."""
        w = self.word_bits
        return {k: [str(QFormat(True, w, int(f))) for f in np.ravel(v)] for k, v in self.frac.items()}

    def summary(self) -> dict:
        """JSON-ready description: target, word, integrator, sub-steps, formats."""
        d = {"target": self.target, "kind": self.kind, "word_bits": self.word_bits, "integrator": self.integrator,
             "substeps": self.substeps, "margin": self.margin}
        if self.kind == "fixed":
            d["formats"] = self.formats()
        if self.kind == "analog":
            d["analog"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.analog.items()}
        return d
