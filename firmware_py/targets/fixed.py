"""Fixed-point channel targets ``fxW`` (``fx32``, ``fx16``, any W in 8..32): the DAC channel in integers.

Same per-tick algorithm as :mod:`firmware_py.dac.channel` (read its docstring), in int64 raw arrays of W-bit
words, one Q format per signal *element* (fraction lengths from range analysis of a float64 reference run,
:func:`firmware_py.design.target_image.build_target_image`). Arithmetic: :mod:`fixedpoint.kernels` (exact products,
nearest rounding, saturation at every result, never a wrap-around; each saturated element counted in
``state.overflow`` under its signal's name). Inputs y, v and the applied actuator value are quantized by
:class:`fixedpoint.Quantizer` plans (nearest, saturate) as an ADC would.

Filters: the filter state and its inputs are one augmented vector, e.g. ``[w_y, y_prev, y]``, so each
filter update is a single MAC ``[Phi | g_prev | g_now] @ z``. The Hopfield network (linear or saturation
neuron) integrates ``dtheta/dt = lam (T theta + C)`` over Ts in ``substeps`` fixed sub-steps, no matrix
exponential: by default (image integrator ``implicit``, the vehicle's) backward Euler, (I - lam h T) theta+ =
theta + lam h C solved by an integer LDL' factorization once per tick (:func:`_implicit`; A-stable, with
divisions by the pivots rounded to nearest), or the explicit ``euler``/``rk4`` (MAC ``[T | C] @ [theta; 1]``,
no division). The g_p bound and the actuator limits are integer comparisons on raw values. ``theta``,
``u_raw``, ``y_model`` and ``track_err`` are float views for telemetry. Step allocates nothing.
"""
from __future__ import annotations

import math

import numpy as np

from fixedpoint import OverflowCounters, QFormat, Quantizer
from fixedpoint.kernels import GUARD_FRAC, MatVec, Terms

from ..fx_words import FX_NAN, fx_rescale, fx_sat
from ..dac.channel import FAULT_INPUT, FAULT_OUTPUT, freeze_refuses, reject_input, reset_outputs

from .float_channel import SIGNALS

__all__ = ["FixedChannelState", "init", "reset", "step", "step_q", "set_u_q", "float_views", "implicit_int64_worst", "FAULT_INPUT", "FAULT_OUTPUT"]

TARGET = "fx"


class FixedChannelState:
    """Preallocated integer state of one channel for one :class:`~firmware_py.design.target_image.TargetImage`."""

    def __init__(self, timg):
        if getattr(timg, "kind", None) != "fixed":
            raise TypeError("a fixed-point channel needs a TargetImage built by build_target_image(..., 'fxW', ranges)")
        self.image = timg
        self.target = timg.target
        im = timg.channel
        spec = im.spec
        w = timg.word_bits
        self.w = w
        n, nf, npar = im.n_order, im.n_filter, im.n_params
        nm = im.m_phi.shape[0]
        self.n, self.nf, self.npar, self.nm = n, nf, npar, nm
        F, C = timg.frac, timg.consts
        self.overflow = OverflowCounters(SIGNALS)
        sl = self.overflow.slot
        self._c = {k: sl(k) for k in SIGNALS}
        self._ci = {k: i for i, k in enumerate(SIGNALS)}
        i64 = lambda shape: np.zeros(shape, np.int64)  # noqa: E731 - local allocator (init only)
        cr = lambda name: np.array(C[name][0], np.int64)  # noqa: E731
        cf = lambda name: np.array(C[name][1], np.int64)  # noqa: E731
        fy, fu, fv = F["y"], F["u"], F["v"]
        # input quantizers (ADC / actuator read-back)
        self.q_y = Quantizer(QFormat(True, w, int(fy[0])), "nearest", "saturate", (1,))
        self.q_v = Quantizer(QFormat(True, w, int(fv[0])), "nearest", "saturate", (1,))
        self.q_u = Quantizer(QFormat(True, w, int(fu[0])), "nearest", "saturate", (1,))
        self.fin = np.zeros(1)
        self.yq, self.vq, self.uq = i64(1), i64(1), i64(1)
        self.y_prev, self.v_prev = i64(1), i64(1)
        # augmented filter vectors and their MACs
        self.zy, self.zu = i64(nf + 2), i64(nf + 1)
        self.zqy, self.zqu = i64(n + 2), i64(n + 1)
        self.zm = i64(nm + 1)
        self.Ay, self.Au, self.Aqy, self.Aqu, self.Am = cr("Ay"), cr("Au"), cr("Aqy"), cr("Aqu"), cr("Am")
        self.mv_y = MatVec(cf("Ay"), np.concatenate([F["w_y"], fy, fy]), F["w_y"], w, w, w)
        self.mv_u = MatVec(cf("Au"), np.concatenate([F["w_u"], fu]), F["w_u"], w, w, w)
        self.mv_qy = MatVec(cf("Aqy"), np.concatenate([F["xq_y"], fy, fy]), F["xq_y"], w, w, w)
        self.mv_qu = MatVec(cf("Aqu"), np.concatenate([F["xq_u"], fu]), F["xq_u"], w, w, w)
        self.mv_m = MatVec(cf("Am"), np.concatenate([F["m"], fv]), F["m"], w, w, w)
        self.w_y, self.w_u = self.zy[:nf], self.zu[:nf]
        self.xq_y, self.xq_u, self.m = self.zqy[:n], self.zqu[:n], self.zm[:nm]
        # regressor, target, weight filter
        self.phi = i64(npar)
        self.f_phi = timg.frac["phi"]
        self.qc = cr("qc")
        self.xr = i64(1)
        self.mv_x = MatVec(cf("qc"), F["w_u"][nf - n - 1:], F["x"], w, w, w)
        self.wu_tail = self.zu[nf - n - 1:nf]
        self.decay, self.gain, self.ngain = cr("decay"), cr("gain"), cr("ngain")
        self.gphi, self.gx = i64(npar), i64(1)
        self.k_gphi = Terms(F["gphi"], [(cf("ngain"), self.f_phi, w, w)], w, (npar,))
        self.k_gx = Terms(F["gx"], [(cf("gain"), F["x"], w, w)], w, (1,))
        self.t_mat, self.c_vec = i64((npar, npar)), i64(npar)
        self.k_T = Terms(F["T"], [(cf("decay"), F["T"], w, w), (F["gphi"][:, None], self.f_phi[None, :], w, w)], w,
                         (npar, npar))
        self.k_C = Terms(F["C"], [(cf("decay"), F["C"], w, w), (F["gx"], self.f_phi, w, w)], w, (npar,))
        self.gphi_col, self.phi_row = self.gphi[:, None], self.phi[None, :]
        self.ops_T = (self.decay, self.t_mat, self.gphi_col, self.phi_row)
        self.ops_C = (self.decay, self.c_vec, self.gx, self.phi)
        self.ops_gphi = (self.ngain, self.phi)
        self.ops_gx = (self.gain, self.xr)
        self.tc_aug = i64((npar, npar + 1))             # [T_used | C_used]
        self.tc_hold = int(spec.tc_hold_ticks)
        # Hopfield network
        fth = F["theta"]
        self.f_theta = fth
        self.th_aug = i64(npar + 1)                     # [theta; 1]
        self.th_aug[npar] = 1
        self.theta_raw = self.th_aug[:npar]
        self.st_aug = i64(npar + 1)                     # RK4 stage [y_s; 1]
        self.st_aug[npar] = 1
        self.stage = self.st_aug[:npar]
        f_taug = np.column_stack([F["T"], F["C"]])
        f_thaug = np.concatenate([fth, [0]])
        self.mv_dth = MatVec(f_taug, f_thaug, F["dtheta"], w, w, w)
        self.k = i64((4, npar))
        self.one = cr("one")
        self.c1, self.c2, self.c3, self.c6 = cr("c1"), cr("c2"), cr("c3"), cr("c6")
        fd = F["dtheta"]
        self.k_euler = Terms(fth, [(fth, 0, w, 2), (cf("c1"), fd, w, w)], w, (npar,))
        self.k_half = Terms(fth, [(fth, 0, w, 2), (cf("c2"), fd, w, w)], w, (npar,))
        self.k_full = Terms(fth, [(fth, 0, w, 2), (cf("c1"), fd, w, w)], w, (npar,))
        self.k_rk4 = Terms(fth, [(fth, 0, w, 2), (cf("c6"), fd, w, w), (cf("c3"), fd, w, w), (cf("c3"), fd, w, w),
                                 (cf("c6"), fd, w, w)], w, (npar,))
        k = self.k
        self.ops_euler = (self.theta_raw, self.one, self.c1, k[0])
        self.ops_s1 = (self.theta_raw, self.one, self.c2, k[0])
        self.ops_s2 = (self.theta_raw, self.one, self.c2, k[1])
        self.ops_s3 = (self.theta_raw, self.one, self.c1, k[2])
        self.ops_rk4 = (self.theta_raw, self.one, self.c6, k[0], self.c3, k[1], self.c3, k[2], self.c6, k[3])
        self.rk4 = timg.integrator == "rk4"
        # 'implicit': backward Euler with an integer LDL' solve (int64 intermediates, clamped and counted: _implicit)
        self.implicit = timg.integrator == "implicit"
        if self.implicit:
            self.fM = [[int(v) for v in row] for row in F["M"]]
            self.fE = [[int(v) for v in row] for row in F["E"]]
            self.fL = [[int(v) for v in row] for row in F["L"]]
            self.fD = [int(v) for v in F["D"]]
            self.fb = [int(v) for v in F["b"]]
            self.fz = [int(v) for v in F["z"]]
            self.fyd = [int(v) for v in F["yd"]]
            self.fth = [int(v) for v in fth]
            self.fT = [[int(v) for v in row] for row in F["T"]]
            self.fC = [int(v) for v in F["C"]]
            hl_raw, hl_frac = C["hl"]
            self.hl_raw, self.hl_frac = int(hl_raw[0]), int(hl_frac[0])
            self.lo_w, self.hi_w = -(1 << (w - 1)), (1 << (w - 1)) - 1
            self.Mi = [[0] * npar for _ in range(npar)]
            self.Ei = [[0] * npar for _ in range(npar)]
            self.Li = [[0] * npar for _ in range(npar)]
            self.Di = [0] * npar
            self.xi = [0] * npar
            # design-time bound of the int64 intermediates: below 2**63 the solve's int64 clamps cannot act
            self.k_solve = tuple(self._ci[k] for k in ("M", "D", "E", "L", "b", "z", "yd", "theta"))
            self.int64_worst, self.int64_worst_at = implicit_int64_worst(self)
            self.int64_proved = self.int64_worst <= I64_HI
        self.substeps = int(timg.substeps)
        self.saturating = spec.neuron == "saturation" and math.isfinite(spec.maxval)
        self.maxval = cr("maxval")
        self.nmaxval = -self.maxval
        self.theta0_raw = cr("theta0")
        self.gp_bound_on = bool(im.gp_bound_on)
        self.gp_min = int(C["gp_min"][0][0])
        self.gp_sign = 1 if im.gp_sign > 0 else -1
        self.sat_freeze = bool(spec.sat_freeze)
        self.theta_prev = i64(npar)
        # control law u_raw = theta' [xq_y, xq_u, p*(0) v]
        self.zc = i64(npar)
        self.pstar0 = cr("pstar0")
        self.k_pv = Terms(F["pv"], [(cf("pstar0"), fv, w, w)], w, (1,))
        self.ops_pv = (self.pstar0, self.vq)
        self.mv_ctl = MatVec(fth.reshape(1, npar), np.concatenate([F["xq_y"], F["xq_u"], F["pv"]]),
                             fu, w, w, w)
        self.theta_row = self.theta_raw.reshape(1, npar)
        self.ur = i64(1)
        self.u_lo, self.u_hi = int(C["u_lim"][0][0]), int(C["u_lim"][0][1])
        self.k_ym = Terms(F["y_model"], [(cf("pstar0"), F["m"][nm - 1:], w, w)], w, (1,))
        self.m_last = self.zm[nm - 1:nm]
        self.ops_ym = (self.pstar0, self.m_last)
        self.ymr = i64(1)
        # float views for telemetry
        self.theta = np.zeros(npar)
        self.theta_scale = np.ldexp(1.0, -fth)
        self.u_scale = math.ldexp(1.0, -int(fu[0]))
        self.x_scale = math.ldexp(1.0, -int(F["x"][0]))
        self.ym_scale = math.ldexp(1.0, -int(F["y_model"][0]))
        self.u_min, self.u_max = float(spec.u_min), float(spec.u_max)
        # the word interface (step_q, the integer fx32 shell): fractions of y, v, u (the quantizers' formats), of
        # y_model (also track_err's) and of theta; the words of the last step's u, u_raw, y_model, track_err
        self.f_y, self.f_v, self.f_u = int(fy[0]), int(fv[0]), int(fu[0])
        self.f_ym = int(F["y_model"][0])
        self.theta_frac = tuple(int(v) for v in fth)
        self.theta_q = self.theta_raw
        self.q_lo, self.q_hi = -(1 << (w - 1)), (1 << (w - 1)) - 1     # the input quantizers' saturation
        reset(self)


def init(timg) -> FixedChannelState:
    """Allocate every buffer and kernel of a fixed-point channel once (firmware ``init``)."""
    return FixedChannelState(timg)


def reset(state: FixedChannelState) -> None:
    """Filters, T and C to zero; theta to theta0 (quantized); counters cleared."""
    for a in (state.zy, state.zu, state.zqy, state.zqu, state.zm, state.phi, state.t_mat, state.c_vec,
              state.tc_aug, state.xr, state.y_prev, state.v_prev, state.ur, state.ymr):
        a[...] = 0
    state.theta_raw[...] = state.theta0_raw
    np.multiply(state.theta_raw, state.theta_scale, out=state.theta)
    state.overflow.reset()
    state.ovf64 = 0
    reset_outputs(state)
    # the word interface's outputs: u as reset_outputs set it (0 or u_min), quantized (init time, not a step)
    state.u_q = _nearest_word(state.u, state.f_u, state.q_lo, state.q_hi)
    state.u_raw_q = state.u_q
    state.y_model_q = 0
    state.track_err_q = 0
    state.ovf_total_q = 0


def _nearest_word(x: float, f: int, lo: int, hi: int) -> int:
    """x 2^f to nearest (ties toward +inf), clamped to [lo, hi] (init only: the reset value of u)."""
    r = math.floor(math.ldexp(x, f) + 0.5)
    return hi if r > hi else (lo if r < lo else r)


def _rescale_in(st, q: int, f_from: int, f_to: int, counter) -> int:
    """The word interface's quantizer: word ``q`` (fraction f_from) into the channel's input format f_to,
    rounded to nearest (ties toward +inf) or shifted left, saturated at the channel's word and counted as the
    Quantizer does (exact Python ints: channel_fx32.c's rescale_in)."""
    d = f_to - f_from
    v = q << d if d >= 0 else (q >> -d) + ((q >> (-d - 1)) & 1)
    if v > st.q_hi:
        counter[0] += 1                  # (a 1-element view of the signal's overflow counter)
        return st.q_hi
    if v < st.q_lo:
        counter[0] += 1
        return st.q_lo
    return v


def _quantize(q, value: float, buf, out, counter) -> None:
    buf[0] = value
    q(buf, out, counter)


def _control(st) -> int:
    """u_raw = theta' [xq_y, xq_u, p*(0) v]: MAC into the u format (nearest, saturates at the word)."""
    st.mv_ctl(st.theta_row, st.zc, st.ur, st._c["u_raw"])
    return int(st.ur[0])


_GUARD = GUARD_FRAC   # accumulator fraction bits below the output LSB (implicit solve), as the kernels


def _filter_y(mv, a, z, w, counter, k: int, y_prev: int, y: int) -> None:
    """w <- A [w; y_prev; y]: a filter of y (linear over the tick) as one MAC on its augmented vector z."""
    z[k] = y_prev
    z[k + 1] = y
    mv(a, z, w, counter)


#: the implicit solve's accumulators are int64 (what a 32-bit MCU's SMULL/SMLAL and a 64-bit add give)
I64_LO, I64_HI = -(1 << 63), (1 << 63) - 1


def _c64(st, v: int, k: int) -> int:
    """Clamp an exact intermediate ``v`` to int64; a clamp counts under signal index ``k`` and in ``ovf64``."""
    if v > I64_HI:
        st.overflow.counts[k] += 1
        st.ovf64 += 1
        return I64_HI
    if v < I64_LO:
        st.overflow.counts[k] += 1
        st.ovf64 += 1
        return I64_LO
    return v


def _r64(st, a: int, s: int, k: int) -> int:
    """a * 2**-s in int64: nearest rounding (ties toward +inf) for s > 0 (never leaves int64 for an int64
    ``a``); an exact left shift for s <= 0, saturated at the int64 rails (counted under signal index ``k``)."""
    if s > 0:
        return (a + (1 << (s - 1))) >> s
    return _c64(st, a << -s, k)


def _sat(st, v: int, name: str) -> int:
    if v > st.hi_w:
        st.overflow.counts[st._ci[name]] += 1
        return st.hi_w
    if v < st.lo_w:
        st.overflow.counts[st._ci[name]] += 1
        return st.lo_w
    return v


def _div(st, num: int, d: int, k: int) -> int:
    """round(num / d) for d > 0 (nearest, ties toward +inf) as floor((2 num + d) / (2 d)), the numerator
    formed in int64 with saturation (counted under signal index ``k``); floor division of int64 values."""
    return _c64(st, _c64(st, num + num, k) + d, k) // (d + d)


def implicit_int64_worst(st) -> tuple[int, str]:
    """Worst-case magnitude of every int64 intermediate of :func:`_implicit` for this plan (design time).

    Every operand of the solve is a W-bit word (T, C, M, E, L, D, b, z, yd, theta saturate at the word) or a
    constant (hl), and every shift is fixed by the formats, so the largest exact value each left shift, sum and
    division numerator could reach is a function of the plan alone: operands at the word rails
    ``2**(W-1)``, every term of a sum with the same sign.

    Parameters
    ----------
    st : FixedChannelState
        A channel with the implicit integrator.

    Returns
    -------
    tuple of (int, str)
        The largest bound (an exact Python int) and the operation it belongs to. Below ``2**63`` the int64
        clamps of :func:`_implicit` can never act (proved for this image); at or above, they may, and each
        one is counted (``ovf64`` and the quantity's overflow counter), never a wrap.
    """
    n, g = st.npar, _GUARD
    wb = 1 << (st.w - 1)
    hl = abs(st.hl_raw)
    fM, fE, fL, fD, fT, fC = st.fM, st.fE, st.fL, st.fD, st.fT, st.fC
    fth, fb, fz, fyd, fhl = st.fth, st.fb, st.fz, st.fyd, st.hl_frac
    worst = [0, ""]

    def r(a: int, s: int, what: str) -> int:
        v = ((a >> s) + 1) if s > 0 else a << -s
        if v > worst[0]:
            worst[:] = [v, what]
        return v

    def tot(v: int, what: str) -> int:
        if v > worst[0]:
            worst[:] = [v, what]
        return v

    for i in range(n):
        for j in range(i + 1):
            a = r(hl * wb, fhl + fT[i][j] - fM[i][j] - g, "M")
            if i == j:
                a = tot(a + r(1, -(fM[i][j] + g), "M"), "M")
    for j in range(n):
        tot(r(wb, fM[j][j] - fD[j] - g, "D")
            + sum(r(wb * wb, fL[j][k] + fE[j][k] - fD[j] - g, "D") for k in range(j)), "D")
        for i in range(j + 1, n):
            tot(r(wb, fM[i][j] - fE[i][j] - g, "E")
                + sum(r(wb * wb, fL[i][k] + fE[j][k] - fE[i][j] - g, "E") for k in range(j)), "E")
            tot(2 * r(wb, fE[i][j] - fD[j] - fL[i][j], "L") + wb, "L")
    for i in range(n):
        tot(r(wb, fth[i] - fb[i] - g, "b") + r(hl * wb, fhl + fC[i] - fb[i] - g, "b"), "b")
        tot(r(wb, fb[i] - fz[i] - g, "z") + sum(r(wb * wb, fL[i][k] + fz[k] - fz[i] - g, "z") for k in range(i)), "z")
        tot(2 * r(wb, fz[i] - fD[i] - fyd[i], "yd") + wb, "yd")
        tot(r(wb, fyd[i] - fth[i] - g, "theta")
            + sum(r(wb * wb, fL[k][i] + fth[k] - fth[i] - g, "theta") for k in range(i + 1, n)), "theta")
    return worst[0], worst[1]


def _implicit(st) -> None:
    """Backward-Euler sub-steps (I - hl T) theta+ = theta + hl C, hl = lam h, by an integer LDL' solve.

    Formats: every quantity has its per-element fraction from range analysis (M = I - hl T, E = L D below
    the diagonal, unit-lower L, pivots D, right side b, forward result z, scaled yd = z / D, theta); words
    of W bits. Each sum is formed in an int64 accumulator with ``_GUARD`` fraction bits below the output LSB
    (the W x W-bit products are exact in int64; each is rounded to the accumulator, nearest ties-up, or
    shifted left), then rounded once (nearest, ties toward +inf) and saturated at the word, every
    saturation counted under the quantity's name. Divisions (one per pivot for L, one per element for yd)
    round to nearest: floor((2 a 2^s + d) / (2 d)), d > 0. A pivot that quantizes to <= 0 (impossible in
    exact arithmetic, where D >= 1) is replaced by 1 LSB and counted under 'D'.
    int64 bounds: every left shift, every accumulation and the ``2 num + d`` of a division is the exact
    value clamped to int64 (:func:`_c64`), the clamp counted under the quantity's name and in
    ``state.ovf64`` (never a wrap); channel_fx32.c does the same operations in int64_t, bit for bit.
    """
    n = st.npar
    ta = st.tc_aug
    kM, kD, kE, kL, kb, kz, kyd, kth = st.k_solve
    fM, fE, fL, fD, fT, fC = st.fM, st.fE, st.fL, st.fD, st.fT, st.fC
    hl, fhl = st.hl_raw, st.hl_frac
    M, E, L, D = st.Mi, st.Ei, st.Li, st.Di
    # M = I - hl T (per element; exact product hl * T at frac fhl + fT)
    for i in range(n):
        for j in range(i + 1):
            fo = fM[i][j]
            prod = -hl * int(ta[i, j])
            acc = _r64(st, prod, fhl + fT[i][j] - fo - _GUARD, kM)
            if i == j:
                acc = _c64(st, acc + _r64(st, 1, -(fo + _GUARD), kM), kM)
            M[i][j] = _sat(st, _r64(st, acc, _GUARD, kM), "M")
    # LDL': D_j = M_jj - sum_k L_jk E_jk ; E_ij = M_ij - sum_k L_ik E_jk ; L_ij = E_ij / D_j
    for j in range(n):
        fo = fD[j]
        acc = _r64(st, M[j][j], fM[j][j] - fo - _GUARD, kD)
        for k in range(j):
            acc = _c64(st, acc - _r64(st, L[j][k] * E[j][k], fL[j][k] + fE[j][k] - fo - _GUARD, kD), kD)
        dj = _sat(st, _r64(st, acc, _GUARD, kD), "D")
        if dj <= 0:
            st.overflow.counts[kD] += 1
            dj = 1
        D[j] = dj
        for i in range(j + 1, n):
            fo = fE[i][j]
            acc = _r64(st, M[i][j], fM[i][j] - fo - _GUARD, kE)
            for k in range(j):
                acc = _c64(st, acc - _r64(st, L[i][k] * E[j][k], fL[i][k] + fE[j][k] - fo - _GUARD, kE), kE)
            eij = _sat(st, _r64(st, acc, _GUARD, kE), "E")
            E[i][j] = eij
            # L_ij = E_ij / D_j: value frac fE - fD, wanted fL -> numerator shifted by s = fL - fE + fD
            num = _r64(st, eij, fE[i][j] - fD[j] - fL[i][j], kL)
            L[i][j] = _sat(st, _div(st, num, dj, kL), "L")
    th = st.theta_raw
    fth, fb, fz, fyd = st.fth, st.fb, st.fz, st.fyd
    x = st.xi
    for _ in range(st.substeps):
        # b = theta + hl C ; forward L z = b (z stored in x)
        for i in range(n):
            fo = fz[i]
            bi = _c64(st, _r64(st, int(th[i]), fth[i] - fb[i] - _GUARD, kb)
                      + _r64(st, hl * int(ta[i, n]), fhl + fC[i] - fb[i] - _GUARD, kb), kb)
            bi = _sat(st, _r64(st, bi, _GUARD, kb), "b")
            acc = _r64(st, bi, fb[i] - fo - _GUARD, kz)
            for k in range(i):
                acc = _c64(st, acc - _r64(st, L[i][k] * x[k], fL[i][k] + fz[k] - fo - _GUARD, kz), kz)
            x[i] = _sat(st, _r64(st, acc, _GUARD, kz), "z")
        # yd = z / D
        for i in range(n):
            num = _r64(st, x[i], fz[i] - fD[i] - fyd[i], kyd)
            x[i] = _sat(st, _div(st, num, D[i], kyd), "yd")
        # backward L' theta = yd
        for i in range(n - 1, -1, -1):
            fo = fth[i]
            acc = _r64(st, x[i], fyd[i] - fo - _GUARD, kth)
            for k in range(i + 1, n):
                acc = _c64(st, acc - _r64(st, L[k][i] * x[k], fL[k][i] + fth[k] - fo - _GUARD, kth), kth)
            x[i] = _sat(st, _r64(st, acc, _GUARD, kth), "theta")
        for i in range(n):
            th[i] = x[i]
        if st.saturating:
            np.clip(th, st.nmaxval, st.maxval, out=th)


def _hopfield(st) -> None:
    """Network over Ts: ``substeps`` Euler or RK4 sub-steps of lam (T theta + C), theta in its per-element
    formats (nearest rounding, saturated at the word; saturation neuron: clipped to +-maxval raw), or the
    implicit LDL' sub-steps of :func:`_implicit`."""
    c = st._c
    k = st.k
    if st.implicit:
        _implicit(st)
        return
    for _ in range(st.substeps):
        st.mv_dth(st.tc_aug, st.th_aug, k[0], c["dtheta"])
        if not st.rk4:
            st.k_euler(st.ops_euler, st.theta_raw, c["theta"])
        else:
            st.k_half(st.ops_s1, st.stage, c["theta"])
            st.mv_dth(st.tc_aug, st.st_aug, k[1], c["dtheta"])
            st.k_half(st.ops_s2, st.stage, c["theta"])
            st.mv_dth(st.tc_aug, st.st_aug, k[2], c["dtheta"])
            st.k_full(st.ops_s3, st.stage, c["theta"])
            st.mv_dth(st.tc_aug, st.st_aug, k[3], c["dtheta"])
            st.k_rk4(st.ops_rk4, st.theta_raw, c["theta"])
        if st.saturating:
            np.clip(st.theta_raw, st.nmaxval, st.maxval, out=st.theta_raw)


def step(state: FixedChannelState, y: float, v: float, adapt: bool = True) -> float:
    """One fixed step in integer arithmetic; returns the saturated control u_k (float, actuator units).

    Parameters
    ----------
    state : FixedChannelState
    y, v : float
        Measured output and reference (quantized on entry, saturating; overflows counted as 'y', 'v').
    adapt : bool
        False freezes theta.

    Returns
    -------
    float
        u_k within [u_min, u_max]; the previous output on non-finite input.
    """
    st = state
    if reject_input(st, y, v):
        return st.u
    c = st._c
    _quantize(st.q_y, y, st.fin, st.yq, c["y"])
    _quantize(st.q_v, v, st.fin, st.vq, c["v"])
    _quantize(st.q_u, st.u, st.fin, st.uq, c["u"])     # the applied actuator value (may be set by the caller)
    ur, u_int = _core(st, adapt)
    st.y_model = float(st.ymr[0]) * st.ym_scale
    st.track_err = y - st.y_model
    st.x = float(st.xr[0]) * st.x_scale
    st.u_raw = ur * st.u_scale
    u = u_int * st.u_scale
    if u > st.u_max:
        u = st.u_max
    elif u < st.u_min:
        u = st.u_min
    st.u = u
    np.multiply(st.theta_raw, st.theta_scale, out=st.theta)
    _end(st)
    return u


def step_q(state: FixedChannelState, y: int, f_y: int, v: int, f_v: int, adapt: bool, f_u: int) -> int:
    """One fixed step with word inputs and output (the integer fx32 shell); channel_fx32.c's cfx_step_q.

    Parameters
    ----------
    state : FixedChannelState
    y, v : int
        Measured output and reference as words of fractions ``f_y``, ``f_v`` (FX_NAN: non-finite, rejected:
        FAULT_INPUT, the previous u); rescaled into the channel's input formats (nearest, saturated at the
        channel's word, counted as 'y', 'v').
    adapt : bool
        False freezes theta.
    f_u : int
        Fraction of the returned control word.

    Returns
    -------
    int
        u_k (the channel's integer actuator limits applied) as a word of fraction ``f_u``, saturated. The
        float views (u, theta, y_model, ...) are not updated: the word views are ``u_q``, ``u_raw_q`` (fraction
        ``f_u`` of the channel), ``y_model_q`` and ``track_err_q`` (``f_ym``), ``theta_q`` (``theta_frac``).
    """
    st = state
    if y == FX_NAN or v == FX_NAN:
        st.faults |= FAULT_INPUT
        st.input_rejects += 1
        return fx_rescale(st.u_q, st.f_u, f_u)
    c = st._c
    st.yq[0] = _rescale_in(st, y, f_y, st.f_y, c["y"])
    st.vq[0] = _rescale_in(st, v, f_v, st.f_v, c["v"])
    st.uq[0] = st.u_q                                  # the applied actuator value (set_u_q, or the last u)
    ur, u_int = _core(st, adapt)
    ym = int(st.ymr[0])
    st.y_model_q = ym
    st.track_err_q = fx_sat(fx_rescale(y, f_y, st.f_ym) - ym)     # y - y_model in y_model's format
    st.u_raw_q = ur
    st.u_q = u_int
    st.ovf_total_q = int(st.overflow.counts.sum())     # the overflow total the telemetry reads
    _end(st)
    return fx_rescale(u_int, st.f_u, f_u)


def float_views(state: FixedChannelState) -> None:
    """The float views (u, u_raw, x, y_model, track_err, theta) from the word interface's words (host side:
    the in-process targets read them after an integer shell's step)."""
    st = state
    u = st.u_q * st.u_scale
    st.u = st.u_max if u > st.u_max else (st.u_min if u < st.u_min else u)
    st.u_raw = st.u_raw_q * st.u_scale
    st.x = float(st.xr[0]) * st.x_scale
    st.y_model = st.y_model_q * st.ym_scale
    st.track_err = st.track_err_q * st.ym_scale
    np.multiply(st.theta_raw, st.theta_scale, out=st.theta)


def set_u_q(state: FixedChannelState, u: int, f_u: int) -> None:
    """The applied actuator value as a word of fraction ``f_u`` (the shell's bumpless transfer): u and u_raw of
    the channel's word interface, sat 0; rescaled into the channel's u format (saturated, counted as 'u')."""
    q = _rescale_in(state, u, f_u, state.f_u, state._c["u"])
    state.u_q = q
    state.u_raw_q = q
    state.sat = 0


def _end(st) -> None:
    st.y_prev[0] = st.yq[0]
    st.v_prev[0] = st.vq[0]
    st.first = False
    st.tick += 1


def _core(st, adapt: bool) -> tuple:
    """The integer tick from the quantized yq, vq, uq on: returns (u_raw, u after the integer limits)."""
    c = st._c
    n, nf, npar = st.n, st.nf, st.npar
    if st.first:
        st.y_prev[0] = st.yq[0]
    yr, ypr, upr = st.yq[0], st.y_prev[0], st.uq[0]
    # 1. regressor filters 1/(p* q), eq. 4-2: w <- [Phi | g_prev | g_now] [w; y_prev; y]
    _filter_y(st.mv_y, st.Ay, st.zy, st.w_y, c["w_y"], nf, ypr, yr)
    st.zu[nf] = upr
    st.mv_u(st.Au, st.zu, st.w_u, c["w_u"])
    # 2. regressor and target, eq. 3-12 (raw copies: phi's formats are those of its sources)
    phi = st.phi
    phi[:n] = st.w_y[nf - n:]
    phi[n:2 * n] = st.w_u[nf - n:]
    phi[2 * n] = yr
    st.mv_x(st.qc, st.wu_tail, st.xr, c["x"])
    # 3. weight filter, eq. 3-11: T <- e T + (-(1-e) phi) phi', C <- e C + ((1-e) x) phi
    st.k_gphi(st.ops_gphi, st.gphi, c["gphi"])
    st.k_gx(st.ops_gx, st.gx, c["gx"])
    st.k_T(st.ops_T, st.t_mat, c["T"])
    st.k_C(st.ops_C, st.c_vec, c["C"])
    if st.tick % st.tc_hold == 0:
        st.tc_aug[:, :npar] = st.t_mat
        st.tc_aug[:, npar] = st.c_vec
    # 5a. control-law filters 1/q, eq. 4-3
    _filter_y(st.mv_qy, st.Aqy, st.zqy, st.xq_y, c["xq_y"], n, ypr, yr)
    st.zqu[n] = upr
    st.mv_qu(st.Aqu, st.zqu, st.xq_u, c["xq_u"])
    zc = st.zc
    zc[:n] = st.xq_y
    zc[n:2 * n] = st.xq_u
    st.k_pv(st.ops_pv, zc[2 * n:], c["pv"])
    # 4. estimator
    if adapt:
        sat = st.sat
        frozen = st.sat_freeze and sat != 0
        if frozen:
            st.theta_prev[...] = st.theta_raw
            u_old = _control(st)
        _hopfield(st)
        if st.gp_bound_on:
            g = int(st.theta_raw[npar - 1])
            if st.gp_sign * g < st.gp_min:
                st.theta_raw[npar - 1] = st.gp_sign * st.gp_min
                st.gp_bound_hits += 1
        if frozen:
            if freeze_refuses(st, sat, _control(st), u_old):
                st.theta_raw[...] = st.theta_prev
        else:
            st.adapt_ticks += 1
    # 5b. control law and actuator saturation (integer compare)
    ur = _control(st)
    if ur > st.u_hi:
        u_int, st.sat = st.u_hi, 1
    elif ur < st.u_lo:
        u_int, st.sat = st.u_lo, -1
    else:
        u_int, st.sat = ur, 0
    # 6. reference model p*(0)/p*(s), ZOH in v
    st.zm[st.nm] = st.v_prev[0]
    st.mv_m(st.Am, st.zm, st.m, c["m"])
    st.k_ym(st.ops_ym, st.ymr, c["y_model"])
    return int(ur), int(u_int)
