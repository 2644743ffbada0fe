"""State-variable filter realization and discretization (thesis eq. 3-12, 4-1..4-3).

Filters are realized in controllable canonical form with the state ordered highest derivative
first: for w = 1/a(s) x with a(s) = s^n + a1 s^(n-1) + ... + an the state is
``[s^(n-1) w, ..., s w, w]``, so every derivative the regressor needs is a state (no differentiator).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from .polynomials import as_poly

__all__ = ["controllable_canonical", "DiscreteFilter", "discretize"]


def controllable_canonical(den) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of 1/den(s) in controllable canonical form, state highest derivative first.

    Parameters
    ----------
    den : array_like
        Monic denominator ``[1, a1, ..., an]``, n >= 1.
    """
    a = as_poly(den, "filter denominator")
    a = a / a[0]
    n = a.size - 1
    if n < 1:
        raise ValueError("filter order must be at least 1")
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    return A, B


@dataclass(frozen=True)
class DiscreteFilter:
    """x[k] = phi x[k-1] + g_prev w[k-1] + g_now w[k] for an input sampled every ``ts``.

    With ``hold='zoh'`` the input is held constant over the period (exact for a piecewise-constant
    input such as the control u): ``g_prev`` is the ZOH input matrix and ``g_now`` is zero. With
    ``hold='foh'`` the input is linear between samples (triangle hold; second-order accurate for a
    smooth measured signal such as y).
    """

    phi: np.ndarray
    g_prev: np.ndarray
    g_now: np.ndarray


def discretize(A: np.ndarray, B: np.ndarray, ts: float, hold: str = "zoh") -> DiscreteFilter:
    """Discretize dx/dt = A x + B w over one sample period.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix.
    B : numpy.ndarray
        (n,) input vector.
    ts : float
        Sample period in s.
    hold : {'zoh', 'foh'}
        Input reconstruction between samples.
    """
    n = A.shape[0]
    if hold == "zoh":
        phi, gam, *_ = signal.cont2discrete((A, B.reshape(n, 1), np.zeros((1, n)), np.zeros((1, 1))), ts, method="zoh")
        return DiscreteFilter(phi=np.asarray(phi), g_prev=np.asarray(gam).ravel(), g_now=np.zeros(n))
    if hold == "foh":
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = A
        m[:n, n] = B
        m[n, n + 1] = 1.0 / ts
        e = linalg.expm(m * ts)
        phi = e[:n, :n]
        g0 = e[:n, n]       # integral of e^{A(T-t)} B dt
        g1 = e[:n, n + 1]   # integral of e^{A(T-t)} B t/T dt
        return DiscreteFilter(phi=phi, g_prev=g0 - g1, g_now=g1)
    raise ValueError(f"unknown hold {hold!r} (use 'zoh' or 'foh')")
