"""Pole-placement synthesis of the direct adaptive controller (thesis ch. II, FIND_HK.M).

Plant y = r(s)/p(s) u with p monic of degree N and r of degree M < N (leading coefficient r1).
The controller u = h(s)/q(s) y + k(s)/q(s) u + g_p v (eq. 2-7) places the closed-loop poles at the
roots of p*(s) q(s) r(s) when h, k solve the Diophantine equation (eq. 2-10)

    h(s) r(s) + k(s) p(s) = q(s) (p(s) - p*(s) r(s) / r1),      g_p = 1 / r1,

with deg h = deg k = N - 1. The closed loop is then y = v / p*(s) (eq. 2-12).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .polynomials import as_poly, is_hurwitz, is_monic

__all__ = ["DesignError", "DiophantineSolution", "find_hk", "sylvester_matrix", "closed_loop_poles"]


class DesignError(ValueError):
    """A controller specification that cannot be designed (message says why)."""


@dataclass(frozen=True)
class DiophantineSolution:
    """Solution of eq. 2-10: controller polynomials and the input gain.

    Attributes
    ----------
    h, k : numpy.ndarray
        Coefficients of h(s) and k(s), length N each, highest power first (``h1 s^(N-1) + ... + hN``).
    gp : float
        Input gain 1/r1.
    """

    h: np.ndarray
    k: np.ndarray
    gp: float

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector ``[h1..hN, k1..kN, gp]`` (eq. 2-17)."""
        return np.concatenate([self.h, self.k, [self.gp]])


def sylvester_matrix(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Matrix S with ``S @ [h; k]`` = coefficients of ``h r + k p`` (degree 2N-1, highest first).

    Parameters
    ----------
    p : numpy.ndarray
        Monic denominator, degree N.
    r : numpy.ndarray
        Numerator, degree M < N.
    """
    n = p.size - 1
    size = 2 * n
    s = np.zeros((size, size))
    # column j of the h block: r(s) * s^(N-1-j), placed so the result is a degree-(2N-1) polynomial
    rpad = np.concatenate([np.zeros(n - (r.size - 1)), r])  # r written with N+1 coefficients
    for j in range(n):
        # h_j and k_j multiply s^(N-1-j): their products start at row j (power 2N-1-j)
        s[j: j + n + 1, j] = rpad
        s[j: j + n + 1, n + j] = p
    return s


def find_hk(p, r, pstar, q, *, allow_nonminimum_phase: bool = False) -> DiophantineSolution:
    """Solve the Diophantine equation (eq. 2-9/2-10) for h(s), k(s) and g_p.

    Parameters
    ----------
    p : array_like
        Plant denominator, monic, degree N >= 1 (need not be stable).
    r : array_like
        Plant numerator, degree M < N, leading coefficient r1 != 0; must be minimum phase.
    pstar : array_like
        Reference-model polynomial, monic, stable, degree N - M.
    q : array_like
        Observer polynomial, monic, stable, degree N.
    allow_nonminimum_phase : bool
        Accept an r(s) with right-half-plane roots. The design then cancels unstable zeros and the
        closed loop is internally unstable (thesis ch. II.C); only for analysis.

    Returns
    -------
    DiophantineSolution

    Raises
    ------
    DesignError
        With a message naming the violated condition.
    """
    p = as_poly(p, "plant denominator p(s)")
    r = as_poly(r, "plant numerator r(s)")
    pstar = as_poly(pstar, "reference model p*(s)")
    q = as_poly(q, "observer q(s)")
    n = p.size - 1
    m = r.size - 1
    if n < 1:
        raise DesignError("plant order N must be at least 1")
    if m >= n:
        raise DesignError(f"plant must be strictly proper: M = {m} zeros >= N = {n} poles")
    for name, poly in (("p(s)", p), ("p*(s)", pstar), ("q(s)", q)):
        if not is_monic(poly):
            raise DesignError(f"{name} must be monic (leading coefficient {poly[0]:g})")
    if pstar.size - 1 != n - m:
        raise DesignError(f"deg p*(s) = {pstar.size - 1} but must equal N - M = {n - m}")
    if q.size - 1 != n:
        raise DesignError(f"deg q(s) = {q.size - 1} but must equal N = {n}")
    if not is_hurwitz(q):
        raise DesignError("observer q(s) must be stable (all roots in the open left half-plane)")
    if not is_hurwitz(pstar):
        raise DesignError("reference model p*(s) must be stable (all roots in the open left half-plane)")
    if m > 0 and not is_hurwitz(r) and not allow_nonminimum_phase:
        raise DesignError(
            "plant numerator r(s) has zeros in the closed right half-plane (non-minimum phase): the "
            "controller cancels r(s), so the closed loop would be internally unstable (thesis ch. II.C)")
    s = sylvester_matrix(p, r)
    if m > 0:
        rp, rr = np.roots(p), np.roots(r)
        gap = np.min(np.abs(rp[:, None] - rr[None, :]) / np.maximum(1.0, np.abs(rr[None, :])))
    else:
        gap = np.inf
    cond = np.linalg.cond(s)
    if gap < 1e-7 or not np.isfinite(cond) or cond > 1e15:
        raise DesignError("Sylvester matrix is singular: p(s) and r(s) share a root (not coprime)")
    r1 = r[0]
    rhs = np.polymul(q, np.polysub(p, np.polymul(pstar, r) / r1))
    # rhs has degree <= 2N-1 (the s^2N terms cancel); keep the last 2N coefficients
    rhs = np.concatenate([np.zeros(max(0, 2 * n - rhs.size)), rhs])[-2 * n:]
    hk = np.linalg.solve(s, rhs)
    return DiophantineSolution(h=hk[:n].copy(), k=hk[n:].copy(), gp=float(1.0 / r1))


def closed_loop_poles(p, r, sol: DiophantineSolution, q) -> np.ndarray:
    """Closed-loop poles of the controller ``sol`` on the plant r/p with observer q.

    From u = h/q y + k/q u + gp v and y = r/p u the characteristic polynomial is
    (q - k) p - h r (eq. 2-8); it equals p* q r / r1 when ``sol`` solves eq. 2-9.
    """
    p = as_poly(p); r = as_poly(r); q = as_poly(q)
    char = np.polysub(np.polymul(np.polysub(q, sol.k), p), np.polymul(sol.h, r))
    return np.roots(char)
