"""Design time of the ``analog`` target: node scales, sub-step filter matrices and rail limits of the circuit.

The circuit and its per-tick step are :mod:`firmware_py.targets.analog`; this module runs once, before the
flight, on a float64 reference run: :func:`design_channel` turns a channel image and the ``record`` log into the
analog :class:`~firmware_py.design.image.TargetImage` (every node n gets a scale s_n in V per unit from its range,
the gains re-derived so that ideal parts compute the f64 equations), :func:`channel_node_ranges` gives those
ranges, and :func:`loop_scale` picks the single loop scale k of the first-order circuit of Figure 5-1.
"""
from __future__ import annotations

import math

import numpy as np

from fixedpoint import analog_scales

from ..targets.analog import FO_NODES, AnalogOptions
from .image import TargetImage
from .realization import controllable_canonical, discretize

__all__ = ["design_channel", "channel_node_ranges", "loop_scale", "GBW_RAD_S"]


def loop_scale(node_series: dict, v_rail: float = 10.0, margin: float = 2.0) -> float:
    """Loop scale k from a reference run's node values (in units): the largest k with every node's
    ``k**deg * margin * max|node|`` within the rails (:func:`fixedpoint.analog_scales` per node)."""
    sc = analog_scales({n: np.asarray(v) for n, v in node_series.items()}, v_rail=v_rail, margin=margin)
    k = 1.0
    for name, s in sc.items():
        deg = FO_NODES.get(name, 1)
        if deg > 0:
            k = min(k, s.volts_per_unit ** (1.0 / deg))
    return k




#: op-amp gain-bandwidth product assumed for the realizability figure of the network (1 MHz)
GBW_RAD_S = 2.0 * math.pi * 1e6


def _absmax(a, shape):
    a = np.asarray(a, np.float64)
    if a.size == 0:
        return np.zeros(shape)
    a = np.where(np.isfinite(a), np.abs(a), 0.0)
    return a.reshape((-1,) + shape).max(axis=0) if a.ndim > len(shape) else a.reshape(shape)


def channel_node_ranges(channel_image, sig: dict) -> dict:
    """Abs-max (in units) of every node of the channel circuit from a ``record`` log (design time).

    Besides the logged signals: the multiplier outputs phi_i phi_j (``P``), x phi_i (``Px``), T_ij theta_j
    (``PT``), theta_i z_i of the control law (``Pu``, z = [xq_y, xq_u, p*(0) v]), the network summers
    T theta + C (``dtheta``) and p*(0) v (``pv``).
    """
    im = channel_image
    n, nf, npar = im.n_order, im.n_filter, im.n_params
    nm = im.m_phi.shape[0]
    phi = np.asarray(sig["phi"], float).reshape(-1, npar)
    th = np.asarray(sig["theta_prev"], float).reshape(-1, npar)
    t = np.asarray(sig["T"], float).reshape(-1, npar, npar)
    c = np.asarray(sig["C"], float).reshape(-1, npar)
    x = np.asarray(sig["x"], float).reshape(-1)
    v = np.asarray(sig["v"], float).reshape(-1)
    pv = float(im.pstar0) * v
    z = np.column_stack([np.asarray(sig["xq_y"], float).reshape(-1, n), np.asarray(sig["xq_u"], float).reshape(-1, n), pv])
    th_all = np.vstack([th, np.asarray(sig["theta"], float).reshape(-1, npar), np.asarray(im.theta0)[None, :]])
    th_max = np.max(np.abs(th_all), axis=0)
    th_max[-1] = max(th_max[-1], abs(im.gp_min_abs))
    u_all = np.concatenate([np.ravel(sig["u_raw"]), np.ravel(sig["u_prev"])])
    lims = [abs(float(q)) for q in (im.spec.u_min, im.spec.u_max) if math.isfinite(q)]
    return {
        "y": _absmax(sig["y"], ()), "v": _absmax(sig["v"], ()), "u": max([float(_absmax(u_all, ()))] + lims),
        "w_y": _absmax(sig["w_y"], (nf,)), "w_u": _absmax(sig["w_u"], (nf,)), "xq_y": _absmax(sig["xq_y"], (n,)),
        "xq_u": _absmax(sig["xq_u"], (n,)), "m": _absmax(sig["m"], (nm,)), "x": _absmax(x, ()),
        "T": _absmax(t, (npar, npar)), "C": _absmax(c, (npar,)), "theta": th_max,
        "P": _absmax(phi[:, :, None] * phi[:, None, :], (npar, npar)), "Px": _absmax(x[:, None] * phi, (npar,)),
        "PT": _absmax(t * th[:, None, :], (npar, npar)), "dtheta": _absmax(np.einsum("kij,kj->ki", t, th) + c, (npar,)),
        "pv": _absmax(pv, ()), "Pu": _absmax(th * z, (npar,)), "u_raw": _absmax(sig["u_raw"], ()),
        "y_model": _absmax(sig["y_model"], ()),
    }


def design_channel(channel_image, ranges, margin=2.0, options=None):
    """Analog image of an N-th order DAC channel: sub-step filter matrices, node scales and rail limits.

    Parameters
    ----------
    channel_image : ChannelImage
    ranges : dict or None
        ``record`` log of a float64 reference run; None: unscaled (1 V per unit at every node).
    margin : float
        Range headroom: a node of abs-max r is scaled to ``v_rail / (margin r)`` V per unit.
    options : dict, optional
        ``v_rail``, ``mult_gain_err``, ``mult_offset_v``, ``leak_per_s`` (see :class:`AnalogOptions`),
        ``substeps`` (per sample; default Ts / 10 ms), ``scaled`` (default: ranges given).

    Notes
    -----
    Every node n has a scale s_n (V per unit) and the circuit's gains (resistor ratios) are set so that the
    node equations are those of the f64 channel in units, whatever the scales; the scales therefore change
    only where the rails (``v_rail / s_n`` units) and the multiplier offsets (``10 offset / (s_a s_b)`` units
    at a product of nodes a and b) bite. The network integrators have gain lambda = 1/(R C).
    """
    opts = dict(options or {})
    o = AnalogOptions(**{k: float(opts.pop(k)) for k in ("v_rail", "mult_gain_err", "mult_offset_v", "leak_per_s")
                         if k in opts})
    im = channel_image
    spec = im.spec
    ts = float(spec.ts_s)
    substeps = int(opts.pop("substeps", 0) or max(1, int(math.ceil(ts / 0.01 - 1e-9))))
    scaled = bool(opts.pop("scaled", ranges is not None))
    if opts:
        raise ValueError(f"unknown analog options: {', '.join(sorted(opts))}")
    if spec.estimator != "hopfield":
        raise ValueError(f"the analog target is the Hopfield network circuit, not {spec.estimator!r}")
    if spec.neuron not in ("linear", "saturation"):
        raise ValueError(f"the analog channel circuit has linear or clamped (saturation) neurons, not {spec.neuron!r}")
    if not 1 <= substeps <= 100_000:
        raise ValueError(f"analog sub-steps must be 1..100000, got {substeps}")
    if scaled and ranges is None:
        raise ValueError("a scaled analog channel needs ranges from a float64 reference run (record target)")
    n, nf, npar = im.n_order, im.n_filter, im.n_params
    nm = im.m_phi.shape[0]
    h = ts / substeps
    leak = o.leak_per_s

    def disc(den, hold):
        a_m, b_v = controllable_canonical(den)
        return discretize(a_m - leak * np.eye(a_m.shape[0]), b_v, h, hold)
    fy, fu = disc(np.polymul(im.pstar, im.q), spec.y_hold), disc(np.polymul(im.pstar, im.q), "zoh")
    qy, qu = disc(im.q, spec.y_hold), disc(im.q, "zoh")
    mz = disc(im.pstar, "zoh")
    amax = channel_node_ranges(im, ranges) if ranges is not None else None
    shapes = {"y": (), "v": (), "u": (), "w_y": (nf,), "w_u": (nf,), "xq_y": (n,), "xq_u": (n,), "m": (nm,), "x": (),
              "T": (npar, npar), "C": (npar,), "theta": (npar,), "P": (npar, npar), "Px": (npar,), "PT": (npar, npar),
              "dtheta": (npar,), "pv": (), "Pu": (npar,), "u_raw": (), "y_model": ()}
    vpu = {}
    for name, shp in shapes.items():
        if scaled:
            r = np.asarray(amax[name], float).reshape(shp) * float(margin)
            vpu[name] = np.where(r > 0, o.v_rail / np.where(r > 0, r, 1.0), 1.0)
        else:
            vpu[name] = np.ones(shp)
    s_phi = np.concatenate([vpu["w_y"][nf - n:], vpu["w_u"][nf - n:], [float(vpu["y"])]])
    s_z = np.concatenate([vpu["xq_y"], vpu["xq_u"], [float(vpu["pv"])]])
    off = 10.0 * o.mult_offset_v
    trmax = 0.0
    if ranges is not None and len(np.asarray(ranges["T"])):
        trmax = float(np.max(np.einsum("kii->k", -np.asarray(ranges["T"], float)), initial=0.0))
    net_bw = float(spec.lam) * trmax
    a = {
        "v_rail": o.v_rail, "mult_gain_err": o.mult_gain_err, "mult_offset_v": o.mult_offset_v, "leak_per_s": leak,
        "scaled": scaled, "h_s": h,
        "volts_per_unit": {k: np.asarray(v, float) for k, v in vpu.items()},
        "limit": {k: o.v_rail / np.asarray(v, float) for k, v in vpu.items()},
        "off_P": off / (s_phi[:, None] * s_phi[None, :]), "off_Px": off / (float(vpu["x"]) * s_phi),
        "off_PT": off / (vpu["T"] * vpu["theta"][None, :]), "off_Pu": off / (vpu["theta"] * s_z),
        "Fy": np.column_stack([fy.phi, fy.g_prev, fy.g_now]), "Fu": np.column_stack([fu.phi, fu.g_prev]),
        "Qy": np.column_stack([qy.phi, qy.g_prev, qy.g_now]), "Qu": np.column_stack([qu.phi, qu.g_prev]),
        "Mz": np.column_stack([mz.phi, mz.g_prev]), "wf_gain": 1.0 - math.exp(-float(spec.alpha_rad_s) * h),
        "leak_decay": math.exp(-leak * h),
        "network_bw_rad_s": net_bw, "gbw_rad_s": GBW_RAD_S, "lam_realizable": bool(net_bw < 0.1 * GBW_RAD_S),
        "lam_max_realizable": (0.1 * GBW_RAD_S / trmax) if trmax > 0 else math.inf,
    }
    return TargetImage(target="analog", kind="analog", channel=im, integrator="analog-implicit", substeps=substeps,
                       margin=float(margin), ranges={k: np.asarray(v, float).tolist() for k, v in (amax or {}).items()},
                       analog=a)
