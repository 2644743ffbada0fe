"""3-D extension of Kanayama's path follower (thesis ch. IV.D.2.a, eq. 4-8, 4-9, 4-12, 4-13), step code.

Error posture (eq. 4-9): the position error of the vehicle to the *following point*, rotated into the
body's horizontal frame, the heading error and the depth error::

    [x_e, y_e] = R(psi) [x_f - x, y_f - y],   psi_e = wrap(psi_ref - psi),   z_e = z_ref - z

where the following point is ``R0`` behind the reference point along the reference heading,
(x_f, y_f) = (x_ref, y_ref) - R0 (cos psi_ref, sin psi_ref) (ch. IV.D.4 look-ahead; R0 = 0: the point itself,
as AUVPATH1.M's ``xyfollow``).

Commands (eq. 4-8)::

    u_cmd    = u_ref cos(psi_e) + Kx x_e                    limited to [u_min, u_max] (thesis [0, 5] ft/s)
    r_cmd    = r_ref + u_ref (Ky y_e + K_psi sin(psi_e))    limited to +-r_max
    zdot_cmd = zdot_ref + Kz z_e                            limited to +-zdot_max

Small heading errors give y'' + K_psi u_ref y' + Ky u_ref^2 y = 0 (eq. 4-12), critically damped for
K_psi = 2 sqrt(Ky) (eq. 4-13). Axes: x north, y east, z down (ft), psi from x toward y (rad).
All functions work on preallocated arrays and Python floats; nothing is allocated.
"""
from __future__ import annotations

import math

__all__ = ["error_posture", "commands", "wrap_pi", "ERR_X", "ERR_Y", "ERR_PSI", "ERR_Z"]

ERR_X, ERR_Y, ERR_PSI, ERR_Z = 0, 1, 2, 3
_TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


def error_posture(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0_ft, out) -> None:
    """Error posture (eq. 4-9) of the vehicle against the point ``r0_ft`` behind the reference point.

    Parameters
    ----------
    x, y, z, psi : float
        Vehicle position (ft) and heading (rad).
    ref_x, ref_y, ref_z, ref_psi : float
        Reference point position (ft) and heading (rad).
    r0_ft : float
        Following range R0 (ft, >= 0).
    out : numpy.ndarray
        (4,) receives [x_e, y_e, psi_e, z_e] (ft, ft, rad, ft).
    """
    cr, sr = math.cos(ref_psi), math.sin(ref_psi)
    dx = ref_x - r0_ft * cr - x
    dy = ref_y - r0_ft * sr - y
    c, s = math.cos(psi), math.sin(psi)
    out[ERR_X] = c * dx + s * dy
    out[ERR_Y] = -s * dx + c * dy
    out[ERR_PSI] = wrap_pi(ref_psi - psi)
    out[ERR_Z] = ref_z - z


def commands(err, u_ref, r_ref, zdot_ref, kx, ky, kpsi, kz, u_min, u_max, r_max, zdot_max, out) -> None:
    """Kanayama commands (eq. 4-8) from the error posture; writes [u_cmd, r_cmd, zdot_cmd] into ``out``.

    Units: u ft/s, r rad/s, z_dot ft/s; gains Kx 1/s, Ky 1/ft^2, K_psi 1/ft, Kz 1/s.
    """
    pe = float(err[ERR_PSI])
    u = u_ref * math.cos(pe) + kx * float(err[ERR_X])
    r = r_ref + u_ref * (ky * float(err[ERR_Y]) + kpsi * math.sin(pe))
    zd = zdot_ref + kz * float(err[ERR_Z])
    out[0] = u_min if u < u_min else (u_max if u > u_max else u)
    out[1] = -r_max if r < -r_max else (r_max if r > r_max else r)
    out[2] = -zdot_max if zd < -zdot_max else (zdot_max if zd > zdot_max else zd)
