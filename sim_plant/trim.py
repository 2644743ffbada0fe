"""Trim, numerical linearization and the three SISO channel models of the NPS AUV.

Channels (thesis ch. IV.D.2.b): rudder -> course rate psi_dot (rad/s per rad), planes -> depth rate
z_dot (ft/s per rad), shaft RPM -> surge u (ft/s per RPM). By default the rudder and planes channels drive
the stern surfaces alone (``bow="none"``), which is the input the reference identifies with the thesis's
fits; ``bow="opposite"`` drives bow = -stern as the thesis's firmware does.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from .auv import AuvParams, auv_derivatives, trim_rpm
from .integrators import Rk4

__all__ = [
    "trim_rpm",           # defined in sim_plant.auv (AuvPlant starts at trim), re-exported here
    "trim_point",
    "linearize",
    "channel_input_vector",
    "channel_transfer_functions",
    "steady_turn",
    "CHANNELS",
]

CHANNELS = ("course", "depth", "surge")
#: states the dynamics depend on (x, y, z and psi only integrate)
DYN_STATES = (0, 1, 2, 3, 4, 5, 9, 10)


def trim_point(params: AuvParams, speed_fps: float):
    """Straight-and-level trim: (x0 (12,), u0 (5,)) with surfaces 0 and the trim RPM."""
    x0 = np.zeros(12)
    x0[0] = speed_fps
    u0 = np.zeros(5)
    u0[4] = trim_rpm(params, speed_fps)
    return x0, u0


def _outputs(x, xdot):
    """[psi_dot, z_dot, u]: course rate, depth rate, surge."""
    return np.array([xdot[11], xdot[8], x[0]])


def _central_columns(params: AuvParams, x0, u0, wrt_input: bool, rel_step: float):
    """Central differences of (xdot, outputs) with respect to each state (or each input, ``wrt_input``)."""
    v0 = u0 if wrt_input else x0
    J = np.zeros((12, v0.size))
    G = np.zeros((3, v0.size))
    for j in range(v0.size):
        h = rel_step * max(1.0, abs(v0[j]))
        ends = []
        for step in (h, -h):
            v = v0.copy()
            v[j] += step
            x, u = (x0, v) if wrt_input else (v, u0)
            f = auv_derivatives(params, x, u)
            ends.append((f, _outputs(x, f)))
        (fp, yp), (fm, ym) = ends
        J[:, j] = (fp - fm) / (2 * h)
        G[:, j] = (yp - ym) / (2 * h)
    return J, G


def linearize(params: AuvParams, x0, u0, rel_step: float = 1e-6):
    """Central-difference linearization of the full 12-state model.

    Parameters
    ----------
    params : AuvParams
        Vehicle parameters.
    x0 : array_like, shape (12,)
        State to linearize about.
    u0 : array_like, shape (5,)
        Actuator positions to linearize about.
    rel_step : float
        Difference step relative to ``max(1, |value|)`` of each state or input.

    Returns
    -------
    A (12, 12), B (12, 5), C (3, 12), D (3, 5) : ndarray
        Outputs [course rate psi_dot, depth rate z_dot, surge u].
    """
    x0 = np.asarray(x0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    A, C = _central_columns(params, x0, u0, False, rel_step)
    B, D = _central_columns(params, x0, u0, True, rel_step)
    return A, B, C, D


def channel_input_vector(channel: str, bow: str = "none") -> np.ndarray:
    """Input direction (5,) of a channel command: stern surface +1, bow surface 0 or -1, or RPM."""
    if bow not in ("none", "opposite"):
        raise ValueError(f"bow must be 'none' or 'opposite', not {bow!r}")
    b = np.zeros(5)
    if channel == "course":
        b[0] = 1.0
        b[1] = -1.0 if bow == "opposite" else 0.0
    elif channel == "depth":
        b[2] = 1.0
        b[3] = -1.0 if bow == "opposite" else 0.0
    elif channel == "surge":
        b[4] = 1.0
    else:
        raise ValueError(f"channel must be one of {CHANNELS}, not {channel!r}")
    return b


def _minreal(num, den, tol=5e-4):
    """Cancel pole-zero pairs closer than ``tol * max(1, |p|)``.

    The products of inertia and m zG couple the modes weakly, so every channel's 8-state
    transfer function carries the other plane's modes with zeros within ~1e-7..3e-4 of them; those cancel
    here.
    The roll mode of the course channel (its zeros ~1.1e-3 away) is kept.
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    if num.size == 0 or not np.any(num):
        return np.array([0.0]), np.array([1.0])
    k = num[0] / den[0]
    zeros = list(np.roots(num))
    keep_p = []
    for p in np.roots(den):
        dist = [abs(z - p) for z in zeros]
        i = int(np.argmin(dist)) if dist else -1
        if i >= 0 and dist[i] <= tol * max(1.0, abs(p)):
            zeros.pop(i)
        else:
            keep_p.append(p)
    n = k * np.real(np.poly(zeros)) if zeros else np.array([k])
    d = np.real(np.poly(keep_p)) if keep_p else np.array([1.0])
    return np.atleast_1d(n), d


def channel_transfer_functions(params: AuvParams, speed_fps: float = 2.0, bow: str = "none",
                               rel_step: float = 1e-6):
    """The three linear SISO channel models about straight-and-level trim at ``speed_fps``.

    Returns
    -------
    dict
        ``trim_rpm`` and for each of ``course``, ``depth``, ``surge``: ``num``, ``den`` (lists, highest power
        first, denominator monic; the 8-state model with the other plane's weakly coupled modes cancelled, see
        ``_minreal``), ``dc_gain`` (of the whole 8-state model, -C A^-1 B + D), ``poles`` and ``zeros``
        (lists of [re, im]); plus the matrices ``A``, ``B``, ``C``, ``D`` (ndarrays).
    """
    x0, u0 = trim_point(params, speed_fps)
    A, B, C, D = linearize(params, x0, u0, rel_step)
    idx = list(DYN_STATES)
    # x, y, z and psi must not feed back into the dynamic states or the outputs (pure integrators)
    if (np.abs(A[np.ix_(idx, [6, 7, 8, 11])]).max() > 1e-9 * max(1.0, np.abs(A).max())
            or np.abs(C[:, [6, 7, 8, 11]]).max() > 1e-9):
        raise RuntimeError("dynamics depend on x, y, z or psi; cannot reduce")
    Ar = A[np.ix_(idx, idx)]
    Cr = C[:, idx]
    out = {"trim_rpm": float(u0[4]), "A": A, "B": B, "C": C, "D": D}
    for row, ch in enumerate(CHANNELS):
        bvec = channel_input_vector(ch, bow)
        Br = B[idx] @ bvec
        Dr = float(D[row] @ bvec)
        dc = float(Dr - Cr[row] @ np.linalg.solve(Ar, Br))
        num, den = signal.ss2tf(Ar, Br.reshape(-1, 1), Cr[row:row + 1], np.array([[Dr]]))
        num, den = _minreal(num[0], den)
        out[ch] = {
            "num": [float(v) for v in num],
            "den": [float(v) for v in den],
            "dc_gain": dc,
            "poles": [[float(p.real), float(p.imag)] for p in np.roots(den)],
            "zeros": [[float(z.real), float(z.imag)] for z in (np.roots(num) if len(num) > 1 else [])],
        }
    return out


def steady_turn(params: AuvParams, speed_fps: float = 2.0, rudder_rad: float = 0.4, bow: str = "none",
                t_end_s: float = 600.0, h_s: float = 0.05):
    """Nonlinear steady turn: rudder step from trim, RPM held at the trim value, run to steady state.

    Returns
    -------
    dict
        ``turn_rate_rad_s`` (psi_dot at the end), ``u_fps``, ``phi_rad``, ``theta_rad``, ``residual``
        (max |d(nu)/dt| at the end, a steady-state check) and ``trim_rpm``.
    """
    x, u0 = trim_point(params, speed_fps)
    ua = u0 + rudder_rad * channel_input_vector("course", bow)

    def f(t, xx, out):
        return auv_derivatives(params, xx, ua, out)

    rk = Rk4(f, 12)
    nsteps = int(round(t_end_s / h_s))
    for k in range(nsteps):
        rk.step(k * h_s, x, h_s)
    xd = auv_derivatives(params, x, ua)
    return {
        "turn_rate_rad_s": float(xd[11]),
        "u_fps": float(x[0]),
        "phi_rad": float(x[9]),
        "theta_rad": float(x[10]),
        "residual": float(np.abs(xd[:6]).max()),
        "trim_rpm": float(u0[4]),
    }
