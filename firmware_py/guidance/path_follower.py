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
All functions work on preallocated arrays and Python floats; nothing is allocated. The double functions take
the sine and cosine as arguments (default :mod:`math`'s; the fx32 build's shell passes the firmware's own,
:mod:`firmware_py.fw_math`); the ``*_f32`` functions are the f32 build's: every operation in float32 (a double
operation rounded with :func:`~firmware_py.fw_math.f32`) with the float32 sine and cosine, operation by
operation as ``firmware_py/c/vehicle.c``'s single-precision instance.
"""
from __future__ import annotations

import math

from ..fw_math import f32, sincos_f32

__all__ = ["error_posture", "commands", "wrap_pi", "error_posture_f32", "commands_f32", "wrap_pi_f32", "hypot_f32",
           "ERR_X", "ERR_Y", "ERR_PSI", "ERR_Z"]

ERR_X, ERR_Y, ERR_PSI, ERR_Z = 0, 1, 2, 3
_TWO_PI = 2.0 * math.pi
_F_PI = f32(math.pi)
_F_TWO_PI = 2.0 * _F_PI          # exact in float32


def wrap_pi(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


def wrap_pi_f32(a: float) -> float:
    """:func:`wrap_pi` in float32 (``veh_wrap_pif``): (a + pi) % 2 pi - pi with Python's % sign rule, fmod exact."""
    a = f32(a + _F_PI)
    if a - a != 0.0:                    # inf, NaN: NaN (fmodf's), never math.fmod's ValueError
        return a - a
    m = math.fmod(a, _F_TWO_PI)
    if m != 0.0:
        if m < 0.0:                     # the divisor is positive: the remainder takes its sign
            m = f32(m + _F_TWO_PI)
    else:
        m = 0.0
    return f32(m - _F_PI)


def hypot_f32(x: float, y: float) -> float:
    """sqrt(x^2 + y^2) in float32 (the f32 build's range: sqrtf of the float sum of squares)."""
    return f32(math.sqrt(f32(f32(x * x) + f32(y * y))))


def error_posture(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0_ft, out, sin=math.sin, cos=math.cos) -> None:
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
    cr, sr = cos(ref_psi), sin(ref_psi)
    dx = ref_x - r0_ft * cr - x
    dy = ref_y - r0_ft * sr - y
    c, s = cos(psi), sin(psi)
    out[ERR_X] = c * dx + s * dy
    out[ERR_Y] = -s * dx + c * dy
    out[ERR_PSI] = wrap_pi(ref_psi - psi)
    out[ERR_Z] = ref_z - z


def error_posture_f32(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0_ft, out, ref_sc=None) -> None:
    """:func:`error_posture` in float32 (arguments float32 values, ``out`` float32); ``ref_sc`` the (sin, cos) of
    ``ref_psi`` when the caller has them already (the same bits: the kernel is deterministic)."""
    sr, cr = sincos_f32(ref_psi) if ref_sc is None else ref_sc
    dx = f32(f32(ref_x - f32(r0_ft * cr)) - x)
    dy = f32(f32(ref_y - f32(r0_ft * sr)) - y)
    s, c = sincos_f32(psi)
    out[ERR_X] = f32(c * dx) + f32(s * dy)          # the store into float32 rounds the last operation
    out[ERR_Y] = f32(-s * dx) + f32(c * dy)
    out[ERR_PSI] = wrap_pi_f32(f32(ref_psi - psi))
    out[ERR_Z] = ref_z - z


def commands(err, u_ref, r_ref, zdot_ref, kx, ky, kpsi, kz, u_min, u_max, r_max, zdot_max, out,
             sin=math.sin, cos=math.cos) -> None:
    """Kanayama commands (eq. 4-8) from the error posture; writes [u_cmd, r_cmd, zdot_cmd] into ``out``.

    Units: u ft/s, r rad/s, z_dot ft/s; gains Kx 1/s, Ky 1/ft^2, K_psi 1/ft, Kz 1/s.
    """
    pe = float(err[ERR_PSI])
    u = u_ref * cos(pe) + kx * float(err[ERR_X])
    r = r_ref + u_ref * (ky * float(err[ERR_Y]) + kpsi * sin(pe))
    zd = zdot_ref + kz * float(err[ERR_Z])
    out[0] = u_min if u < u_min else (u_max if u > u_max else u)
    out[1] = -r_max if r < -r_max else (r_max if r > r_max else r)
    out[2] = -zdot_max if zd < -zdot_max else (zdot_max if zd > zdot_max else zd)


def commands_f32(err, u_ref, r_ref, zdot_ref, kx, ky, kpsi, kz, u_min, u_max, r_max, zdot_max, out) -> None:
    """:func:`commands` in float32 (``err`` and ``out`` float32 arrays, the scalars float32 values)."""
    pe = float(err[ERR_PSI])
    spe, cpe = sincos_f32(pe)
    u = f32(f32(u_ref * cpe) + f32(kx * float(err[ERR_X])))
    r = f32(r_ref + f32(u_ref * f32(f32(ky * float(err[ERR_Y])) + f32(kpsi * spe))))
    zd = f32(zdot_ref + f32(kz * float(err[ERR_Z])))
    out[0] = u_min if u < u_min else (u_max if u > u_max else u)
    out[1] = -r_max if r < -r_max else (r_max if r > r_max else r)
    out[2] = -zdot_max if zd < -zdot_max else (zdot_max if zd > zdot_max else zd)
