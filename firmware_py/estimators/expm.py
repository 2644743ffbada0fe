"""Allocation-free matrix exponential for step code (scaling and squaring, Taylor degree 14).

After scaling so that the max-row-sum norm is at most 1/2 the Taylor remainder is below 3e-17, and
each squaring doubles the relative error at most, so the result is accurate to a few ulps times the
number of squarings, for the negative semi-definite Hopfield matrices this is used on.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ExpmWork", "expm_into"]

_TAYLOR_DEGREE = 14


class ExpmWork:
    """Preallocated buffers for :func:`expm_into` on (n, n) matrices of ``dtype``."""

    def __init__(self, n: int, dtype=np.float64):
        self.eye = np.eye(n, dtype=dtype)
        self.z = np.zeros((n, n), dtype=dtype)
        self.p = np.zeros((n, n), dtype=dtype)
        self.tmp = np.zeros((n, n), dtype=dtype)
        self.rowsum = np.zeros(n, dtype=dtype)


def expm_into(a: np.ndarray, out: np.ndarray, work: ExpmWork) -> None:
    """out = exp(a), without allocating arrays.

    Parameters
    ----------
    a : numpy.ndarray
        (n, n) matrix (not modified).
    out : numpy.ndarray
        (n, n) result buffer (may not alias ``a``).
    work : ExpmWork
        Buffers sized for n.
    """
    np.abs(a, out=work.tmp)
    work.tmp.sum(axis=1, out=work.rowsum)
    norm = float(work.rowsum.max())
    squarings = 0
    if norm > 0.5:
        squarings = int(math.ceil(math.log2(norm / 0.5)))
    np.multiply(a, 1.0 / (2.0 ** squarings), out=work.z)
    # Horner: P = I + Z/K (I + Z/(K-1) (... ))
    np.divide(work.z, _TAYLOR_DEGREE, out=work.p)
    work.p += work.eye
    for j in range(_TAYLOR_DEGREE - 1, 0, -1):
        np.matmul(work.z, work.p, out=work.tmp)
        np.divide(work.tmp, j, out=work.p)
        work.p += work.eye
    for _ in range(squarings):
        np.matmul(work.p, work.p, out=work.tmp)
        work.p[...] = work.tmp
    out[...] = work.p
