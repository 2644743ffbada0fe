"""Single-input single-output study plants (thesis ch. IV.B, IV.C, V.A).

- :func:`first_order_plant`: 7.5/(s+5) (eq. 5-7).
- :func:`linear_depth_plant`: the third-order pitch/depth model of eq. 4-4 with forward speed U
  (HOPINIT.M: a1 = 0.07, b1 = 0.04, U = 3 ft/s): states [q, theta, z], output depth z in ft.
- :class:`InvertedPendulum` (eq. 4-5): y'' = g/l sin y - b/(m l^2) y' + u/(m l^2).

Linear plants advance exactly with the control held over the period (ZOH); the pendulum with RK4
sub-steps. Each plant has actuator limits, optional seeded measurement noise and an input
disturbance (added to the applied control).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

__all__ = ["LinearPlant", "first_order_plant", "linear_depth_plant", "InvertedPendulum", "depth_model_tf"]


class _PlantBase:
    def __init__(self, ts_s: float, u_min: float, u_max: float, noise_std: float, disturbance: float, seed):
        if not (ts_s > 0 and math.isfinite(ts_s)):
            raise ValueError(f"sample time must be positive, got {ts_s!r}")
        self.ts_s = float(ts_s)
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.noise_std = float(noise_std)
        self.disturbance = float(disturbance)
        self.rng = np.random.default_rng(seed)
        self.saturations = 0

    def _apply_limits(self, u: float) -> float:
        if not math.isfinite(u):
            raise ValueError(f"plant input must be finite, got {u!r}")
        if u > self.u_max:
            self.saturations += 1
            u = self.u_max
        elif u < self.u_min:
            self.saturations += 1
            u = self.u_min
        return u + self.disturbance

    def measure(self) -> float:
        """Measured output: true output plus seeded Gaussian noise of ``noise_std``."""
        y = self.output()
        if self.noise_std > 0:
            y += float(self.rng.normal(0.0, self.noise_std))
        return y


class LinearPlant(_PlantBase):
    """dx/dt = A x + B u, y = C x, advanced exactly over ``ts_s`` with u held (ZOH)."""

    def __init__(self, a, b, c, x0, ts_s: float, u_min=-math.inf, u_max=math.inf, noise_std=0.0,
                 disturbance=0.0, seed=None):
        super().__init__(ts_s, u_min, u_max, noise_std, disturbance, seed)
        a = np.atleast_2d(np.asarray(a, float))
        n = a.shape[0]
        b = np.asarray(b, float).reshape(n, 1)
        c = np.asarray(c, float).reshape(1, n)
        self.a, self.b, self.c = a, b, c
        phi, gam, *_ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), self.ts_s, method="zoh")
        self.phi = np.asarray(phi)
        self.gam = np.asarray(gam).ravel()
        self.c_row = c.ravel()
        self.x0 = np.asarray(x0, float).ravel().copy()
        self.x = self.x0.copy()
        self._tmp = np.zeros(n)

    def reset(self) -> None:
        """Back to the initial state."""
        self.x[...] = self.x0

    def output(self) -> float:
        """True output y = C x."""
        return float(self.c_row @ self.x)

    def step(self, u: float) -> float:
        """Apply ``u`` (limited) for one period; returns the new true output."""
        u = self._apply_limits(u)
        np.matmul(self.phi, self.x, out=self._tmp)
        self._tmp += self.gam * u
        self.x[...] = self._tmp
        return self.output()

    def transfer_function(self):
        """(num, den) of y/u, highest power first, leading zeros removed."""
        num, den = signal.ss2tf(self.a, self.b, self.c, np.zeros((1, 1)))
        num = np.trim_zeros(np.asarray(num).ravel(), "f")
        return num, np.asarray(den).ravel()


def first_order_plant(ts_s: float = 0.01, y0: float = 0.0, gain: float = 7.5, pole: float = 5.0, **kw) -> LinearPlant:
    """The ch. V plant y = gain/(s + pole) u (default 7.5/(s+5), eq. 5-7)."""
    return LinearPlant([[-pole]], [gain], [1.0], [y0], ts_s, **kw)


def depth_model_tf(speed_fps: float = 3.0, a1: float = 0.07, b1: float = 0.04):
    """(num, den) of depth/input of eq. 4-4: -U b1 / (s (s^2 + a1 s + b1))."""
    return np.array([-speed_fps * b1]), np.array([1.0, a1, b1, 0.0])


def linear_depth_plant(ts_s: float = 0.1, depth0_ft: float = 1.0, speed_fps: float = 3.0, a1: float = 0.07,
                       b1: float = 0.04, **kw) -> LinearPlant:
    """Third-order pitch/depth model of eq. 4-4; states [q, theta, z], output z (ft)."""
    a = [[-a1, -b1, 0.0], [1.0, 0.0, 0.0], [0.0, -speed_fps * b1, 0.0]]
    return LinearPlant(a, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, depth0_ft], ts_s, **kw)


class InvertedPendulum(_PlantBase):
    """Inverted pendulum of eq. 4-5 (angle y in rad from upright), RK4 sub-steps with u held.

    Parameters
    ----------
    mass_kg, friction, length_m, gravity : float
        m, b, l, g of eq. 4-5 (defaults 0.1 kg, 1, 1 m, 9.8 m/s^2).
    """

    def __init__(self, ts_s: float = 0.02, y0_rad: float = 0.01, ydot0: float = 0.0, mass_kg: float = 0.1,
                 friction: float = 1.0, length_m: float = 1.0, gravity: float = 9.8, substeps: int = 10,
                 u_min=-math.inf, u_max=math.inf, noise_std=0.0, disturbance=0.0, seed=None):
        super().__init__(ts_s, u_min, u_max, noise_std, disturbance, seed)
        self.m, self.b, self.l, self.g = mass_kg, friction, length_m, gravity
        self.substeps = int(substeps)
        self.x0 = (float(y0_rad), float(ydot0))
        self.y, self.ydot = self.x0

    def reset(self) -> None:
        """Back to the initial state."""
        self.y, self.ydot = self.x0

    def linearization(self):
        """(num, den) of eq. 4-6: (1/(m l^2)) / (s^2 + b/(m l^2) s - g/l)."""
        ml2 = self.m * self.l ** 2
        return np.array([1.0 / ml2]), np.array([1.0, self.b / ml2, -self.g / self.l])

    def output(self) -> float:
        """True angle y (rad)."""
        return self.y

    def _f(self, y, yd, u):
        ml2 = self.m * self.l ** 2
        return yd, self.g / self.l * math.sin(y) - self.b / ml2 * yd + u / ml2

    def step(self, u: float) -> float:
        """Apply ``u`` (limited) for one period; returns the new angle."""
        u = self._apply_limits(u)
        h = self.ts_s / self.substeps
        y, yd = self.y, self.ydot
        for _ in range(self.substeps):
            k1 = self._f(y, yd, u)
            k2 = self._f(y + 0.5 * h * k1[0], yd + 0.5 * h * k1[1], u)
            k3 = self._f(y + 0.5 * h * k2[0], yd + 0.5 * h * k2[1], u)
            k4 = self._f(y + h * k3[0], yd + h * k3[1], u)
            y += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            yd += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.y, self.ydot = y, yd
        return y
