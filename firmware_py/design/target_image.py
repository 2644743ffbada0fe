"""Design time: a :class:`~firmware_py.design.image.ChannelImage` + ranges of a reference run -> one target's image.

Targets (:data:`firmware_py.targets.registry.TARGETS`, by their ``kind``): float (``f64``, ``f32``, ``c-f32``; no
ranges needed), fixed point (``fxW`` for a word length W in 8..32 and ``c-fx32``; integer state, per-element Q
formats from range analysis) and ``analog`` (volt scales from the same ranges, see
:mod:`firmware_py.design.analog_design`).

Ranges come from a float64 reference run of the same scenario logged by the ``record`` target
(:func:`firmware_py.targets.record.signals`): every firmware signal w_y, w_u, xq_y, xq_u, m, phi, x, T, C,
theta, u_raw, y_model, y, v, plus the derived products the fixed-point step forms (gain phi, gain x,
p*(0) v and the network derivative dtheta = T theta + C). Each *element* gets
:func:`fixedpoint.propose_format` (``margin`` headroom) at the target word length; constants get the format
with the most fraction bits that holds them exactly in range (margin 1).

The fixed-point Hopfield step integrates in ``substeps`` fixed sub-steps, no matrix exponential:
``implicit`` (the vehicle default: backward Euler, (I - lam h T) theta+ = theta + lam h C solved by an
integer LDL' factorization once per tick; A-stable, so the sub-step count is the channel's, and it needs a
division per pivot, which every MCU has), or the explicit ``euler``/``rk4`` (no division; the count is the
smallest keeping lam * h * margin * max trace(-T) below ``stab_target``, 0.1 Euler, 1.0 RK4, of stability
limits about 2 and 2.8, which stiff channels turn into thousands of sub-steps).
"""
from __future__ import annotations

import math

import numpy as np

from fixedpoint import propose_format

from ..targets.registry import fixed_target, get_target
from .analog_design import design_channel
from .image import TargetImage

__all__ = ["TargetImage", "build_target_image", "derived_signals", "implicit_signals"]

#: explicit Euler/RK4 sub-steps per tick a fixed-point image may ask for (more: the channel is stiff)
MAX_EXPLICIT_SUBSTEPS = 256


def derived_signals(image, sig: dict) -> dict:
    """Add the products the fixed-point step forms to a reference log (see the module docstring)."""
    out = dict(sig)
    g = float(image.tc_gain)
    out["gphi"] = -g * sig["phi"]
    out["gx"] = g * sig["x"]
    out["pv"] = float(image.pstar0) * sig["v"]
    out["dtheta"] = np.einsum("kij,kj->ki", sig["T"], sig["theta_prev"]) + sig["C"]
    out["u"] = np.concatenate([np.ravel(sig["u_raw"]), np.ravel(sig["u_prev"])])
    return out


def implicit_signals(sig: dict, hl: float) -> dict:
    """Intermediates of the fixed-point implicit step for every logged tick (float64, for range analysis).

    M = I - hl T (symmetric, M >= I), its LDL' factors (L unit lower, E = L D below the diagonal, D > 0),
    then for one sub-step b = theta + hl C, forward z (L z = b), scaled yd = z / D (backward gives theta).
    """
    t = np.asarray(sig["T"], np.float64)
    k, n, _ = t.shape if t.ndim == 3 else (0, 0, 0)
    m = np.eye(n)[None, :, :] - hl * t
    lo = np.zeros_like(m)
    e = np.zeros_like(m)
    d = np.zeros((k, n))
    for j in range(n):
        d[:, j] = m[:, j, j] - np.einsum("ki,ki->k", lo[:, j, :j], e[:, j, :j])
        for i in range(j + 1, n):
            e[:, i, j] = m[:, i, j] - np.einsum("ki,ki->k", lo[:, i, :j], e[:, j, :j])
            lo[:, i, j] = e[:, i, j] / d[:, j]
    b = np.asarray(sig["theta_prev"], np.float64) + hl * np.asarray(sig["C"], np.float64)
    z = np.zeros_like(b)
    for i in range(n):
        z[:, i] = b[:, i] - np.einsum("ki,ki->k", lo[:, i, :i], z[:, :i])
    return {"M": m, "E": e, "L": lo, "D": d, "b": b, "z": z, "yd": z / np.where(d > 0, d, 1.0)}


def _absmax(a, shape):
    a = np.asarray(a, np.float64)
    if a.size == 0:
        return np.zeros(shape)
    a = np.where(np.isfinite(a), np.abs(a), 0.0)
    return a.max(axis=0).reshape(shape) if a.ndim > len(shape) else a.reshape(shape)


def _frac_of(absmax, w, margin):
    flat = [propose_format(float(v), w, margin).frac_bits for v in np.ravel(absmax)]
    return np.array(flat, np.int64).reshape(np.shape(absmax))


def _const(values, w):
    """Constant -> (raw, frac): the most fraction bits with the value in range; zero -> frac w-1."""
    v = np.atleast_1d(np.asarray(values, np.float64))
    frac = _frac_of(np.abs(v), w, 1.0)
    raw = np.rint(np.ldexp(v, frac)).astype(np.int64)
    hi = (1 << (w - 1)) - 1
    raw = np.clip(raw, -hi - 1, hi)
    return raw.reshape(np.shape(values) or (1,)), frac.reshape(np.shape(values) or (1,))


def build_target_image(channel_image, target, ranges: dict | None = None, word_bits: int | None = None,
                       margin: float = 2.0, integrator: str | None = None, substeps: int | None = None,
                       stab_target: float | None = None, analog_options: dict | None = None,
                       capacity: int = 200_000) -> TargetImage:
    """Turn a channel image (+ a reference run's signals) into one target's image.

    Parameters
    ----------
    channel_image : ChannelImage
    target : str or Target
        A name or record of :mod:`firmware_py.targets.registry` ('f64', 'f32', 'fxW' with W = 8..32, 'analog',
        'c-f32', 'c-fx32', or 'record', the logging reference).
    ranges : dict, optional
        Reference log {signal: array (ticks, ...)} from :func:`firmware_py.targets.record.signals`; needed
        for fixed point, optional for analog (None: unscaled, 1 V per unit).
    word_bits : int, optional
        Overrides the word length of a 'fx' target.
    margin : float
        Range headroom factor.
    integrator : {'euler', 'rk4', 'implicit'} or None
        Fixed-point Hopfield sub-step method; None: 'implicit' when the channel image integrates implicitly
        (the vehicle default), else 'euler'.
    substeps : int, optional
        Fixed number of sub-steps (default: from the T range and ``stab_target``).
    stab_target : float, optional
        lam h margin max tr(-T) limit for the automatic sub-step count.
    analog_options : dict, optional
        Analog circuit settings (see :func:`firmware_py.design.analog_design.design_channel`).
    capacity : int
        Log rows of the 'record' target.

    Raises
    ------
    ValueError
        Unknown target, unsupported estimator/neuron on the target, missing ranges.
    """
    t = get_target(target)
    if t.is_float:
        return TargetImage(target=t.name, kind="float", channel=channel_image, integrator=channel_image.spec.integrator,
                           substeps=int(channel_image.spec.substeps), margin=margin)
    if t.kind == "record":
        return TargetImage(target=t.name, kind="record", channel=channel_image, capacity=int(capacity))
    if t.kind == "analog":
        return design_channel(channel_image, ranges, margin=margin, options=analog_options or {})
    w = int(word_bits) if word_bits is not None else t.word_bits
    # a C build keeps its name at its own word length; any other word is the Python fxW (ValueError off 8..32)
    target = t.name if t.native and w == t.word_bits else fixed_target(w).name
    spec = channel_image.spec
    if spec.estimator != "hopfield":
        raise ValueError(f"the fixed-point targets run the Hopfield estimator only (RLS needs a division), not {spec.estimator!r}")
    if spec.neuron not in ("linear", "saturation"):
        raise ValueError(f"the fixed-point targets need a linear or saturation neuron (no exp/tanh), not {spec.neuron!r}")
    if integrator is None:
        integrator = "implicit" if spec.integrator == "implicit" else "euler"
    if integrator not in ("euler", "rk4", "implicit"):
        raise ValueError(f"fixed-point integrator must be 'euler', 'rk4' or 'implicit', not {integrator!r}")
    if ranges is None:
        raise ValueError(f"target {target} needs ranges from a float64 reference run (record target)")
    im = channel_image
    n, nf, npar = im.n_order, im.n_filter, im.n_params
    nm = im.m_phi.shape[0]
    sig = derived_signals(im, ranges)
    shapes = {"y": (1,), "v": (1,), "u": (1,), "x": (1,), "gx": (1,), "pv": (1,), "y_model": (1,),
              "w_y": (nf,), "w_u": (nf,), "xq_y": (n,), "xq_u": (n,), "m": (nm,), "phi": (npar,),
              "T": (npar, npar), "C": (npar,), "gphi": (npar,), "dtheta": (npar,), "theta": (npar,)}
    amax = {}
    for name, shp in shapes.items():
        src = sig["u"] if name == "u" else sig[name]
        if name in ("y", "v", "x", "gx", "pv", "y_model", "u"):
            amax[name] = np.array([float(np.max(np.abs(np.nan_to_num(np.ravel(src))), initial=0.0))])
        else:
            amax[name] = _absmax(src, shp)
    # theta: also cover theta0, theta_prev and the g_p bound value
    th = np.maximum(amax["theta"], _absmax(sig["theta_prev"], (npar,)))
    th = np.maximum(th, np.abs(np.asarray(im.theta0)))
    th[-1] = max(th[-1], abs(im.gp_min_abs))
    if spec.neuron == "saturation" and math.isfinite(spec.maxval):
        th = np.minimum(np.maximum(th, 0.0), spec.maxval) if np.all(th > 0) else th
    amax["theta"] = th
    # u covers the finite actuator limits
    lims = [abs(v) for v in (spec.u_min, spec.u_max) if math.isfinite(v)]
    amax["u"] = np.array([max([float(amax["u"][0])] + lims)])
    # the regressor is the concatenation of w_y, w_u and y: one format per element, shared
    frac = {k: _frac_of(v, w, margin) for k, v in amax.items()}
    frac["phi"] = np.concatenate([frac["w_y"][nf - n:], frac["w_u"][nf - n:], frac["y"]])
    lam = float(spec.lam)
    ts = float(spec.ts_s)
    trmax = float(np.max(np.einsum("kii->k", -np.asarray(sig["T"])), initial=0.0)) if len(sig["T"]) else 0.0
    if integrator == "implicit":
        # A-stable for any lam |T| h: the sub-step count is the channel's (accuracy, not stability)
        substeps = int(substeps) if substeps is not None else int(spec.substeps if spec.integrator == "implicit" else 1)
    if stab_target is None:
        stab_target = 0.1 if integrator == "euler" else 1.0
    if substeps is None:
        substeps = max(1, int(math.ceil(lam * ts * margin * trmax / stab_target)))
    substeps = int(substeps)
    if not 1 <= substeps <= MAX_EXPLICIT_SUBSTEPS or (integrator == "implicit" and substeps > 64):
        raise ValueError(f"{integrator} integration needs {substeps} sub-steps per tick on this channel (lambda |T| Ts "
                         f"is large: a stiff channel); use the implicit integrator, which is stable with one")
    h = ts / substeps
    if integrator == "implicit":
        imp = implicit_signals(sig, lam * h)
        for name, shp in (("M", (npar, npar)), ("E", (npar, npar)), ("L", (npar, npar)), ("D", (npar,)),
                          ("b", (npar,)), ("z", (npar,)), ("yd", (npar,))):
            amax[name] = _absmax(imp[name], shp)
            frac[name] = _frac_of(amax[name], w, margin)
        # M's diagonal is >= 1 and D >= 1 only in exact arithmetic: keep one integer bit of headroom anyway
    c = {}
    c["Ay"] = _const(np.column_stack([im.f_phi, im.f_gy_prev, im.f_gy_now]), w)
    c["Au"] = _const(np.column_stack([im.f_phi, im.f_gu]), w)
    c["Aqy"] = _const(np.column_stack([im.q_phi, im.q_gy_prev, im.q_gy_now]), w)
    c["Aqu"] = _const(np.column_stack([im.q_phi, im.q_gu]), w)
    c["Am"] = _const(np.column_stack([im.m_phi, im.m_g]), w)
    c["qc"] = _const(np.asarray(im.q).reshape(1, n + 1), w)
    c["hl"] = _const([lam * h], w)
    for name, val in (("decay", im.tc_decay), ("gain", im.tc_gain), ("ngain", -im.tc_gain), ("pstar0", im.pstar0),
                      ("c1", lam * h), ("c2", lam * h / 2), ("c3", lam * h / 3), ("c6", lam * h / 6)):
        c[name] = _const([val], w)
    c["one"] = (np.array([1], np.int64), np.array([0], np.int64))

    def raw_in(value, f):
        hi = (1 << (w - 1)) - 1
        if not math.isfinite(value):
            return hi if value > 0 else -hi - 1
        return int(min(max(round(value * 2.0 ** int(f)), -hi - 1), hi))
    fu = int(frac["u"][0])
    c["u_lim"] = (np.array([raw_in(spec.u_min, fu), raw_in(spec.u_max, fu)], np.int64), np.array([fu, fu], np.int64))
    fg = int(frac["theta"][-1])
    c["gp_min"] = (np.array([raw_in(im.gp_min_abs, fg)], np.int64), np.array([fg], np.int64))
    c["maxval"] = (np.array([raw_in(spec.maxval, int(f)) for f in frac["theta"]], np.int64), frac["theta"].copy())
    c["theta0"] = (np.array([raw_in(float(v), int(f)) for v, f in zip(im.theta0, frac["theta"])], np.int64),
                   frac["theta"].copy())
    return TargetImage(target=target, kind="fixed", channel=im, word_bits=w, frac=frac, consts=c,
                       integrator=integrator, substeps=substeps, margin=float(margin),
                       ranges={k: v.tolist() for k, v in amax.items()})
