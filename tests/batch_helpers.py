"""Shared dispersions for the batched-plant tests: AuvParams, actuator limits and currents drawn per vehicle."""
import dataclasses

import numpy as np

from sim_plant.actuators import ActuatorLimits
from sim_plant.auv import SDV_COEFFICIENTS, nps_auv


def dispersed_params(rng, frac=0.2):
    """nps_auv with every coefficient and the mass properties scaled by 1 + U(-frac, frac)."""
    base = nps_auv()
    f = lambda: 1.0 + rng.uniform(-frac, frac)      # noqa: E731
    coef = {k: v * f() for k, v in SDV_COEFFICIENTS.items()}
    return dataclasses.replace(base, coef=coef, m_slug=base.m_slug * f(), B_lb=base.B_lb * (1 + 0.01 * rng.uniform(-1, 1)),
                               zG_ft=base.zG_ft * f(), xB_ft=0.01 * rng.uniform(-1, 1), Cdy=base.Cdy * f(),
                               Cdz=base.Cdz * f(), Iy=base.Iy * f(), Iz=base.Iz * f())


def dispersed_limits(rng):
    """Actuator limits with a random lag and rate limit (or none)."""
    return ActuatorLimits(surface_max_rad=0.4 * (1 + 0.1 * rng.uniform(-1, 1)),
                          surface_rate_rps=float(rng.choice([np.inf, rng.uniform(0.2, 1.0)])),
                          rpm_rate_rpm_s=float(rng.choice([np.inf, rng.uniform(20, 100)])),
                          surface_tau_s=float(rng.choice([0.0, rng.uniform(0.05, 0.5)])),
                          rpm_tau_s=float(rng.choice([0.0, rng.uniform(0.1, 1.0)])))


def dispersed_current(rng):
    """A horizontal current up to 0.5 ft/s towards a random direction, a small vertical part."""
    s, d = rng.uniform(0, 0.5), rng.uniform(-np.pi, np.pi)
    return (s * np.cos(d), s * np.sin(d), rng.uniform(-0.02, 0.02))
