"""The simplified first-order Hopfield controller of thesis ch. V (eq. 5-1..5-6, Figure 5-1).

For a plant y' = -a y + b u and the reference model y' = -p* y + v, the control
u = theta1 (v - p* y) + theta2 y (eq. 5-4) with theta = [1/b, a/b] makes y follow the model.
Filtering the plant equation by 1/q(s), q = s + q0 (eq. 5-5), gives the regression
x = u/q = theta' phi with phi = [s y/q, y/q] = [y - q0 yq, yq] (eq. 5-6), estimated by a two-neuron
Hopfield network dtheta/dt = lam (T theta + C) with T, C the alpha/(s+alpha) filtered -phi phi', x phi.

It is a continuous-time controller (an analog circuit): :func:`derivatives` gives its state
derivative for a measured y and reference v, :func:`control` its output. :func:`step` advances it one
sample with RK4 sub-steps and y held, for sampled use. State layout (``STATE_NAMES``):
[yq, uq, T11, T12, T22, c1, c2, theta1, theta2].

``estimator='rls'`` replaces the network by continuous-time least squares (the baseline):
dtheta/dt = P phi (x - phi' theta), dP/dt = -P phi phi' P, P(0) = rls_p0 I, with P held in the
T11, T12, T22 slots (c1, c2 unused).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FirstOrderImage", "FirstOrderState", "STATE_NAMES", "init", "reset", "derivatives", "control", "step"]

STATE_NAMES = ("yq", "uq", "T11", "T12", "T22", "c1", "c2", "theta1", "theta2")


@dataclass(frozen=True)
class FirstOrderImage:
    """Constants of the ch. V controller (defaults: the thesis's TUTSIM run)."""

    pstar_pole: float = 1.0      # reference model 1/(s + p*)
    q_pole: float = 2.0          # observer q(s) = s + q0
    alpha_rad_s: float = 100.0   # weight-filter pole
    lam: float = 1.0             # Hopfield gain
    theta0: tuple = (0.1, 0.1)
    u_min: float = -math.inf
    u_max: float = math.inf
    substeps: int = 10
    ts_s: float = 0.01
    estimator: str = "hopfield"
    rls_p0: float = 1.0

    def __post_init__(self):
        if self.estimator not in ("hopfield", "rls"):
            raise ValueError(f"estimator must be 'hopfield' or 'rls', got {self.estimator!r}")
        for name in ("pstar_pole", "q_pole", "alpha_rad_s", "lam", "ts_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        if len(self.theta0) != 2 or not all(math.isfinite(t) for t in self.theta0):
            raise ValueError("theta0 needs two finite values")
        if self.substeps < 1:
            raise ValueError("substeps must be >= 1")

    def to_json(self) -> str:
        """JSON text (exact round trip)."""
        return json.dumps({k: (list(v) if isinstance(v, tuple) else (str(v) if isinstance(v, float) and not math.isfinite(v) else v))
                           for k, v in dataclasses.asdict(self).items()}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "FirstOrderImage":
        """Inverse of :meth:`to_json`."""
        d = json.loads(text)
        d = {k: (tuple(v) if isinstance(v, list) else (float(v) if v in ("inf", "-inf") else v)) for k, v in d.items()}
        return cls(**d)

    def theta_true(self, plant_gain: float, plant_pole: float) -> tuple:
        """[1/b, a/b] for the plant b/(s + a) (eq. 5-4)."""
        return (1.0 / plant_gain, plant_pole / plant_gain)


class FirstOrderState:
    """Preallocated state for sampled stepping."""

    def __init__(self, image: FirstOrderImage, dtype=np.float64):
        self.image = image
        self.x = np.zeros(9, dtype=dtype)
        self.k = np.zeros((4, 9), dtype=dtype)
        self.tmp = np.zeros(9, dtype=dtype)
        reset(self)


def init(image: FirstOrderImage, dtype=np.float64) -> FirstOrderState:
    """Allocate the controller state."""
    return FirstOrderState(image, dtype)


def reset(state: FirstOrderState) -> None:
    """Filters and T, C to zero; theta to theta0."""
    state.x[...] = 0.0
    state.x[7], state.x[8] = state.image.theta0
    if state.image.estimator == "rls":
        state.x[2] = state.x[4] = state.image.rls_p0
    state.u = 0.0


def control(image: FirstOrderImage, xc, y: float, v: float) -> float:
    """u = theta1 (v - p* y) + theta2 y (eq. 5-4), saturated to the actuator limits."""
    u = xc[7] * (v - image.pstar_pole * y) + xc[8] * y
    return min(max(u, image.u_min), image.u_max)


def derivatives(image: FirstOrderImage, xc, y: float, v: float, out) -> float:
    """Write d(state)/dt into ``out``; returns the control u used."""
    u = control(image, xc, y, v)
    q0, al, lam = image.q_pole, image.alpha_rad_s, image.lam
    yq, uq, t11, t12, t22 = float(xc[0]), float(xc[1]), float(xc[2]), float(xc[3]), float(xc[4])
    c1, c2, th1, th2 = float(xc[5]), float(xc[6]), float(xc[7]), float(xc[8])
    phi1 = y - q0 * yq          # s y / q
    phi2 = yq                   # y / q
    out[0] = -q0 * yq + y
    out[1] = -q0 * uq + u
    if image.estimator == "rls":
        p11, p12, p22 = t11, t12, t22
        e = uq - (phi1 * th1 + phi2 * th2)
        g1 = p11 * phi1 + p12 * phi2          # P phi
        g2 = p12 * phi1 + p22 * phi2
        out[2] = -g1 * g1                     # dP/dt = -P phi phi' P
        out[3] = -g1 * g2
        out[4] = -g2 * g2
        out[5] = out[6] = 0.0
        out[7] = g1 * e
        out[8] = g2 * e
        return u
    out[2] = al * (-phi1 * phi1 - t11)     # eq. 3-11 through alpha/(s+alpha)
    out[3] = al * (-phi1 * phi2 - t12)
    out[4] = al * (-phi2 * phi2 - t22)
    out[5] = al * (uq * phi1 - c1)
    out[6] = al * (uq * phi2 - c2)
    out[7] = lam * (t11 * th1 + t12 * th2 + c1)   # eq. 3-2, linear neurons
    out[8] = lam * (t12 * th1 + t22 * th2 + c2)
    return u


def step(state: FirstOrderState, y: float, v: float) -> float:
    """Advance one sample ``ts_s`` with y and v held (RK4 sub-steps); returns the new control."""
    im = state.image
    h = im.ts_s / im.substeps
    x, k, tmp = state.x, state.k, state.tmp
    if not (math.isfinite(y) and math.isfinite(v)):
        return state.u
    for _ in range(im.substeps):
        derivatives(im, x, y, v, k[0])
        np.multiply(k[0], 0.5 * h, out=tmp); tmp += x
        derivatives(im, tmp, y, v, k[1])
        np.multiply(k[1], 0.5 * h, out=tmp); tmp += x
        derivatives(im, tmp, y, v, k[2])
        np.multiply(k[2], h, out=tmp); tmp += x
        derivatives(im, tmp, y, v, k[3])
        k[1] += k[2]; k[1] *= 2.0; k[0] += k[1]; k[0] += k[3]; k[0] *= h / 6.0
        x += k[0]
    state.u = control(im, x, y, v)
    return state.u
