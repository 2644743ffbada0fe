"""Design-support target ``record``: the f64 reference channel that logs every internal signal.

Used once per scenario to collect the ranges that :func:`firmware_py.design.target_image.build_target_image`
turns into Q formats and volt scales. ``init(image, capacity)`` preallocates ``capacity`` rows per signal;
``step`` copies the signals of each accepted tick into the next row (allocation-free); rows beyond the
capacity are dropped and counted in ``state.log_dropped``. :func:`signals` returns the filled logs.
"""
from __future__ import annotations

import numpy as np

from ..dac import channel as _ch
from .float_channel import SIGNALS, init_dtype

__all__ = ["init", "reset", "step", "signals", "LOGGED"]

FAULT_INPUT = _ch.FAULT_INPUT
FAULT_OUTPUT = _ch.FAULT_OUTPUT
TARGET = "record"
#: logged names: scalars, then arrays (theta_prev is theta before the estimator update of the tick)
LOGGED = ("y", "v", "u_prev", "adapt", "x", "u_raw", "y_model", "w_y", "w_u", "xq_y", "xq_u", "m", "phi",
          "T", "C", "theta_prev", "theta")
#: (log name, state attribute) of the signals copied after an accepted step
_AFTER_STEP = (("x", "x"), ("u_raw", "u_raw"), ("y_model", "y_model"), ("w_y", "w_y"), ("w_u", "w_u"),
               ("xq_y", "xq_y"), ("xq_u", "xq_u"), ("m", "m"), ("phi", "phi"), ("T", "t_used"), ("C", "c_used"),
               ("theta", "theta"))


def init(image, capacity: int = 200_000):
    """Allocate the reference channel and its logs (``capacity`` ticks)."""
    st = init_dtype(image, np.float64)
    st.target = TARGET
    st.capacity = int(capacity)
    shapes = {"w_y": st.w_y.shape, "w_u": st.w_u.shape, "xq_y": st.xq_y.shape, "xq_u": st.xq_u.shape,
              "m": st.m.shape, "phi": st.phi.shape, "T": st.t_used.shape, "C": st.c_used.shape,
              "theta_prev": st.theta.shape, "theta": st.theta.shape}
    st.log = {name: np.zeros((st.capacity,) + shapes.get(name, ()), np.float64) for name in LOGGED}
    st.log_n = 0
    st.log_dropped = 0
    return st


def reset(state) -> None:
    """Reference reset; the logs are kept (a run's ranges include every segment)."""
    _ch.reset(state)
    state.overflow.reset()


def step(state, y, v, adapt=True):
    """Reference step, logging the tick's signals."""
    k = state.log_n
    if k >= state.capacity:
        state.log_dropped += 1
        return _ch.step(state, y, v, adapt)
    lg = state.log
    lg["theta_prev"][k] = state.theta
    lg["u_prev"][k] = state.u
    rej = state.input_rejects
    u = _ch.step(state, y, v, adapt)
    if state.input_rejects != rej:
        return u
    lg["y"][k] = y
    lg["v"][k] = v
    lg["adapt"][k] = 1.0 if adapt else 0.0
    for name, attr in _AFTER_STEP:
        lg[name][k] = getattr(state, attr)
    state.log_n = k + 1
    return u


def signals(state) -> dict:
    """{name: array of the logged ticks} (copies)."""
    n = state.log_n
    return {k: v[:n].copy() for k, v in state.log.items()}


del SIGNALS
