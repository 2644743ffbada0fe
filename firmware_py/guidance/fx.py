"""Integer-only guidance of the fx32 build: sine/cosine, angle wrap, range, reference point and Kanayama's path
follower (thesis eq. 4-8, 4-9) on int32 words, the Python mirror of :file:`firmware_py/c/guidance_fx.c` bit for bit.

Words and fractions are those of :mod:`firmware_py.vehicle.fx_formats` (a word ``q`` of fraction ``f`` is
``q * 2**-f``); the arithmetic is :mod:`firmware_py.fx_words`'s: int32 words, int64 products and accumulators
(int32 x int32 products; one int32 x int64 product split in two, :func:`_mul_w64`), rounding to nearest with ties
toward +inf, saturation at the word range. No float in a step function (:func:`segments_q` is mission load).

- :func:`sincos_q`: reduction by the nearest multiple k of pi/2 (pi/2 at 2^-60), Taylor series of sin (to r^11)
  and cos (to r^12) on |r| <= pi/4 with Horner in Q31, the quadrant k mod 4. Measured against :func:`math.sin`/
  :func:`math.cos` of the word's exact value (tests/test_guidance_fx.py, a dense sweep of the whole int32 range
  and hypothesis): <= 1 LSB of F_UNIT (2^-30, 9.3e-10).
- :func:`wrap_pi_q`: exact reduction by 2 pi (2 pi at 2^-60): the word nearest ``a - 2 pi n``, in the word range
  [-PI_W, PI_W) with PI_W = round(pi 2^28) (the half-open [-pi, pi) to half an LSB); inputs beyond +-2^61
  (8.6e9 rad) are clamped first.
- :func:`reference_at_q`: the closed form of :func:`~.reference.reference_at` written as a chord, exact for the
  arc and for the straight line alike: the point moves the chord u dt sinc(h) along the mid heading psi + h,
  h = r dt / 2 (x1 - x0 = u/r (sin(psi + 2h) - sin psi) = u dt sinc(h) cos(psi + h), and the same for y). At
  r dt = 0 this *is* the straight line of ``reference_at``, and it stays well conditioned for tiny r dt, where the
  u/r form would overflow a word; so the double code's 1e-9 threshold has no integer counterpart: the product
  ``r_q * dt_q`` (exact, int64) decides nothing but the sinc's evaluation (series for |h| < 0.75 rad, else
  sin(h)/h by fx_div). Measured against the double ``reference_at`` on the unquantized tables of both thesis
  missions, 0..420 s: positions <= 5.7e-5 ft, heading <= 1.6e-7 rad (the table's rounding and the rate's
  3.7e-9 rad/s over a segment); one segment, any arc: <= 4 LSB of F_POS_FT + 1e-8 |u dt| of the double arc.
- :func:`error_posture_q`: <= 2 LSB of F_POS_FT + 3e-9 (|d| + 2 R0) of the double eq. 4-9; psi_e 1 LSB.
- :func:`commands_q`: each command <= 1/2 LSB of its word + 9.3e-10 (the sine/cosine) times the size of its
  terms, against the double eq. 4-8 on the same words.

Bounds asserted in tests/test_guidance_fx.py. ``out`` buffers: numpy int64 arrays (or lists) of Python ints.
"""
from __future__ import annotations

import math

from ..fx_words import FX_MAX, FX_NAN, fx_div, fx_from_double, fx_isqrt64, fx_rshr, fx_sat
from ..vehicle.fx_formats import (F_ANGLE_RAD, F_DEPTH_FT, F_GAIN, F_POS_FT, F_RATE_RPS, F_SPEED_FPS, F_TIME_S,
                                  F_UNIT)
from .path_follower import wrap_pi

__all__ = ["SEG_FRAC", "PI_W", "sincos_q", "wrap_pi_q", "hypot_q", "segments_q", "reference_at_q",
           "error_posture_q", "commands_q"]

#: fraction of each segment-table column (:data:`~.reference.SEG_COLS`: t, x, y, z, psi, u, r, zdot)
SEG_FRAC = (F_TIME_S, F_POS_FT, F_POS_FT, F_DEPTH_FT, F_ANGLE_RAD, F_SPEED_FPS, F_RATE_RPS, F_SPEED_FPS)

# constants, rounded to nearest from 100 digits of pi (tests/test_guidance_fx.py recomputes them)
_PIO2_60 = 1811004864519280711           # pi/2 2^60 (5 pi/2 2^60 < 2^63: k pi/2 fits for |k| <= 5)
_TWO_OVER_PI_Q30 = 683565276             # 2/pi 2^30
_TWO_PI_60 = 7244019458077122842         # 2 round(pi 2^60) = TWO_PI_HI 2^32 + TWO_PI_LO
_TWO_PI_HI = 1686629713                  # 2 pi 2^28, the integer part (also the word nearest 2 pi)
_TWO_PI_LO = 280256794                   # the next 32 bits of 2 pi 2^28
#: pi as the nearest F_ANGLE_RAD word (843314857 = pi 2^28 + 0.47): wrapped angles lie in [-PI_W, PI_W)
PI_W = 843314857
_A_MAX = 2**61                           # wrap_pi_q's input clamp: n TWO_PI_LO fits int64 beyond it too
_Q31_ONE = 2**31

# Taylor coefficients: sin r = r (1 + z Ps(z)) with Ps in Q33, cos r = 1 + z Pc(z) with Pc in Q32, z = r^2 in
# Q31 (|r| <= pi/4: the first omitted terms r^13/13! and r^14/14! are < 1e-11 there; |Ps| < 1/6, |Pc| <= 1/2)
_SIN_Q33 = (-1431655765, 71582788, -1704352, 23672, -215)          # -1/3!, 1/5!, -1/7!, 1/9!, -1/11!
_COS_Q32 = (-2147483648, 178956971, -5965232, 106522, -1184, 9)    # -1/2!, 1/4!, ..., 1/12!
_S1, _S2, _S3, _S4, _S5 = _SIN_Q33
_C1, _C2, _C3, _C4, _C5, _C6 = _COS_Q32

# shifts between formats (one rounding each: value fractions add in a product)
_S_K = F_ANGLE_RAD + 30                          # a 2/pi: Q58 -> the integer k
_S_R = 29                                        # the reduced argument: Q60 -> Q31
_S_DT_PSI = F_RATE_RPS + F_TIME_S - F_ANGLE_RAD  # r dt (Q41) -> Q28
_S_H_Q31 = F_RATE_RPS + F_TIME_S + 1 - 31        # h = r dt / 2: the integer r_q dt_q is h at Q42 -> Q31
_H_SERIES = 3 << (F_RATE_RPS + F_TIME_S + 1 - 2)  # |h| < 0.75 rad (at Q42): sinc by the series
_S_POS = F_SPEED_FPS + F_TIME_S - F_POS_FT       # v dt (Q38) -> x
_S_DEPTH = F_SPEED_FPS + F_TIME_S - F_DEPTH_FT   # zdot dt (Q38) -> z
_S_U_KX = F_SPEED_FPS + F_UNIT - F_GAIN - F_POS_FT   # kx x_e (Q38) up to u_ref cos (Q54)
_KXE_MAX = 1 << (F_GAIN + F_POS_FT + 8)          # kx x_e clamp: 2^8 = 256 ft/s (twice the speed word's range)
_S_INNER = F_GAIN + F_UNIT - F_GAIN - F_POS_FT   # kpsi sin (Q54) -> Q38 (the inner sum's 1/ft)
_INNER_MAX = 2**62 - 1
_S_R_CMD = F_SPEED_FPS + F_GAIN + F_POS_FT - F_RATE_RPS   # u_ref inner (Q62) -> r
_S_ZD = F_GAIN + F_DEPTH_FT - F_SPEED_FPS        # kz z_e (Q44) -> zdot


def _sin_series(z: int) -> int:
    """z Ps(z) in Q33 for z = r^2 in Q31 (Horner in Q33, one rounding a step): sin r = r (1 + z Ps(z)).
    fx_rshr(v, 31) written out (``(v >> 31) + ((v >> 30) & 1)``): the hot path of every tick."""
    v = _S5 * z
    p = _S4 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _S3 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _S2 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _S1 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    return (v >> 31) + ((v >> 30) & 1)


def sincos_q(a: int) -> tuple:
    """(sin a, cos a) as F_UNIT words of the F_ANGLE_RAD word ``a`` (any int32: |a| <= 8 rad).

    k = round(a 2/pi) (Q58 product), r = a - k pi/2 exactly at Q60 (int64: |k| <= 5), r at Q31 for the series
    (z = r^2 Q31; Horner of Ps in Q33, of Pc in Q32), sin = r + r z Ps(z) summed at Q60 and cos = 1 + z Pc(z) at
    Q62, each rounded once to Q30;
    then the quadrant k mod 4. Error <= 1 LSB of F_UNIT (measured: tests/test_guidance_fx.py); |s|, |c| <= 2^30.
    """
    k = fx_rshr(a * _TWO_OVER_PI_Q30, _S_K)
    r60 = a * 4294967296 - k * _PIO2_60
    r31 = fx_rshr(r60, _S_R)
    v = r31 * r31
    z = (v >> 31) + ((v >> 30) & 1)                               # fx_rshr(v, 31) written out, as below
    s = fx_rshr(r60 + fx_rshr(r31 * _sin_series(z), 4), 30)     # r z Ps(z): Q64 -> Q60
    v = _C6 * z
    p = _C5 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _C4 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _C3 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _C2 + (v >> 31) + ((v >> 30) & 1)
    v = p * z
    p = _C1 + (v >> 31) + ((v >> 30) & 1)
    c = fx_rshr(4611686018427387904 + fx_rshr(p * z, 1), 32)     # 2^62 + z Pc(z) (Q63 -> Q62)
    q = k & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


def _wrap_residue(a: int, n: int) -> int:
    """The word nearest a - n 2 pi (a at F_ANGLE_RAD; 2 pi at Q60 as HI 2^32 + LO)."""
    return a - n * _TWO_PI_HI + fx_rshr(-n * _TWO_PI_LO, 32)


def wrap_pi_q(a: int) -> int:
    """The F_ANGLE_RAD angle ``a`` (an int64 value: a sum of words or larger) wrapped into [-PI_W, PI_W).

    n = floor((a + PI_W) / TWO_PI_HI) (int64 division), then the residue a - n 2 pi with 2 pi at Q60 (exact
    products: |n| < 2^31), corrected by one turn if it lands outside. |a| > 2^61 is clamped first (no wrap-around).
    Against :func:`~.path_follower.wrap_pi`: within 1 LSB (away from the cut at +-pi, where one may give +pi and
    the other -pi).
    """
    if a > _A_MAX:
        a = _A_MAX
    elif a < -_A_MAX:
        a = -_A_MAX
    n = (a + PI_W) // _TWO_PI_HI
    w = _wrap_residue(a, n)
    if w >= PI_W:
        w = _wrap_residue(a, n + 1)
    elif w < -PI_W:
        w = _wrap_residue(a, n - 1)
    return w


def hypot_q(dx: int, dy: int) -> int:
    """sqrt(dx^2 + dy^2) of two words of one fraction, nearest (the exact uint64 sum of squares: fx_isqrt64's
    floor r, then r + 1 when sum >= r^2 + r + 1, i.e. sqrt >= r + 1/2: no tie exists), saturated at FX_MAX."""
    v = dx * dx + dy * dy
    r = fx_isqrt64(v)
    if v - r * r > r:
        r += 1
    return FX_MAX if r > FX_MAX else r


def _mul_w64(w: int, v: int, s: int) -> int:
    """round(w v 2^-s) of an int32 ``w`` and an int64 ``v`` (|v| < 2^62, 31 <= s <= 62), exact: v = vh 2^31 + vl
    (vl in [0, 2^31)), two int32 x int32 products, the high one's bits below 2^(s-31) carried into the low sum."""
    vh = v >> 31
    a = w * vh
    sp = s - 31
    return (a >> sp) + fx_rshr((a & ((1 << sp) - 1)) * _Q31_ONE + w * (v & 0x7FFFFFFF), s)


def segments_q(seg, n_seg: int, out) -> None:
    """Quantize the float64 segment table (:func:`~.reference.build_segments`) into the int32 table ``out``.

    Mission load, not step code. Column j becomes words of fraction ``SEG_FRAC[j]`` (nearest, ties toward +inf),
    headings wrapped into [-pi, pi) first (then into the word range [-PI_W, PI_W)).

    Parameters
    ----------
    seg : numpy.ndarray
        (>= n_seg, 8) float64 table.
    n_seg : int
        Rows to quantize.
    out : numpy.ndarray
        (capacity >= n_seg, 8) int32 table.

    Raises
    ------
    ValueError
        A value that is not finite or does not fit its word (saturates), or ``out`` too small.
    """
    if len(out.shape) != 2 or out.shape[1] != len(SEG_FRAC) or out.shape[0] < n_seg:
        raise ValueError(f"segment table of shape {out.shape} cannot hold {n_seg} rows x {len(SEG_FRAC)} columns")
    for i in range(n_seg):
        for j, f in enumerate(SEG_FRAC):
            v = float(seg[i, j])
            if j == 4 and math.isfinite(v):
                v = wrap_pi(v)
            q = fx_from_double(v, f)
            if q == FX_NAN or abs(q) == FX_MAX:
                raise ValueError(f"segment {i} column {j} = {v!r} does not fit a word of fraction {f} "
                                 f"(|value| < {2.0 ** (31 - f):g})")
            out[i, j] = wrap_pi_q(q) if j == 4 else q


def _sinc_q31(rdt: int) -> int:
    """sinc(h) = sin(h) / h at Q31 (int64: 1 is 2^31) of h = r dt / 2 given as the exact product r_q dt_q (h at
    Q42). |h| < 0.75 rad: 1 + z Ps(z) (the sine's series, z = h^2 in Q31); else sin(wrap h) / h with fx_div."""
    if -_H_SERIES < rdt < _H_SERIES:
        h = fx_rshr(rdt, _S_H_Q31)
        return _Q31_ONE + fx_rshr(_sin_series(fx_rshr(h * h, 31)), 2)
    h = fx_rshr(rdt, _S_DT_PSI + 1)              # h at F_ANGLE_RAD (|h| >= 0.75 rad: never 0)
    s, _ = sincos_q(wrap_pi_q(h))
    return fx_div(s * 2**(31 + F_ANGLE_RAD - F_UNIT), h)


def reference_at_q(seg_q, n_seg: int, t_q: int, out) -> int:
    """Reference posture and rates at the mission time word ``t_q`` (F_TIME_S), :func:`~.reference.reference_at`
    on words (step code).

    The segment i with the last start <= t (before the first: wait at its start, u = r = zdot = 0); dt = t - t_i
    (clamped to a word); r dt = r_q dt_q exact (Q41); heading psi_i + r dt wrapped; the chord
    (x, y) = (x_i, y_i) + dt u sinc(h) (cos, sin)(psi_i + h), h = r dt / 2: sinc times cos/sin rounded to Q30,
    times u rounded to F_SPEED_FPS (a velocity, |.| <= |u|), times dt at Q38, plus x_i in int64, rounded once to
    F_POS_FT and saturated; z = z_i + zdot dt likewise (F_DEPTH_FT).

    Parameters
    ----------
    seg_q : numpy.ndarray
        (capacity >= n_seg, 8) int32 table from :func:`segments_q`.
    n_seg : int
        Rows in use (>= 1).
    t_q : int
        Mission time word (F_TIME_S).
    out : numpy.ndarray
        (7,) int64 (or a list) receives [x F_POS_FT, y F_POS_FT, z F_DEPTH_FT, psi F_ANGLE_RAD in [-PI_W, PI_W),
        u F_SPEED_FPS, r F_RATE_RPS, zdot F_SPEED_FPS].

    Returns
    -------
    int
        Index of the active segment.
    """
    i = 0
    while i + 1 < n_seg and t_q >= int(seg_q[i + 1, 0]):
        i += 1
    dt = t_q - int(seg_q[i, 0])
    u, r, zd = int(seg_q[i, 5]), int(seg_q[i, 6]), int(seg_q[i, 7])
    if dt < 0:                      # before the mission's first time: wait at the start
        dt, u, r, zd = 0, 0, 0, 0
    elif dt > FX_MAX:
        dt = FX_MAX
    psi = int(seg_q[i, 4])
    rdt = r * dt                    # Q41, exact: |r| < 2^31, 0 <= dt < 2^31
    out[3] = wrap_pi_q(psi + fx_rshr(rdt, _S_DT_PSI))
    sm, cm = sincos_q(wrap_pi_q(psi + fx_rshr(rdt, _S_DT_PSI + 1)))
    sinc = _sinc_q31(rdt)
    vx = fx_sat(fx_rshr(u * fx_rshr(sinc * cm, 31), F_UNIT))       # F_SPEED_FPS
    vy = fx_sat(fx_rshr(u * fx_rshr(sinc * sm, 31), F_UNIT))
    out[0] = fx_sat(int(seg_q[i, 1]) + fx_rshr(vx * dt, _S_POS))
    out[1] = fx_sat(int(seg_q[i, 2]) + fx_rshr(vy * dt, _S_POS))
    out[2] = fx_sat(int(seg_q[i, 3]) + fx_rshr(zd * dt, _S_DEPTH))
    out[4] = u
    out[5] = r
    out[6] = zd
    return i


def error_posture_q(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0, out) -> None:
    """Error posture (eq. 4-9) on words: x, y, ref_x, ref_y, r0 F_POS_FT; z, ref_z F_DEPTH_FT; angles F_ANGLE_RAD.

    d = ref - R0 (cos, sin)(ref_psi) - position (the R0 term rounded once, d saturated to a word), rotated by
    psi: c dx + s dy summed at Q44 and rounded once; ``out`` (4,) receives [x_e, y_e (F_POS_FT), psi_e
    (F_ANGLE_RAD, wrapped), z_e (F_DEPTH_FT)], saturated.
    """
    sr, cr = sincos_q(ref_psi)
    dx = fx_sat(ref_x - x - fx_rshr(r0 * cr, F_UNIT))
    dy = fx_sat(ref_y - y - fx_rshr(r0 * sr, F_UNIT))
    s, c = sincos_q(psi)
    out[0] = fx_sat(fx_rshr(c * dx + s * dy, F_UNIT))
    out[1] = fx_sat(fx_rshr(c * dy - s * dx, F_UNIT))
    out[2] = wrap_pi_q(ref_psi - psi)
    out[3] = fx_sat(ref_z - z)


def commands_q(err, u_ref, r_ref, zdot_ref, kx, ky, kpsi, kz, u_min, u_max, r_max, zdot_max, out) -> None:
    """Kanayama commands (eq. 4-8) on words; ``out`` (3,) receives [u_cmd, r_cmd, zdot_cmd].

    ``err`` the error posture words of :func:`error_posture_q`; u_ref, zdot_ref, u_min, u_max, zdot_max
    F_SPEED_FPS; r_ref, r_max F_RATE_RPS; the gains F_GAIN. Each command is one exact int64 sum rounded once:
    u = u_ref cos(psi_e) + Kx x_e at Q54 (Kx x_e clamped at 256 ft/s first: beyond the speed word either way);
    r = r_ref + u_ref (Ky y_e + K_psi sin(psi_e)) with the inner sum at Q38 (the K_psi term rounded once), the
    product with u_ref exact; zdot = zdot_ref + Kz z_e. Saturated to a word, then limited as
    :func:`~.path_follower.commands` (u to [u_min, u_max], r to +-r_max, zdot to +-zdot_max).
    """
    spe, cpe = sincos_q(int(err[2]))
    kxe = kx * int(err[0])
    if kxe > _KXE_MAX:
        kxe = _KXE_MAX
    elif kxe < -_KXE_MAX:
        kxe = -_KXE_MAX
    u = fx_sat(fx_rshr(u_ref * cpe + kxe * (1 << _S_U_KX), F_UNIT))
    inner = ky * int(err[1]) + fx_rshr(kpsi * spe, _S_INNER)
    if inner > _INNER_MAX:
        inner = _INNER_MAX
    elif inner < -_INNER_MAX:
        inner = -_INNER_MAX
    r = fx_sat(r_ref + _mul_w64(u_ref, inner, _S_R_CMD))
    zd = fx_sat(zdot_ref + fx_rshr(kz * int(err[3]), _S_ZD))
    out[0] = u_min if u < u_min else (u_max if u > u_max else u)
    out[1] = -r_max if r < -r_max else (r_max if r > r_max else r)
    out[2] = -zdot_max if zd < -zdot_max else (zdot_max if zd > zdot_max else zd)
