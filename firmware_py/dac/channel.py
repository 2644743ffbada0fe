"""One direct adaptive control channel (thesis eq. 2-13..2-17, 3-11, 3-12, 4-1..4-3), step code.

Per tick k, with the measured output y_k, the reference v_k and the control u_{k-1} applied since
the last tick:

1. Regressor filters 1/(p* q) (eq. 4-2): states w_y, w_u = [s^(nf-1) (.)_f, ..., (.)_f].
2. Regressor (eq. 3-12): phi = [s^(N-1) y_f .. y_f, s^(N-1) u_f .. u_f, y], x = q(s) u_f,
   so that x = theta' phi holds for the plant whatever the control (eq. 2-15 filtered by 1/(p* q)).
3. Weight filter alpha/(s+alpha) (eq. 3-11): T <- e T - (1-e) phi phi', C <- e C + (1-e) x phi,
   optionally held for ``tc_hold_ticks`` (the thesis's ZOH of T and C). With ``compensated_tc`` (the
   ``f32`` target) T and C are kept as unevaluated sums hi + lo of two words of the dtype (double-word
   arithmetic, error-free transforms): the estimator uses hi, the accumulation keeps ~2x the mantissa.
4. Estimator (Hopfield or RLS) updates theta; the g_p bound keeps |g_p| >= beta |g_p_hat| with the sign
   of g_p_hat (ch. IV.B).
5. Control-law filters 1/q (eq. 4-3) and u_k = h' xq_y + k' xq_u + g_p p*(0) v_k, saturated.
6. Reference model y_m = p*(0)/p*(s) v (ZOH in v) for the tracking error y - y_m.

In float32 (the ``f32`` target, :class:`SingleChannelState`) the whole step is single precision, the
scalar parts too (control law, saturation, reference-model output, the implicit solve of
:mod:`~firmware_py.estimators.hopfield`): numpy float32 scalars and arrays, the operations and their order of
``firmware_py/c/channel_f32.c``, so that the two give the same bits (:func:`_step_single`).

``adapt=False`` keeps theta (filters still run). Non-finite y or v: nothing is updated, the last
(saturated) output is repeated and ``faults`` gets FAULT_INPUT. A non-finite control (never expected)
gives FAULT_OUTPUT and the last output. The step allocates no arrays.
"""
from __future__ import annotations

import math

import numpy as np

from ..estimators import hopfield, rls

__all__ = ["ChannelState", "SingleChannelState", "init", "reset", "step", "FAULT_INPUT", "FAULT_OUTPUT"]

FAULT_INPUT = 1
FAULT_OUTPUT = 2
#: |value| from which a double rounds to a float32 infinity (2^128 - 2^103, exact in double): the single-
#: precision channel rejects such an input, as the C channel does after its caller's float conversion
F32_INF_AT = 2.0 ** 128 - 2.0 ** 103
_F32 = np.float32
_F32_ZERO = np.float32(0.0)


class ChannelState:
    """Preallocated state of one DAC channel for one image, in ``dtype`` arithmetic."""

    #: True for the single-precision channel (:class:`SingleChannelState`), where :func:`step` runs
    #: :func:`_step_single`
    single = False

    def __init__(self, image, dtype=np.float64, compensated_tc=False):
        self.image = image
        self.dtype = dtype
        # limits: Python floats in float64; float32 scalars in single precision (the C float members)
        lim = float if not self.single else _F32
        n, nf, npar = image.n_order, image.n_filter, image.n_params
        self.n, self.nf, self.npar = n, nf, npar
        c = lambda a: np.array(a, dtype=dtype)  # noqa: E731 - local constant copier
        self.f_phi, self.f_gy_prev, self.f_gy_now, self.f_gu = c(image.f_phi), c(image.f_gy_prev), c(image.f_gy_now), c(image.f_gu)
        self.q_phi, self.q_gy_prev, self.q_gy_now, self.q_gu = c(image.q_phi), c(image.q_gy_prev), c(image.q_gy_now), c(image.q_gu)
        self.m_phi, self.m_g = c(image.m_phi), c(image.m_g)
        self.q_coef = c(image.q)
        self.pstar0 = dtype(image.pstar0)
        self.tc_decay = dtype(image.tc_decay)
        self.tc_gain = dtype(image.tc_gain)
        self.tc_hold = int(image.spec.tc_hold_ticks)
        self.u_min = lim(image.spec.u_min)
        self.u_max = lim(image.spec.u_max)
        self.gp_bound_on = bool(image.gp_bound_on)
        self.gp_min_abs = lim(image.gp_min_abs)
        self.gp_sign = lim(image.gp_sign)
        self.sat_freeze = bool(image.spec.sat_freeze)
        self.est_mod = rls if image.spec.estimator == "rls" else hopfield
        self.est = self.est_mod.init(image, dtype)
        self.theta = self.est.theta               # view: the current parameter estimate
        # signals
        self.w_y = np.zeros(nf, dtype=dtype)
        self.w_u = np.zeros(nf, dtype=dtype)
        self.xq_y = np.zeros(n, dtype=dtype)
        self.xq_u = np.zeros(n, dtype=dtype)
        self.m = np.zeros(max(1, n - image.m_zeros), dtype=dtype)
        self.phi = np.zeros(npar, dtype=dtype)
        # T and C packed in one buffer [T row-major, C] so the double-word update runs once over both
        npk = npar * npar + npar
        self.tc_hi = np.zeros(npk, dtype=dtype)
        self.t_mat = self.tc_hi[:npar * npar].reshape(npar, npar)     # views into tc_hi
        self.c_vec = self.tc_hi[npar * npar:]
        self.compensated_tc = bool(compensated_tc)
        self.tc_lo = np.zeros(npk, dtype=dtype)       # low words (stay zero unless compensated)
        self.tc_inc = np.zeros(npk, dtype=dtype)      # this tick's increment [-g phi phi', g x phi]
        self.inc_t = self.tc_inc[:npar * npar].reshape(npar, npar)
        self.inc_c = self.tc_inc[npar * npar:]
        self.ds_tmp = np.zeros((4, npk), dtype=dtype)
        self.decay_hi, self.decay_lo = _split(self.tc_decay)
        self.t_used = np.zeros((npar, npar), dtype=dtype)
        self.c_used = np.zeros(npar, dtype=dtype)
        self.outer = np.zeros((npar, npar), dtype=dtype)
        self.tmp_f = np.zeros(nf, dtype=dtype)
        self.tmp_q = np.zeros(n, dtype=dtype)
        self.tmp_m = np.zeros_like(self.m)
        self.tmp_p = np.zeros(npar, dtype=dtype)
        self.theta_prev = np.zeros(npar, dtype=dtype)
        self.u_est_prev = np.zeros(npar, dtype=dtype)
        reset(self)


def _f32_member(name: str) -> property:
    key = "_" + name

    def get(self):
        return float(self.__dict__[key])

    def put(self, value):
        self.__dict__[key] = _F32(value)

    return property(get, put, doc=f"``{name}``: a float32 value (read as a Python float; a write rounds).")


class SingleChannelState(ChannelState):
    """The channel in single precision only (float32 arrays and scalars), the ``f32`` target and its C twin.

    The per-tick scalars ``u``, ``u_raw``, ``x``, ``y_model``, ``track_err``, ``y_prev``, ``v_prev`` are held as
    float32 (``_u``, ... for the step code); read, they are Python floats of exactly those values (what C's
    float-to-double promotion gives the vehicle shell); written (the shell's bumpless transfer sets ``u``), they
    are rounded to float32 as a store into the C struct's float member is.
    """

    single = True
    u = _f32_member("u")
    u_raw = _f32_member("u_raw")
    x = _f32_member("x")
    y_model = _f32_member("y_model")
    track_err = _f32_member("track_err")
    y_prev = _f32_member("y_prev")
    v_prev = _f32_member("v_prev")


def init(image, dtype=np.float64, compensated_tc: bool = False) -> ChannelState:
    """Allocate every buffer of a channel for ``image`` once (firmware ``init``).

    ``compensated_tc``: accumulate T and C in double-word arithmetic of ``dtype`` (see :func:`_weight_filter_dw`).
    ``dtype`` float32 gives the single-precision channel (:class:`SingleChannelState`).
    """
    cls = SingleChannelState if np.dtype(dtype) == np.float32 else ChannelState
    return cls(image, dtype, compensated_tc)


def reset(state: ChannelState) -> None:
    """Zero the filters and T, C; theta back to theta0; counters cleared."""
    for a in (state.w_y, state.w_u, state.xq_y, state.xq_u, state.m, state.phi, state.tc_hi, state.tc_lo,
              state.t_used, state.c_used):
        a[...] = 0
    state.est_mod.reset(state.est)
    state.y_prev = 0.0
    state.v_prev = 0.0
    reset_outputs(state)


def reset_outputs(state) -> None:
    """The scalar outputs and counters every channel target shares, back to their reset values.

    u starts at 0 when the actuator range holds it (else at u_min); ``sat`` is +1 saturated high, -1 low,
    0 not; ``faults`` the bit set of FAULT_* seen since reset.
    """
    state.tick = 0
    state.first = True
    state.u = 0.0 if state.u_min <= 0.0 <= state.u_max else state.u_min
    state.u_raw = state.u
    state.x = 0.0
    state.y_model = 0.0
    state.track_err = 0.0
    state.sat = 0
    state.faults = 0
    state.input_rejects = 0
    state.output_rejects = 0
    state.gp_bound_hits = 0
    state.sat_freezes = 0
    state.adapt_ticks = 0


def reject_input(state, y: float, v: float) -> bool:
    """True (FAULT_INPUT set, counted) when y or v is not finite: the caller skips the tick and holds u.
    Shared by every channel target."""
    if math.isfinite(y) and math.isfinite(v):
        return False
    state.faults |= FAULT_INPUT
    state.input_rejects += 1
    return True


def saturate_output(state, u_raw: float, u_prev: float) -> float:
    """Actuator limits on a float control: a non-finite u_raw repeats u_prev (FAULT_OUTPUT, counted); sets
    ``state.sat`` and returns u within [u_min, u_max]. Shared by the float and analog targets."""
    if not math.isfinite(u_raw):
        state.faults |= FAULT_OUTPUT
        state.output_rejects += 1
        u_raw = u_prev
    if u_raw > state.u_max:
        state.sat = 1
        return state.u_max
    if u_raw < state.u_min:
        state.sat = -1
        return state.u_min
    state.sat = 0
    return u_raw


def freeze_refuses(state, sat: int, u_new: float, u_old: float) -> bool:
    """Saturation freeze, output ``sat`` (+1 high, -1 low): True (counted in ``sat_freezes``; the caller restores
    theta) when the update drives u further into the limit, else False (counted in ``adapt_ticks``). Shared by
    every channel target."""
    if (sat > 0 and u_new > u_old) or (sat < 0 and u_new < u_old):
        state.sat_freezes += 1
        return True
    state.adapt_ticks += 1
    return False


def end_tick(state, y: float, v: float, u_raw: float, u_prev: float, u: float) -> float:
    """Close a float tick once ``y_model`` is set: tracking error, outputs, the samples the next tick starts
    from, tick count; returns u. A non-finite u_raw (counted by :func:`saturate_output`) is kept as u_prev, the
    value actually used. Shared by the float and analog targets."""
    state.track_err = y - state.y_model
    state.u_raw = u_raw if math.isfinite(u_raw) else u_prev
    state.u = u
    state.y_prev = y
    state.v_prev = v
    state.first = False
    state.tick += 1
    return u


def _filter(phi, g_prev, g_now, x, tmp, w_prev, w_now) -> None:
    # x <- phi x + g_prev w_prev + g_now w_now
    np.matmul(phi, x, out=tmp)
    x[...] = tmp
    if w_prev != 0.0:
        np.multiply(g_prev, w_prev, out=tmp)
        x += tmp
    if w_now != 0.0:
        np.multiply(g_now, w_now, out=tmp)
        x += tmp


def _split(value):
    """Dekker's split of a scalar of a float dtype into hi + lo, each with half the mantissa (exact)."""
    dt = type(value)
    factor = dt(2.0 ** ((np.finfo(dt).nmant + 2) // 2) + 1.0)     # 4097 for float32, 2^27 + 1 for float64
    c = factor * value
    hi = c - (c - value)
    return dt(hi), dt(value - hi)


def _weight_filter_dw(state: ChannelState, phi, x) -> None:
    """Eq. 3-11 on double-word T and C: (hi, lo) <- decay (hi + lo) + increment, in the state's dtype only.

    The increment [-g phi phi', g x phi] is rounded once per element (relative error <= 2 eps, about
    g = 1 - decay of the storage's rounding, which this removes). decay * hi is formed exactly by Dekker's
    two-product (decay pre-split; hi split with the 2^ceil(p/2) + 1 factor), the sum by Knuth's two-sum,
    then hi, lo are renormalized (fast two-sum). Needs round-to-nearest IEEE arithmetic and no overflow
    (|T| far below the dtype's max / 4097); nothing saturates. 27 array operations, no allocation.
    """
    np.outer(phi, phi, out=state.inc_t)
    state.inc_t *= -state.tc_gain
    np.multiply(phi, state.tc_gain * x, out=state.inc_c)
    hi, lo, inc = state.tc_hi, state.tc_lo, state.tc_inc
    a, b, p, err = state.ds_tmp
    dh, dl, decay = state.decay_hi, state.decay_lo, state.tc_decay
    # split hi -> a + b
    np.multiply(hi, _SPLIT[state.dtype], out=a)
    np.subtract(a, hi, out=b)
    np.subtract(a, b, out=a)
    np.subtract(hi, a, out=b)
    # p + err = decay * hi exactly
    np.multiply(hi, decay, out=p)
    np.multiply(a, dh, out=err)
    err -= p
    np.multiply(a, dl, out=a)
    err += a
    np.multiply(b, dh, out=a)
    err += a
    np.multiply(b, dl, out=a)
    err += a
    np.multiply(lo, decay, out=a)       # the low word's share, rounded (second-order)
    err += a
    # s + e2 = p + inc exactly; s -> a
    np.add(p, inc, out=a)
    np.subtract(a, p, out=b)            # b = s - p
    np.subtract(a, b, out=lo)           # lo used as scratch: s - b
    np.subtract(p, lo, out=p)           # p - (s - b)
    np.subtract(inc, b, out=b)          # inc - b
    p += b
    err += p
    # renormalize: hi + lo = s + err, |lo| <= ulp(hi)/2
    np.add(a, err, out=hi)
    np.subtract(hi, a, out=b)
    np.subtract(err, b, out=lo)


_SPLIT = {np.float32: np.float32(4097.0), np.float64: np.float64(134217729.0)}


def _control(state: ChannelState, v) -> float:
    n = state.n
    th = state.theta
    return float(th[:n] @ state.xq_y) + float(th[n:2 * n] @ state.xq_u) + float(th[-1]) * float(state.pstar0) * v


def _control_single(state: ChannelState, v):
    # (h' xq_y + k' xq_u) + (g_p p*(0)) v, every operation float32 (channel_f32.c: control)
    n = state.n
    th = state.theta
    return (_F32(th[:n] @ state.xq_y) + _F32(th[n:2 * n] @ state.xq_u)) + th[-1] * state.pstar0 * v


def _step_single(state: SingleChannelState, y: float, v: float, adapt: bool) -> float:
    """:func:`step` in single precision only: firmware_py/c/channel_f32.c's cf32_step operation by operation.

    y and v are rounded to float32 first (what the C caller's conversion does); one that is NaN or rounds to
    +-inf is rejected. Every scalar is a numpy float32, every array float32: one rounding per operation.
    """
    if not (abs(y) < F32_INF_AT and abs(v) < F32_INF_AT):     # NaN fails both comparisons
        state.faults |= FAULT_INPUT
        state.input_rejects += 1
        return float(state._u)
    yf, vf = _F32(y), _F32(v)
    n, nf = state.n, state.nf
    y_prev = yf if state.first else state._y_prev
    u_prev = state._u
    # 1. regressor filters 1/(p* q)  (eq. 4-2)
    _filter(state.f_phi, state.f_gy_prev, state.f_gy_now, state.w_y, state.tmp_f, y_prev, yf)
    _filter(state.f_phi, state.f_gu, state.f_gu, state.w_u, state.tmp_f, u_prev, _F32_ZERO)
    # 2. regressor phi and target x  (eq. 3-12)
    phi = state.phi
    phi[:n] = state.w_y[nf - n:]
    phi[n:2 * n] = state.w_u[nf - n:]
    phi[2 * n] = yf
    x = _F32(state.q_coef @ state.w_u[nf - n - 1:])
    state._x = x
    # 3. weight filter for T and C  (eq. 3-11)
    if state.compensated_tc:
        _weight_filter_dw(state, phi, x)
    else:
        np.outer(phi, phi, out=state.outer)
        state.outer *= state.tc_gain
        state.t_mat *= state.tc_decay
        state.t_mat -= state.outer
        np.multiply(phi, state.tc_gain * x, out=state.tmp_p)
        state.c_vec *= state.tc_decay
        state.c_vec += state.tmp_p
    if state.tick % state.tc_hold == 0:
        state.t_used[...] = state.t_mat
        state.c_used[...] = state.c_vec
    # 5a. control-law filters 1/q  (eq. 4-3)
    _filter(state.q_phi, state.q_gy_prev, state.q_gy_now, state.xq_y, state.tmp_q, y_prev, yf)
    _filter(state.q_phi, state.q_gu, state.q_gu, state.xq_u, state.tmp_q, u_prev, _F32_ZERO)
    # 4. estimator (hopfield: float32 implicit solve; the g_p bound compares and sets float32 values)
    if adapt:
        sat = state.sat
        freeze = state.sat_freeze and sat != 0
        if freeze:
            state.theta_prev[...] = state.theta
            if state.est_mod is hopfield:
                state.u_est_prev[...] = state.est.u
            u_old = _control_single(state, vf)
        state.est_mod.update(state.est, state.t_used, state.c_used, phi, x)
        if state.gp_bound_on and state.est_mod.apply_gp_bound(state.est, state.gp_min_abs, state.gp_sign):
            state.gp_bound_hits += 1
        if freeze:
            if freeze_refuses(state, sat, _control_single(state, vf), u_old):
                state.theta[...] = state.theta_prev
                if state.est_mod is hopfield:
                    state.est.u[...] = state.u_est_prev
        else:
            state.adapt_ticks += 1
    # 5b. control law and saturation
    u_raw = _control_single(state, vf)
    if not math.isfinite(u_raw):
        state.faults |= FAULT_OUTPUT
        state.output_rejects += 1
        u_raw = u_prev                      # telemetry keeps the value actually used
    if u_raw > state.u_max:
        state.sat = 1
        u = state.u_max
    elif u_raw < state.u_min:
        state.sat = -1
        u = state.u_min
    else:
        state.sat = 0
        u = u_raw
    # 6. reference model p*(0)/p*(s), ZOH in v
    _filter(state.m_phi, state.m_g, state.m_g, state.m, state.tmp_m, state._v_prev, _F32_ZERO)
    ym = state.pstar0 * state.m[-1]
    state._y_model = ym
    state._track_err = yf - ym
    state._u_raw = u_raw
    state._u = u
    state._y_prev = yf
    state._v_prev = vf
    state.first = False
    state.tick += 1
    return float(u)


def step(state: ChannelState, y: float, v: float, adapt: bool = True) -> float:
    """Run one fixed step of the channel; returns the saturated control u_k.

    Parameters
    ----------
    state : ChannelState
    y : float
        Measured plant output at tick k.
    v : float
        Reference input at tick k.
    adapt : bool
        False freezes the estimate (e.g. speed below 1 ft/s on the AUV).

    Returns
    -------
    float
        Control output, within [u_min, u_max]; on bad input the previous output.
    """
    if state.single:
        return _step_single(state, y, v, adapt)
    if reject_input(state, y, v):
        return state.u
    n, nf = state.n, state.nf
    y_prev = y if state.first else state.y_prev
    u_prev = state.u
    # 1. regressor filters 1/(p* q)  (eq. 4-2)
    _filter(state.f_phi, state.f_gy_prev, state.f_gy_now, state.w_y, state.tmp_f, y_prev, y)
    _filter(state.f_phi, state.f_gu, state.f_gu, state.w_u, state.tmp_f, u_prev, 0.0)
    # 2. regressor phi and target x  (eq. 3-12)
    phi = state.phi
    phi[:n] = state.w_y[nf - n:]
    phi[n:2 * n] = state.w_u[nf - n:]
    phi[2 * n] = y
    x = float(state.q_coef @ state.w_u[nf - n - 1:])
    state.x = x
    # 3. weight filter for T and C  (eq. 3-11)
    if state.compensated_tc:
        _weight_filter_dw(state, phi, x)
    else:
        np.outer(phi, phi, out=state.outer)
        state.outer *= state.tc_gain
        state.t_mat *= state.tc_decay
        state.t_mat -= state.outer
        np.multiply(phi, state.tc_gain * x, out=state.tmp_p)
        state.c_vec *= state.tc_decay
        state.c_vec += state.tmp_p
    if state.tick % state.tc_hold == 0:
        state.t_used[...] = state.t_mat
        state.c_used[...] = state.c_vec
    # 5a. control-law filters 1/q  (eq. 4-3), needed before the estimate for the saturation test
    _filter(state.q_phi, state.q_gy_prev, state.q_gy_now, state.xq_y, state.tmp_q, y_prev, y)
    _filter(state.q_phi, state.q_gu, state.q_gu, state.xq_u, state.tmp_q, u_prev, 0.0)
    # 4. estimator
    if adapt:
        sat = state.sat
        if state.sat_freeze and sat != 0:
            state.theta_prev[...] = state.theta
            if state.est_mod is hopfield:
                state.u_est_prev[...] = state.est.u
            u_old = _control(state, v)
        state.est_mod.update(state.est, state.t_used, state.c_used, phi, x)
        if state.gp_bound_on and state.est_mod.apply_gp_bound(state.est, state.gp_min_abs, state.gp_sign):
            state.gp_bound_hits += 1
        if state.sat_freeze and sat != 0:
            if freeze_refuses(state, sat, _control(state, v), u_old):
                state.theta[...] = state.theta_prev
                if state.est_mod is hopfield:
                    state.est.u[...] = state.u_est_prev
        else:
            state.adapt_ticks += 1
    # 5b. control law (eq. 4-3 with the p*(0) reference scaling) and saturation
    u_raw = _control(state, v)
    u = saturate_output(state, u_raw, u_prev)
    # 6. reference model p*(0)/p*(s), ZOH in v
    _filter(state.m_phi, state.m_g, state.m_g, state.m, state.tmp_m, state.v_prev, 0.0)
    state.y_model = float(state.pstar0) * float(state.m[-1])
    return end_tick(state, y, v, u_raw, u_prev, u)
