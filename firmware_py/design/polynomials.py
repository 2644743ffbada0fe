"""Polynomial helpers for controller design: Butterworth polynomials, stability and monic checks.

Coefficient arrays are highest power first (numpy/MATLAB convention): ``[1, a1, ..., an]``.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["butterworth", "is_monic", "is_hurwitz", "as_poly", "poly_degree"]


def as_poly(coeffs, name: str = "polynomial") -> np.ndarray:
    """Return ``coeffs`` as a 1-D float64 array with leading zeros removed.

    Parameters
    ----------
    coeffs : array_like
        Coefficients, highest power first.
    name : str
        Used in the error message.

    Raises
    ------
    ValueError
        If the coefficients are empty, not finite or all zero.
    """
    a = np.atleast_1d(np.asarray(coeffs, dtype=np.float64)).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a non-empty list of finite coefficients")
    nz = np.flatnonzero(a)
    if nz.size == 0:
        raise ValueError(f"{name} is identically zero")
    return a[nz[0]:].copy()


def poly_degree(coeffs) -> int:
    """Degree of a polynomial given highest power first (leading zeros ignored)."""
    return as_poly(coeffs).size - 1


def is_monic(coeffs, tol: float = 1e-12) -> bool:
    """True when the leading coefficient is 1 (within ``tol``)."""
    return abs(as_poly(coeffs)[0] - 1.0) <= tol


def is_hurwitz(coeffs, margin: float = 0.0) -> bool:
    """True when every root has real part below ``-margin`` (strictly stable for margin 0)."""
    a = as_poly(coeffs)
    if a.size == 1:
        return True
    return bool(np.all(np.roots(a).real < -margin))


def butterworth(order: int, bandwidth_rad_s: float) -> np.ndarray:
    """Monic Butterworth polynomial of ``order`` and cut-off ``bandwidth_rad_s``.

    Parameters
    ----------
    order : int
        Polynomial degree n >= 0; order 0 gives ``[1.0]``.
    bandwidth_rad_s : float
        Cut-off frequency w0 > 0 in rad/s; the roots lie on the circle of radius w0.

    Returns
    -------
    numpy.ndarray
        Coefficients ``[1, a1, ..., an]`` with ``an = w0**n``.
    """
    if int(order) != order or order < 0:
        raise ValueError(f"Butterworth order must be a non-negative integer, got {order!r}")
    if not (np.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0):
        raise ValueError(f"Butterworth bandwidth must be positive and finite, got {bandwidth_rad_s!r}")
    order = int(order)
    if order == 0:
        return np.array([1.0])
    _, a = signal.butter(order, float(bandwidth_rad_s), analog=True)
    a = np.asarray(a, dtype=np.float64) / a[0]
    return a
