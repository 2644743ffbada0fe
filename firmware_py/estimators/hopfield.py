"""Hopfield network as an on-line least-squares estimator (thesis eq. 3-1..3-11).

The network dU/dt = lambda (T V + C), V = g(U) (eq. 3-2, scaled by lambda as in ch. III.E.1) is
advanced over one sample period with T and C held. With T = -int e^{-alpha(t-tau)} phi phi' and
C = int e^{-alpha(t-tau)} x phi (eq. 3-11) its equilibrium -T^{-1} C is the least-squares estimate
(eq. 2-19), so V is the parameter estimate theta.

Neurons (SIGMOID.M): linear g(u) = u; saturation g(u) = clip(u, -maxval, maxval); sigmoid
g(u) = maxval / (1 + exp(-u/maxval)) (range (0, maxval): positive parameters only, as in the thesis);
tanh g(u) = maxval tanh(u/maxval).

Integrators over one sample Ts:
- ``exact``: matrix exponential of the augmented matrix [[lam T, lam C], [0, 0]] Ts (linear neuron);
  for the saturation neuron the thesis's method: exact linear step, then clip (ch. III.F.2).
- ``euler`` / ``rk4``: ``substeps`` fixed sub-steps h = Ts/substeps of the nonlinear ODE. Stability
  needs lam |eig(T)| h below 2 (Euler) or 2.78 (RK4); since -T is positive semi-definite its trace
  bounds |eig(T)|, and ``state.stab_max`` records the largest lam tr(-T) h seen, ``state.stab_violations``
  the ticks where it exceeded the limit.
- ``implicit``: ``substeps`` backward-Euler sub-steps (I - h lam T) U+ = U + h lam C, then V = g(U):
  A-stable for any lam |eig(T)| h because -T is positive semi-definite (I - h lam T is symmetric
  positive definite, solved by an in-place Cholesky factorization once per sample). For the
  saturation neuron each sub-step clips, the thesis's saturation method at sub-step resolution.
- ``rkf45``: adaptive Runge-Kutta-Fehlberg 4(5) with relative tolerance ``rkf_tol`` (HOPFIELD.M's
  ODE45 approach), the reference for sigmoid/tanh neurons.
"""
from __future__ import annotations

import math

import numpy as np

from .expm import ExpmWork, expm_into

__all__ = ["HopfieldState", "init", "reset", "update", "apply_gp_bound", "energy", "NEURON_CODES",
           "INTEGRATOR_CODES"]

NEURON_CODES = {"linear": 0, "saturation": 1, "sigmoid": 2, "tanh": 3}
INTEGRATOR_CODES = {"exact": 0, "euler": 1, "rk4": 2, "rkf45": 3, "implicit": 4}
_STAB_LIMIT = {1: 2.0, 2: 2.785}

# Fehlberg 4(5) tableau (nodes, stage weights, 4th- and 5th-order weights)
_RKF_A = (0.0, 1 / 4, 3 / 8, 12 / 13, 1.0, 1 / 2)
_RKF_B = (
    (),
    (1 / 4,),
    (3 / 32, 9 / 32),
    (1932 / 2197, -7200 / 2197, 7296 / 2197),
    (439 / 216, -8.0, 3680 / 513, -845 / 4104),
    (-8 / 27, 2.0, -3544 / 2565, 1859 / 4104, -11 / 40),
)
_RKF_C4 = (25 / 216, 0.0, 1408 / 2565, 2197 / 4104, -1 / 5, 0.0)
_RKF_C5 = (16 / 135, 0.0, 6656 / 12825, 28561 / 56430, -9 / 50, 2 / 55)


class HopfieldState:
    """Preallocated state of one Hopfield estimator (all arrays of ``dtype``)."""

    def __init__(self, image, dtype=np.float64):
        spec = image.spec
        n = image.n_params
        self.n = n
        self.dtype = dtype
        self.single = np.dtype(dtype) == np.float32    # the implicit solve in float32 only (_implicit_single)
        self.neuron = NEURON_CODES[spec.neuron]
        self.integrator = INTEGRATOR_CODES[spec.integrator]
        self.lam = dtype(spec.lam)
        self.maxval = dtype(spec.maxval)
        self.ts = float(spec.ts_s)
        self.substeps = int(spec.substeps)
        self.h = dtype(self.ts / self.substeps)
        self.rkf_tol = float(spec.rkf_tol)
        self.theta0 = np.array(image.theta0, dtype=dtype)
        self.u = np.zeros(n, dtype=dtype)        # neuron inputs U
        self.theta = np.zeros(n, dtype=dtype)    # neuron outputs V = g(U) = parameter estimate
        # work buffers
        self.aug = np.zeros((n + 1, n + 1), dtype=dtype)
        self.expo = np.zeros((n + 1, n + 1), dtype=dtype)
        self.expm_work = ExpmWork(n + 1, dtype)
        self.k = np.zeros((6, n), dtype=dtype)
        self.y_stage = np.zeros(n, dtype=dtype)
        self.v_stage = np.zeros(n, dtype=dtype)
        self.y4 = np.zeros(n, dtype=dtype)
        self.y5 = np.zeros(n, dtype=dtype)
        self.tmp = np.zeros(n, dtype=dtype)
        self.chol = np.zeros((n, n), dtype=dtype)
        self.stab_max = 0.0
        self.stab_violations = 0
        self.rkf_steps = 0
        self.rkf_failures = 0
        reset(self)


def init(image, dtype=np.float64) -> HopfieldState:
    """Allocate a Hopfield estimator for ``image`` (a :class:`~firmware_py.design.ChannelImage`)."""
    return HopfieldState(image, dtype)


def reset(state: HopfieldState) -> None:
    """theta = theta0, U = g^-1(theta0); counters cleared."""
    state.theta[...] = state.theta0
    for i in range(state.n):
        state.u[i] = _g_inv(state, state.theta0[i])
    state.stab_max = 0.0
    state.stab_violations = 0
    state.rkf_steps = 0
    state.rkf_failures = 0


def _g_into(state: HopfieldState, u: np.ndarray, out: np.ndarray) -> None:
    code = state.neuron
    if code == 0:
        out[...] = u
    elif code == 1:
        np.clip(u, -state.maxval, state.maxval, out=out)
    elif code == 2:
        np.divide(u, -state.maxval, out=out)
        np.exp(out, out=out)
        out += 1.0
        np.divide(state.maxval, out, out=out)
    else:
        np.divide(u, state.maxval, out=out)
        np.tanh(out, out=out)
        out *= state.maxval


def _g_inv(state: HopfieldState, v) -> float:
    code = state.neuron
    m = float(state.maxval)
    v = float(v)
    if code in (0, 1):
        return v
    if code == 2:
        v = min(max(v, m * 1e-12), m * (1 - 1e-12))
        return m * math.log(v / (m - v))
    v = min(max(v, -m * (1 - 1e-12)), m * (1 - 1e-12))
    return m * math.atanh(v / m)


def _rhs(state: HopfieldState, t_mat, c_vec, u: np.ndarray, out: np.ndarray) -> None:
    # dU/dt = lam (T g(U) + C)   (eq. 3-2)
    _g_into(state, u, state.v_stage)
    np.matmul(t_mat, state.v_stage, out=out)
    out += c_vec
    out *= state.lam


def update(state: HopfieldState, t_mat: np.ndarray, c_vec: np.ndarray, phi=None, x=None) -> None:
    """Advance the network one sample period with T, C held; result in ``state.theta``.

    Parameters
    ----------
    state : HopfieldState
    t_mat : numpy.ndarray
        (n, n) weight matrix T (negative semi-definite, eq. 3-11).
    c_vec : numpy.ndarray
        (n,) bias C.
    phi, x : ignored
        Present for the common estimator interface.
    """
    code = state.integrator
    n = state.n
    if code == 0:
        # exact: [theta; 1] <- expm([[lam T, lam C], [0, 0]] Ts) [theta; 1]
        a = state.aug
        np.multiply(t_mat, state.lam * state.ts, out=a[:n, :n])
        np.multiply(c_vec, state.lam * state.ts, out=a[:n, n])
        expm_into(a, state.expo, state.expm_work)
        np.matmul(state.expo[:n, :n], state.theta, out=state.tmp)
        state.tmp += state.expo[:n, n]
        if state.neuron == 1:
            np.clip(state.tmp, -state.maxval, state.maxval, out=state.tmp)
        state.theta[...] = state.tmp
        state.u[...] = state.tmp
        return
    if code in (1, 2):
        # trace(-T) >= |eig(T)|max for a negative semi-definite T
        stab = float(state.lam) * float(-np.trace(t_mat)) * float(state.h)
        if stab > state.stab_max:
            state.stab_max = stab
        if stab > _STAB_LIMIT[code]:
            state.stab_violations += 1
        k = state.k
        h = state.h
        u = state.u
        for _ in range(state.substeps):
            if code == 1:
                _rhs(state, t_mat, c_vec, u, k[0])
                k[0] *= h
                u += k[0]
            else:
                _rhs(state, t_mat, c_vec, u, k[0])
                np.multiply(k[0], h * 0.5, out=state.y_stage); state.y_stage += u
                _rhs(state, t_mat, c_vec, state.y_stage, k[1])
                np.multiply(k[1], h * 0.5, out=state.y_stage); state.y_stage += u
                _rhs(state, t_mat, c_vec, state.y_stage, k[2])
                np.multiply(k[2], h, out=state.y_stage); state.y_stage += u
                _rhs(state, t_mat, c_vec, state.y_stage, k[3])
                k[1] += k[2]
                k[1] *= 2.0
                k[0] += k[1]
                k[0] += k[3]
                k[0] *= h / 6.0
                u += k[0]
        _g_into(state, u, state.theta)
        return
    if code == 4:
        _implicit(state, t_mat, c_vec)
        return
    _rkf45(state, t_mat, c_vec)
    _g_into(state, state.u, state.theta)


def _implicit(state: HopfieldState, t_mat, c_vec) -> None:
    # backward Euler: (I - h lam T) U+ = U + h lam C; the matrix is SPD for negative semi-definite T
    if state.single:
        _implicit_single(state, t_mat, c_vec)
        return
    n = state.n
    hl = float(state.h) * float(state.lam)
    a = state.chol
    np.multiply(t_mat, -hl, out=a)
    for i in range(n):
        a[i, i] += 1.0
    # in-place Cholesky a = L L' (lower triangle holds L)
    for j in range(n):
        d = float(a[j, j])
        for kk in range(j):
            d -= float(a[j, kk]) ** 2
        d = math.sqrt(d) if d > 0.0 else 1e-300
        a[j, j] = d
        for i in range(j + 1, n):
            s = float(a[i, j])
            for kk in range(j):
                s -= float(a[i, kk]) * float(a[j, kk])
            a[i, j] = s / d
    u = state.u
    b = state.tmp
    np.multiply(c_vec, hl, out=state.y_stage)
    for _ in range(state.substeps):
        np.add(u, state.y_stage, out=b)
        for i in range(n):                      # forward: L z = b
            s = float(b[i])
            for kk in range(i):
                s -= float(a[i, kk]) * float(b[kk])
            b[i] = s / float(a[i, i])
        for i in range(n - 1, -1, -1):          # backward: L' u = z
            s = float(b[i])
            for kk in range(i + 1, n):
                s -= float(a[kk, i]) * float(b[kk])
            b[i] = s / float(a[i, i])
        if state.neuron == 1:
            np.clip(b, -state.maxval, state.maxval, out=b)
        u[...] = b
    _g_into(state, u, state.theta)


def _implicit_single(state: HopfieldState, t_mat, c_vec) -> None:
    """:func:`_implicit` in single precision only (float32 scalars, one rounding per operation, sqrt in float32):
    the operations and order of implicit_step in firmware_py/c/channel_f32.c. A pivot <= 0 (never for the SPD
    matrix; a guard against a non-finite T) becomes the smallest normal float32, whose quotients overflow."""
    n = state.n
    hl = state.h * state.lam
    a = state.chol
    np.multiply(t_mat, -hl, out=a)
    for i in range(n):
        a[i, i] += _ONE32
    for j in range(n):                          # in-place Cholesky a = L L' (lower triangle holds L)
        d = a[j, j]
        for kk in range(j):
            q = a[j, kk]
            d = d - q * q
        d = np.sqrt(d) if d > _ZERO32 else _TINY32
        a[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for kk in range(j):
                s = s - a[i, kk] * a[j, kk]
            a[i, j] = s / d
    u = state.u
    b = state.tmp
    np.multiply(c_vec, hl, out=state.y_stage)
    for _ in range(state.substeps):
        np.add(u, state.y_stage, out=b)
        for i in range(n):                      # forward: L z = b
            s = b[i]
            for kk in range(i):
                s = s - a[i, kk] * b[kk]
            b[i] = s / a[i, i]
        for i in range(n - 1, -1, -1):          # backward: L' u = z
            s = b[i]
            for kk in range(i + 1, n):
                s = s - a[kk, i] * b[kk]
            b[i] = s / a[i, i]
        if state.neuron == 1:
            np.clip(b, -state.maxval, state.maxval, out=b)
        u[...] = b
    _g_into(state, u, state.theta)


_ONE32, _ZERO32, _TINY32 = np.float32(1.0), np.float32(0.0), np.finfo(np.float32).tiny


def _rkf45(state: HopfieldState, t_mat, c_vec) -> None:
    ts = state.ts
    t = 0.0
    hmax = ts / 5.0
    hmin = ts / 20000.0
    h = ts / 100.0
    u = state.u
    k = state.k
    tol = state.rkf_tol
    while t < ts and h >= hmin:
        if t + h > ts:
            h = ts - t
        for s in range(6):
            state.y_stage[...] = u
            for j, b in enumerate(_RKF_B[s]):
                if b != 0.0:
                    np.multiply(k[j], h * b, out=state.tmp)
                    state.y_stage += state.tmp
            _rhs(state, t_mat, c_vec, state.y_stage, k[s])
        state.y4[...] = u
        state.y5[...] = u
        for s in range(6):
            if _RKF_C4[s] != 0.0:
                np.multiply(k[s], h * _RKF_C4[s], out=state.tmp); state.y4 += state.tmp
            if _RKF_C5[s] != 0.0:
                np.multiply(k[s], h * _RKF_C5[s], out=state.tmp); state.y5 += state.tmp
        np.subtract(state.y5, state.y4, out=state.tmp)
        np.abs(state.tmp, out=state.tmp)
        delta = float(state.tmp.max())
        np.abs(u, out=state.tmp)
        tau = tol * max(float(state.tmp.max()), 1.0)
        if delta <= tau:
            t += h
            u[...] = state.y5
            state.rkf_steps += 1
        if delta != 0.0:
            h = min(hmax, 0.8 * h * (tau / delta) ** 0.2)
        else:
            h = hmax
    if t < ts:
        state.rkf_failures += 1


def apply_gp_bound(state: HopfieldState, min_abs: float, sign: float) -> bool:
    """Keep sign * g_p >= min_abs (thesis ch. IV.B; g_p is the last parameter). True if it acted."""
    gp = float(state.theta[-1])
    if sign * gp < min_abs:
        v = sign * min_abs
        state.theta[-1] = v
        state.u[-1] = _g_inv(state, v)
        return True
    return False


def energy(state: HopfieldState, t_mat: np.ndarray, c_vec: np.ndarray) -> float:
    """Hopfield energy E = -1/2 V'TV - C'V (eq. 3-4) of the current estimate (for monitoring)."""
    v = state.theta
    return float(-0.5 * v @ (t_mat @ v) - c_vec @ v)


def standalone(theta0, *, lam: float = 1.0, neuron: str = "linear", maxval: float = math.inf,
               integrator: str = "exact", substeps: int = 10, rkf_tol: float = 1e-6, ts_s: float = 0.1,
               dtype=np.float64) -> HopfieldState:
    """A Hopfield network of len(theta0) neurons outside a DAC channel (the two-neuron study).

    Parameters mirror :class:`~firmware_py.design.ChannelSpec`.
    """
    from types import SimpleNamespace
    if neuron not in NEURON_CODES:
        raise ValueError(f"neuron must be one of {', '.join(NEURON_CODES)}, got {neuron!r}")
    if integrator not in INTEGRATOR_CODES:
        raise ValueError(f"integrator must be one of {', '.join(INTEGRATOR_CODES)}, got {integrator!r}")
    if integrator in ("exact", "implicit") and neuron not in ("linear", "saturation"):
        raise ValueError(f"exact integration needs a linear or saturation neuron, not {neuron!r}")
    spec = SimpleNamespace(neuron=neuron, integrator=integrator, lam=lam, maxval=maxval, ts_s=ts_s,
                           substeps=substeps, rkf_tol=rkf_tol)
    image = SimpleNamespace(spec=spec, n_params=len(theta0), theta0=np.asarray(theta0, dtype=np.float64))
    return HopfieldState(image, dtype)
