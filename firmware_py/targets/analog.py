"""Target ``analog``: the thesis's Figure 5-1 circuit (ch. V.B) as op-amps and AD534 multipliers.

A straight translation of the block diagram, as the thesis did ("replacing the integrators, summers, and
gain blocks with the corresponding operational amplifier circuits"): every block output is a voltage
limited to the op-amp rails (+-10 V from +-12 V supplies, ``v_rail``):

* four-quadrant multiplier (AD534): ``out = (1 + gain_err) X Y / 10 V + offset_v``, inputs and output railed;
  each is followed by a x10 gain stage (railed) so that a product keeps the scale of its inputs;
* summer / gain block (e.g. the weight-filter gain alpha, the Hopfield gain lambda): railed output;
* integrator: ``dV/dt = input - leak_per_s V``, output clamped at the rails.

Signal scaling: a loop signal of value s is the voltage ``k s``; products of two loop signals carry
``k**2``, theta is 1 V per unit (it is a ratio). ``k = 1`` is the unscaled circuit;
:func:`firmware_py.design.analog_design.loop_scale` picks ``k`` from :func:`fixedpoint.analog_scales` of a
reference run so that every node fits the rails with the given margin (the thesis's remedy: scale the signals
down). Since T and C carry ``k**2``, the network's
eigenvalues, hence its convergence rate, drop by ``k**2`` (the thesis's cost of scaling).

The circuit is continuous: :func:`first_order_derivatives` / :func:`network_derivatives` give the state
derivative in volts; the studies integrate circuit and plant together (RK4 at ``h`` <= 5 ms).

**N-th order DAC channel** (the AUV channels; :func:`init`, :func:`reset`, :func:`step` with the interface of
every target, on an image from :func:`firmware_py.design.analog_design.design_channel`): the channel of
:mod:`firmware_py.dac.channel` as a continuous circuit. State-variable filters 1/(p* q) and 1/q and the reference
model are op-amp integrator chains (advanced exactly over each sub-step, leakage folded into their matrices), the
weight filters alpha/(s+alpha) are summers into integrators of gain alpha fed by AD534 products phi_i phi_j and x
phi_i, the network is integrators of gain lambda fed by summers of the products T_ij theta_j and C_i, and the
control law is a summer of the products theta_i z_i. The circuit runs between samples in ``substeps`` sub-steps of
the sample time (default 10 ms): y enters linear between samples (the image's ``y_hold='foh'``; 'zoh': held), the
applied actuator value (``state.u``, which the caller may overwrite) is held (ZOH), the reference model sees v
held, and the control is sampled at the tick and held by a ZOH to the actuator. The network sub-step is
piecewise-linear backward Euler (multipliers inside their rails linear, railed ones constant; a railed summer
limits the slew), so the stiff network of a large lambda |T| is integrated stably; the circuit's realizable lambda
is bounded by the op-amp bandwidth: ``lam * max tr(-T)`` well under the 1 MHz gain-bandwidth
(``network_bw_rad_s``, ``lam_max_realizable`` in the image). Each node n has its own scale (V per unit) from range
analysis with the circuit gains re-derived, so ideal scaled parts compute the f64 equations; rails (``v_rail`` /
scale, in units) and multiplier offsets (``10 offset / (s_a s_b)`` units) are where scaling shows. Every railed
element is counted in ``overflow`` (names of :data:`firmware_py.targets.float_channel.SIGNALS`: ``gphi`` the phi
phi' multipliers, ``gx`` x phi, ``dtheta`` the network multipliers and summers, ``u_raw`` the control multipliers
and summer).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fixedpoint import OverflowCounters

from ..dac.channel import (FAULT_INPUT, FAULT_OUTPUT, end_tick, freeze_refuses, reject_input, reset_outputs,
                           saturate_output)

__all__ = ["AnalogOptions", "rail", "multiply", "network_derivatives", "first_order_derivatives", "FO_NODES",
           "first_order_nodes", "init", "reset", "step", "FAULT_INPUT", "FAULT_OUTPUT"]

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
        out[i] = lam * rail(s, r) - o.leak_per_s * float(vth[i])      # gain lam = 1/(R C) of the integrator


#: circuit nodes of Figure 5-1 and the power of the loop scale k each carries: loop signals (k), the T and C
#: multipliers, filters and their input summers (k**2), the network multipliers T_ij theta_j and summers (k**2),
#: theta (k**0: 1 V per unit whatever the scale)
FO_NODES = {"y": 1, "v": 1, "e": 1, "u": 1, "yq": 1, "uq": 1, "phi1": 1, "phi2": 1,
            "mT11": 2, "mT12": 2, "mT22": 2, "mC1": 2, "mC2": 2, "T11": 2, "T12": 2, "T22": 2, "c1": 2, "c2": 2,
            "sT11": 2, "sT12": 2, "sT22": 2, "sC1": 2, "sC2": 2, "p11": 2, "p12": 2, "p21": 2, "p22": 2,
            "s1": 2, "s2": 2, "theta1": 0, "theta2": 0}


def first_order_nodes(image, xv, y_v: float, v_v: float, k: float, o: AnalogOptions, nodes):
    """Node voltages of Figure 5-1 (into ``nodes``, a dict, or None) and the integrator inputs.

    ``xv``: integrator voltages [yq, uq, T11, T12, T22, c1, c2, theta1, theta2]; y_v, v_v: input voltages.
    Each integrator is a summer (railed output) into an integrator whose gain 1/(R C) is q0, alpha or lambda
    (as the SPICE INTEG, TFILTER and UFILTER subcircuits of Appendix C): the gain is not a separate railed node.
    Returns (u_v, (9 derivatives in V/s)).
    """
    r = o.v_rail
    q0, al, lam, ps = image.q_pole, image.alpha_rad_s, image.lam, image.pstar_pole
    yq, uq, t11, t12, t22 = float(xv[0]), float(xv[1]), float(xv[2]), float(xv[3]), float(xv[4])
    c1, c2, th1, th2 = float(xv[5]), float(xv[6]), float(xv[7]), float(xv[8])
    # control u = theta1 (v - p* y) + theta2 y (eq. 5-4); theta at 1 V/unit, the products at the loop scale
    e_v = rail(v_v - ps * y_v, r)
    u_v = rail(multiply(th1, e_v, o) + multiply(th2, y_v, o), r)
    u_v = min(max(u_v, image.u_min * k), image.u_max * k)
    phi1 = rail(y_v - q0 * yq, r)             # s y / q
    phi2 = yq                                 # y / q
    # weight filters alpha/(s+alpha) (eq. 3-11): multipliers, summer (railed), integrator of gain alpha
    m11 = multiply(phi1, phi1, o)
    m12 = multiply(phi1, phi2, o)
    m22 = multiply(phi2, phi2, o)
    mc1 = multiply(uq, phi1, o)
    mc2 = multiply(uq, phi2, o)
    s11, s12, s22 = rail(-m11 - t11, r), rail(-m12 - t12, r), rail(-m22 - t22, r)
    sc1, sc2 = rail(mc1 - c1, r), rail(mc2 - c2, r)
    # Hopfield network (eq. 3-2): T, C at k**2 volts per unit, theta at 1 V per unit; integrator gain lambda
    p11, p12 = multiply(t11, th1, o), multiply(t12, th2, o)
    p21, p22 = multiply(t12, th1, o), multiply(t22, th2, o)
    h1 = rail(p11 + p12 + c1, r)
    h2 = rail(p21 + p22 + c2, r)
    if nodes is not None:
        for name, val in (("y", y_v), ("v", v_v), ("e", e_v), ("u", u_v), ("yq", yq), ("uq", uq), ("phi1", phi1),
                          ("phi2", phi2), ("mT11", m11), ("mT12", m12), ("mT22", m22), ("mC1", mc1), ("mC2", mc2),
                          ("T11", t11), ("T12", t12), ("T22", t22), ("c1", c1), ("c2", c2), ("sT11", s11),
                          ("sT12", s12), ("sT22", s22), ("sC1", sc1), ("sC2", sc2), ("p11", p11), ("p12", p12),
                          ("p21", p21), ("p22", p22), ("s1", h1), ("s2", h2), ("theta1", th1), ("theta2", th2)):
            nodes[name] = val
    return u_v, (rail(-q0 * yq + y_v, r), rail(-q0 * uq + u_v, r), al * s11, al * s12, al * s22, al * sc1,
                 al * sc2, lam * h1, lam * h2)


def first_order_derivatives(image, xv, y_v: float, v_v: float, k: float, o: AnalogOptions, out) -> float:
    """d(integrator voltages)/dt of Figure 5-1 into ``out`` (leakage included); returns the control voltage u_v."""
    u_v, d = first_order_nodes(image, xv, y_v, v_v, k, o, None)
    leak = o.leak_per_s
    for i in range(9):
        out[i] = d[i] - leak * float(xv[i])
    return u_v


# ------------------------------------------------------------------------------------ N-th order DAC channel
class AnalogChannelState:
    """Preallocated state of the channel circuit (values in units; rails as per-node limits in units)."""

    def __init__(self, timg):
        if getattr(timg, "kind", None) != "analog":
            raise TypeError("an analog channel needs a TargetImage built by build_target_image(..., 'analog', ranges)")
        from .float_channel import SIGNALS
        self.image = timg
        self.target = "analog"
        im = timg.channel
        spec = im.spec
        a = timg.analog
        n, nf, npar = im.n_order, im.n_filter, im.n_params
        nm = im.m_phi.shape[0]
        self.n, self.nf, self.npar, self.nm = n, nf, npar, nm
        self.overflow = OverflowCounters(SIGNALS)
        self._ci = {k: i for i, k in enumerate(SIGNALS)}
        self.cnt = self.overflow.counts
        lim = a["limit"]
        self.lim = {k: np.array(v, float) for k, v in lim.items()}
        self.lim_y, self.lim_v, self.lim_u = float(lim["y"]), float(lim["v"]), float(lim["u"])
        self.lim_x, self.lim_pv, self.lim_ur = float(lim["x"]), float(lim["pv"]), float(lim["u_raw"])
        self.lim_ym = float(lim["y_model"])
        self.l_wy, self.l_wu, self.l_qy, self.l_qu, self.l_m = (self.lim[k] for k in ("w_y", "w_u", "xq_y", "xq_u", "m"))
        self.l_T, self.l_C, self.l_th, self.l_P, self.l_Px = (self.lim[k] for k in ("T", "C", "theta", "P", "Px"))
        self.l_PT, self.l_dth, self.l_Pu = self.lim["PT"], self.lim["dtheta"], self.lim["Pu"]
        self.off_P, self.off_Px = np.array(a["off_P"], float), np.array(a["off_Px"], float)
        self.off_PT, self.off_Pu = np.array(a["off_PT"], float), np.array(a["off_Pu"], float)
        self.g1 = 1.0 + float(a["mult_gain_err"])
        self.Fy, self.Fu, self.Qy, self.Qu, self.Mz = (np.array(a[k], float) for k in ("Fy", "Fu", "Qy", "Qu", "Mz"))
        self.zy, self.zu = np.zeros(nf + 2), np.zeros(nf + 1)     # [w_y, y_a, y_b], [w_u, u]
        self.zqy, self.zqu = np.zeros(n + 2), np.zeros(n + 1)
        self.zm = np.zeros(nm + 1)
        self.w_y, self.w_u = self.zy[:nf], self.zu[:nf]
        self.xq_y, self.xq_u, self.m = self.zqy[:n], self.zqu[:n], self.zm[:nm]
        self.tf, self.tq, self.tm = np.zeros(nf), np.zeros(n), np.zeros(nm)
        self.q_coef = np.array(im.q, float)
        self.wu_tail = self.zu[nf - n - 1:nf]
        self.phi = np.zeros(npar)
        self.t_mat = np.zeros((npar, npar))
        self.c_vec = np.zeros(npar)
        self.theta = np.zeros(npar)
        self.theta_prev = np.zeros(npar)
        self.z = np.zeros(npar)
        self.mat = np.zeros((npar, npar + 1))                   # [M | rhs] of the implicit network sub-step
        self.lin = np.zeros((npar, npar))
        self.wf_gain = float(a["wf_gain"])
        self.decay = float(a["leak_decay"])
        self.leaky = float(a["leak_per_s"]) > 0.0
        self.lamh = float(spec.lam) * float(a["h_s"])
        self.substeps = int(timg.substeps)
        self.pstar0 = float(im.pstar0)
        self.foh = spec.y_hold == "foh"
        self.theta0 = np.array(im.theta0, float)
        self.saturating = spec.neuron == "saturation" and math.isfinite(spec.maxval)
        self.maxval = float(spec.maxval)
        self.gp_bound_on = bool(im.gp_bound_on)
        self.gp_min = float(im.gp_min_abs)
        self.gp_sign = 1.0 if im.gp_sign > 0 else -1.0
        self.sat_freeze = bool(spec.sat_freeze)
        self.u_min, self.u_max = float(spec.u_min), float(spec.u_max)
        self.i_T, self.i_C, self.i_th = self._ci["T"], self._ci["C"], self._ci["theta"]
        self.i_P, self.i_Px, self.i_dth = self._ci["gphi"], self._ci["gx"], self._ci["dtheta"]
        reset(self)


def init(image):
    """Allocate the channel circuit of an analog TargetImage (``build_target_image(img, 'analog', ranges)``)."""
    return AnalogChannelState(image)


def reset(state) -> None:
    """Integrators to zero (theta to theta0); counters cleared."""
    st = state
    for arr in (st.zy, st.zu, st.zqy, st.zqu, st.zm, st.phi, st.t_mat, st.c_vec):
        arr[...] = 0.0
    st.theta[...] = st.theta0
    st.overflow.reset()
    st.y_prev = 0.0
    st.v_prev = 0.0
    reset_outputs(st)


def _clamp(st, arr, lim, idx) -> None:
    """Rail every element of ``arr`` at +-lim (units), counting each railed element under counter ``idx``."""
    for i in range(arr.shape[0]):
        v, l_i = float(arr[i]), float(lim[i])
        if v > l_i:
            arr[i] = l_i
            st.cnt[idx] += 1
        elif v < -l_i:
            arr[i] = -l_i
            st.cnt[idx] += 1


def _r(st, v: float, lim: float, idx: int) -> float:
    if v > lim:
        st.cnt[idx] += 1
        return lim
    if v < -lim:
        st.cnt[idx] += 1
        return -lim
    return v


def _advance(st, a, z, x, tmp, lim, idx) -> None:
    """x <- rail(A z): one sub-step of an integrator chain whose augmented vector z holds x and its inputs."""
    np.matmul(a, z, out=tmp)
    x[...] = tmp
    _clamp(st, x, lim, idx)


def _filters(st, y_a: float, y_b: float, u: float, v: float) -> None:
    """One sub-step of the state-variable filters (exact for y linear over it, u and v held), railed."""
    ci = st._ci
    st.zy[st.nf] = y_a
    st.zy[st.nf + 1] = y_b
    _advance(st, st.Fy, st.zy, st.w_y, st.tf, st.l_wy, ci["w_y"])
    st.zu[st.nf] = u
    _advance(st, st.Fu, st.zu, st.w_u, st.tf, st.l_wu, ci["w_u"])
    st.zqy[st.n] = y_a
    st.zqy[st.n + 1] = y_b
    _advance(st, st.Qy, st.zqy, st.xq_y, st.tq, st.l_qy, ci["xq_y"])
    st.zqu[st.n] = u
    _advance(st, st.Qu, st.zqu, st.xq_u, st.tq, st.l_qu, ci["xq_u"])
    st.zm[st.nm] = v
    _advance(st, st.Mz, st.zm, st.m, st.tm, st.l_m, ci["m"])


def _weight_filter(st, y_b: float) -> None:
    """phi, x and one sub-step of T, C through alpha/(s+alpha) (eq. 3-11): multipliers, railed summers."""
    n, nf, npar = st.n, st.nf, st.npar
    phi = st.phi
    phi[:n] = st.w_y[nf - n:]
    phi[n:2 * n] = st.w_u[nf - n:]
    phi[2 * n] = y_b
    x = _r(st, float(np.dot(st.q_coef, st.wu_tail)), st.lim_x, st._ci["x"])
    st.x = x
    g1, wg = st.g1, st.wf_gain
    for i in range(npar):
        pi = float(phi[i])
        for j in range(npar):
            p = _r(st, g1 * pi * float(phi[j]) + float(st.off_P[i, j]), float(st.l_P[i, j]), st.i_P)
            lt = float(st.l_T[i, j])
            t = float(st.t_mat[i, j])
            t += wg * _r(st, -p - t, lt, st.i_T)
            st.t_mat[i, j] = _r(st, t * st.decay, lt, st.i_T)
        pc = _r(st, g1 * x * pi + float(st.off_Px[i]), float(st.l_Px[i]), st.i_Px)
        lc = float(st.l_C[i])
        c = float(st.c_vec[i])
        c += wg * _r(st, pc - c, lc, st.i_C)
        st.c_vec[i] = _r(st, c * st.decay, lc, st.i_C)


def _network(st) -> None:
    """One sub-step of the network integrators dtheta/dt = lam rail(sum_j rail(T_ij theta_j) + C_i) (eq. 3-2).

    Piecewise-linear backward Euler: multipliers inside their rails at the start of the sub-step are linear
    terms of (I - lam h T) theta+ = theta + lam h (C + railed terms), solved by Gaussian elimination with
    partial pivoting (A-stable at any lam h |T|); a railed summer limits the slew to lam h (its rail).
    Then the clamps: neuron bound (saturation neuron), the integrator rails, the g_p bound.
    """
    npar, g1, lh = st.npar, st.g1, st.lamh
    mt, th = st.mat, st.theta
    for i in range(npar):
        ssum = float(st.c_vec[i])
        rhs = float(st.c_vec[i])
        for j in range(npar):
            tij = g1 * float(st.t_mat[i, j])
            p = tij * float(th[j]) + float(st.off_PT[i, j])
            lp = float(st.l_PT[i, j])
            if -lp < p < lp:
                mt[i, j] = -lh * tij
                rhs += float(st.off_PT[i, j])
                ssum += p
            else:
                st.cnt[st.i_dth] += 1
                mt[i, j] = 0.0
                pr = lp if p > 0 else -lp
                rhs += pr
                ssum += pr
        mt[i, i] += 1.0
        mt[i, npar] = float(th[i]) + lh * rhs
        if not (-float(st.l_dth[i]) < ssum < float(st.l_dth[i])):
            st.cnt[st.i_dth] += 1
    # Gaussian elimination with partial pivoting on [M | rhs]
    for k in range(npar):
        piv, best = k, abs(float(mt[k, k]))
        for i in range(k + 1, npar):
            a = abs(float(mt[i, k]))
            if a > best:
                piv, best = i, a
        if piv != k:
            for j in range(k, npar + 1):
                tmp = float(mt[k, j])
                mt[k, j] = mt[piv, j]
                mt[piv, j] = tmp
        d = float(mt[k, k])
        if d == 0.0:
            d = 1e-300
        for i in range(k + 1, npar):
            f = float(mt[i, k]) / d
            if f != 0.0:
                for j in range(k, npar + 1):
                    mt[i, j] -= f * float(mt[k, j])
    for i in range(npar - 1, -1, -1):
        acc = float(mt[i, npar])
        for j in range(i + 1, npar):
            acc -= float(mt[i, j]) * float(mt[j, npar])
        mt[i, npar] = acc / float(mt[i, i]) if mt[i, i] != 0.0 else float(th[i])
    for i in range(npar):
        new = float(mt[i, npar])
        dmax = lh * float(st.l_dth[i])
        old = float(th[i])
        if new - old > dmax:
            new = old + dmax
        elif new - old < -dmax:
            new = old - dmax
        if st.saturating:
            new = min(max(new, -st.maxval), st.maxval)
        th[i] = _r(st, new * st.decay, float(st.l_th[i]), st.i_th)


def _control(st, v: float, th) -> float:
    """u_raw = sum_i rail(th_i z_i), z = [xq_y, xq_u, p*(0) v]: multipliers into a railed summer."""
    n, npar, g1 = st.n, st.npar, st.g1
    z = st.z
    z[:n] = st.xq_y
    z[n:2 * n] = st.xq_u
    z[2 * n] = _r(st, st.pstar0 * v, st.lim_pv, st._ci["pv"])
    acc = 0.0
    iu = st._ci["u_raw"]
    for i in range(npar):
        acc += _r(st, g1 * float(th[i]) * float(z[i]) + float(st.off_Pu[i]), float(st.l_Pu[i]), iu)
    return _r(st, acc, st.lim_ur, iu)


def step(state, y, v, adapt=True):
    """Run the circuit from the last sample to this one; returns the control sampled here (ZOH to the actuator).

    Between samples the circuit sees y linear from y_{k-1} to y_k (``y_hold='foh'``, else held at y_{k-1}),
    the applied actuator value ``state.u`` held (ZOH) and the reference v_{k-1} held in the reference model;
    at the sample the control law takes v_k. ``adapt=False`` holds the network integrators.
    """
    st = state
    if reject_input(st, y, v):
        return st.u
    ci = st._ci
    y = _r(st, y, st.lim_y, ci["y"])
    v = _r(st, v, st.lim_v, ci["v"])
    u_prev = _r(st, st.u, st.lim_u, ci["u"])
    y0 = y if st.first else st.y_prev
    v0 = v if st.first else st.v_prev
    ns = st.substeps
    frozen = adapt and st.sat_freeze and st.sat != 0
    if frozen:
        st.theta_prev[...] = st.theta
    gp_hit = False
    for s in range(ns):
        if st.foh:
            y_a = y0 + (y - y0) * s / ns
            y_b = y0 + (y - y0) * (s + 1) / ns
        else:
            y_a = y_b = y0
        _filters(st, y_a, y_b, u_prev, v0)
        _weight_filter(st, y_b)
        if adapt:
            _network(st)
            if st.gp_bound_on:
                g = float(st.theta[st.npar - 1])
                if st.gp_sign * g < st.gp_min:
                    st.theta[st.npar - 1] = st.gp_sign * st.gp_min
                    gp_hit = True
    if gp_hit:
        st.gp_bound_hits += 1
    if adapt:
        if frozen:
            u_new = _control(st, v, st.theta)
            u_old = _control(st, v, st.theta_prev)
            if freeze_refuses(st, st.sat, u_new, u_old):
                st.theta[...] = st.theta_prev
        else:
            st.adapt_ticks += 1
    u_raw = _control(st, v, st.theta)
    u = saturate_output(st, u_raw, u_prev)
    st.y_model = _r(st, st.pstar0 * float(st.m[st.nm - 1]), st.lim_ym, ci["y_model"])
    return end_tick(st, y, v, u_raw, u_prev, u)
