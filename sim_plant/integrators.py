"""Fixed-step integrators with preallocated stage buffers."""
from __future__ import annotations

import numpy as np

__all__ = ["Rk4", "rk4_integrate"]


class Rk4:
    """Classical fourth-order Runge-Kutta with preallocated stage buffers.

    Parameters
    ----------
    f : callable
        ``f(t, x, out) -> out``: writes dx/dt into ``out`` (shape (n,)) and returns it.
    n : int or tuple of int
        State dimension, or the shape of the state array (e.g. (12, B) for B vehicles at once).

    Notes
    -----
    ``step`` updates ``x`` in place and allocates nothing beyond what ``f`` does.
    """

    def __init__(self, f, n: int):
        self.f = f
        self.n = int(n) if np.ndim(n) == 0 else tuple(int(d) for d in n)
        self.k1 = np.empty(self.n)
        self.k2 = np.empty(self.n)
        self.k3 = np.empty(self.n)
        self.k4 = np.empty(self.n)
        self.xt = np.empty(self.n)

    def step(self, t: float, x: np.ndarray, h: float, nsub: int = 1) -> np.ndarray:
        """Advance ``x`` (in place) from ``t`` by ``h`` in ``nsub`` equal RK4 sub-steps."""
        f, k1, k2, k3, k4, xt = self.f, self.k1, self.k2, self.k3, self.k4, self.xt
        hs = h / nsub
        half = 0.5 * hs
        sixth = hs / 6.0
        for i in range(nsub):
            ti = t + i * hs
            f(ti, x, k1)
            np.multiply(k1, half, out=xt)
            xt += x
            f(ti + half, xt, k2)
            np.multiply(k2, half, out=xt)
            xt += x
            f(ti + half, xt, k3)
            np.multiply(k3, hs, out=xt)
            xt += x
            f(ti + hs, xt, k4)
            # x += h/6 (k1 + 2 k2 + 2 k3 + k4)
            k2 += k3
            k2 *= 2.0
            k2 += k1
            k2 += k4
            k2 *= sixth
            x += k2
        return x


def rk4_integrate(f, x0, t_end: float, h: float):
    """Integrate ``f(t, x, out)`` from 0 to ``t_end`` at step ``h``; returns the final state (a new array)."""
    x = np.array(x0, dtype=float)
    nsteps = int(round(t_end / h))
    if abs(nsteps * h - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError("t_end must be a multiple of h")
    rk = Rk4(f, x.size)
    for k in range(nsteps):
        rk.step(k * h, x, h)
    return x
