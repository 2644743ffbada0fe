"""Recursive least squares with forgetting (thesis eq. 2-20), the baseline estimator.

theta += P phi (x - phi' theta) / (f + phi' P phi);  P = (P - P phi phi' P / (f + phi' P phi)) / f.
f = 1 is eq. 2-20 exactly; f < 1 gives the exponential memory of the Hopfield weight filter
(f = exp(-alpha Ts)). Covariance wind-up guard: when trace(P) exceeds ``p_max_trace`` the division by
f is skipped (forgetting pauses while the data are not exciting).
"""
from __future__ import annotations

import numpy as np

__all__ = ["RlsState", "init", "reset", "update", "apply_gp_bound"]


class RlsState:
    """Preallocated RLS state (arrays of ``dtype``)."""

    def __init__(self, image, dtype=np.float64):
        n = image.n_params
        self.n = n
        self.dtype = dtype
        self.forget = dtype(image.rls_forget)
        self.p0 = dtype(image.spec.rls_p0)
        self.p_max_trace = float(image.spec.rls_p0) * n * 10.0
        self.theta0 = np.array(image.theta0, dtype=dtype)
        self.theta = np.zeros(n, dtype=dtype)
        self.p = np.zeros((n, n), dtype=dtype)
        self.p_phi = np.zeros(n, dtype=dtype)
        self.outer = np.zeros((n, n), dtype=dtype)
        self.windup_holds = 0
        reset(self)


def init(image, dtype=np.float64) -> RlsState:
    """Allocate an RLS estimator for ``image``."""
    return RlsState(image, dtype)


def reset(state: RlsState) -> None:
    """theta = theta0, P = p0 I."""
    state.theta[...] = state.theta0
    state.p[...] = 0.0
    for i in range(state.n):
        state.p[i, i] = state.p0
    state.windup_holds = 0


def update(state: RlsState, t_mat=None, c_vec=None, phi: np.ndarray = None, x: float = 0.0) -> None:
    """One RLS update with regressor ``phi`` and target ``x`` (eq. 2-16: x = theta' phi)."""
    np.matmul(state.p, phi, out=state.p_phi)
    den = state.forget + float(phi @ state.p_phi)
    err = x - float(phi @ state.theta)
    gain = err / den
    for i in range(state.n):
        state.theta[i] += state.p_phi[i] * gain
    np.outer(state.p_phi, state.p_phi, out=state.outer)
    state.outer *= 1.0 / den
    state.p -= state.outer
    if float(np.trace(state.p)) < state.p_max_trace:
        state.p *= 1.0 / state.forget
    else:
        state.windup_holds += 1


def apply_gp_bound(state: RlsState, min_abs: float, sign: float) -> bool:
    """Project g_p (last parameter) onto sign * g_p >= min_abs. True if it acted."""
    gp = float(state.theta[-1])
    if sign * gp < min_abs:
        state.theta[-1] = sign * min_abs
        return True
    return False
