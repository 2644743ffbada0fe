"""Target ``analog``: the thesis's Figure 5-1 circuit (ch. V.B) as op-amps and AD534 multipliers.

A straight translation of the block diagram, as the thesis did ("replacing the integrators, summers, and
gain blocks with the corresponding operational amplifier circuits"): every block output is a voltage
limited to the op-amp rails (+-10 V from +-12 V supplies, ``v_rail``):

* four-quadrant multiplier (AD534): ``out = (1 + gain_err) X Y / 10 V + offset_v``, inputs and output railed;
  each is followed by a x10 gain stage (railed) so that a product keeps the scale of its inputs;
* summer / gain block (e.g. the weight-filter gain alpha, the Hopfield gain lambda): railed output;
* integrator: ``dV/dt = input - leak_per_s V``, output clamped at the rails.

Signal scaling: a loop signal of value s is the voltage ``k s``; products of two loop signals carry
``k**2``, theta is 1 V per unit (it is a ratio). ``k = 1`` is the unscaled circuit; :func:`loop_scale` picks
``k`` from :func:`fixedpoint.analog_scales` of a reference run so that every node fits the rails with the
given margin (the thesis's remedy: scale the signals down). Since T and C carry ``k**2``, the network's
eigenvalues, hence its convergence rate, drop by ``k**2`` (the thesis's cost of scaling).

The circuit is continuous: :func:`first_order_derivatives` / :func:`network_derivatives` give the state
derivative in volts; the studies integrate circuit and plant together (RK4 at ``h`` <= 1 ms).
The N-th order DAC channel circuit (the AUV channels) is not built: :func:`init` raises ``ValueError``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fixedpoint import analog_scales

__all__ = ["AnalogOptions", "rail", "multiply", "network_derivatives", "first_order_derivatives",
           "loop_scale", "FO_NODES", "first_order_nodes", "init", "design_channel"]

FAULT_INPUT = 1
FAULT_OUTPUT = 2
TARGET = "analog"


@dataclass(frozen=True)
class AnalogOptions:
    """Circuit non-idealities (defaults: ideal parts, AD534 law and rails only).

    Attributes
    ----------
    v_rail : float
        Op-amp output limit (V): +-10 V from +-12 V supplies.
    mult_gain_err : float
        Relative gain error of each multiplier (AD534J: up to 1 %).
    mult_offset_v : float
        Output offset of each multiplier (V).
    leak_per_s : float
        Integrator leakage 1/(R_leak C) (1/s).
    """

    v_rail: float = 10.0
    mult_gain_err: float = 0.0
    mult_offset_v: float = 0.0
    leak_per_s: float = 0.0


def rail(v: float, v_rail: float) -> float:
    """Op-amp output: ``v`` limited to +-v_rail."""
    return v_rail if v > v_rail else (-v_rail if v < -v_rail else v)


def multiply(x: float, y: float, o: AnalogOptions) -> float:
    """AD534 product X Y / 10 V with gain error and offset, then the x10 stage; all outputs railed."""
    r = o.v_rail
    p = rail((1.0 + o.mult_gain_err) * rail(x, r) * rail(y, r) / 10.0 + o.mult_offset_v, r)
    return rail(10.0 * p, r)


def network_derivatives(vth, t_v, c_v, lam: float, o: AnalogOptions, out) -> None:
    """Hopfield network circuit: dV_i/dt = lam (sum_j T_ij V_j + C_i) - leak V_i (eq. 3-2).

    ``t_v`` (n, n) and ``c_v`` (n,) are voltages; each T_ij V_j is a multiplier; the lambda summer is railed.
    """
    n = len(vth)
    r = o.v_rail
    for i in range(n):
        s = float(c_v[i])
        for j in range(n):
            s += multiply(float(t_v[i, j]), float(vth[j]), o)
        out[i] = rail(lam * rail(s, r), r) - o.leak_per_s * float(vth[i])


#: circuit nodes of Figure 5-1 and the power of the loop scale k each carries
FO_NODES = {"y": 1, "v": 1, "yq": 1, "uq": 1, "phi1": 1, "phi2": 1, "T11": 2, "T12": 2, "T22": 2, "c1": 2,
            "c2": 2, "nT11": 2, "nT12": 2, "nT22": 2, "nc1": 2, "nc2": 2, "h1": 2, "h2": 2, "u": 1}


def first_order_nodes(image, xv, y_v: float, v_v: float, k: float, o: AnalogOptions, nodes) -> float:
    """Evaluate every node voltage of Figure 5-1 into ``nodes`` (dict or None); returns the control voltage.

    ``xv``: integrator voltages [yq, uq, T11, T12, T22, c1, c2, theta1, theta2]; y_v, v_v: input voltages.
    """
    r = o.v_rail
    q0, al, lam, ps = image.q_pole, image.alpha_rad_s, image.lam, image.pstar_pole
    yq, uq, t11, t12, t22 = float(xv[0]), float(xv[1]), float(xv[2]), float(xv[3]), float(xv[4])
    c1, c2, th1, th2 = float(xv[5]), float(xv[6]), float(xv[7]), float(xv[8])
    # control u = theta1 (v - p* y) + theta2 y (eq. 5-4); theta at 1 V/unit, the products at the loop scale
    e_v = rail(v_v - ps * y_v, r)
    u_v = rail(multiply(th1, e_v, o) + multiply(th2, y_v, o), r)
    lo, hi = image.u_min * k, image.u_max * k
    u_v = min(max(u_v, lo), hi)
    phi1 = rail(y_v - q0 * yq, r)
    phi2 = yq
    # weight filters alpha/(s+alpha) (eq. 3-11): gain block alpha on (-phi phi' - T), railed; k**2 scale
    m11 = multiply(phi1, phi1, o)
    m12 = multiply(phi1, phi2, o)
    m22 = multiply(phi2, phi2, o)
    mc1 = multiply(uq, phi1, o)
    mc2 = multiply(uq, phi2, o)
    nt11 = rail(al * rail(-m11 - t11, r), r)
    nt12 = rail(al * rail(-m12 - t12, r), r)
    nt22 = rail(al * rail(-m22 - t22, r), r)
    nc1 = rail(al * rail(mc1 - c1, r), r)
    nc2 = rail(al * rail(mc2 - c2, r), r)
    # Hopfield network (eq. 3-2): T, C at k**2 volts per unit, theta at 1 V per unit
    h1 = rail(lam * rail(multiply(t11, th1, o) + multiply(t12, th2, o) + c1, r), r)
    h2 = rail(lam * rail(multiply(t12, th1, o) + multiply(t22, th2, o) + c2, r), r)
    if nodes is not None:
        for name, val in (("y", y_v), ("v", v_v), ("yq", yq), ("uq", uq), ("phi1", phi1), ("phi2", phi2),
                          ("T11", t11), ("T12", t12), ("T22", t22), ("c1", c1), ("c2", c2), ("nT11", nt11),
                          ("nT12", nt12), ("nT22", nt22), ("nc1", nc1), ("nc2", nc2), ("h1", h1), ("h2", h2),
                          ("u", u_v)):
            nodes[name] = val
    return u_v, (rail(-q0 * yq + y_v, r), rail(-q0 * uq + u_v, r), nt11, nt12, nt22, nc1, nc2, h1, h2)


def first_order_derivatives(image, xv, y_v: float, v_v: float, k: float, o: AnalogOptions, out) -> float:
    """d(integrator voltages)/dt of Figure 5-1 into ``out``; returns the control voltage u_v."""
    u_v, d = first_order_nodes(image, xv, y_v, v_v, k, o, None)
    leak = o.leak_per_s
    for i in range(9):
        out[i] = d[i] - leak * float(xv[i])
    return u_v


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


def design_channel(channel_image, ranges, margin=2.0, options=None):
    """Analog DAC-channel images (N-th order channel circuits) are not built yet."""
    raise ValueError("the analog target is built for the ch. V first-order controller and the Hopfield network "
                     "studies; the N-th order DAC channel circuit (AUV channels) is not implemented")


def init(image):
    """See :func:`design_channel`: not available for DAC channel images."""
    design_channel(image, None)


def reset(state) -> None:
    """Not available (see :func:`init`)."""
    raise ValueError("analog DAC channel not implemented")


def step(state, y, v, adapt=True):
    """Not available (see :func:`init`)."""
    raise ValueError("analog DAC channel not implemented")
