"""The integer-only vehicle shell of the fx32 build ("fx"): :func:`step_q`, operation by operation as
``firmware_py/c/vehicle_fx32.c``.

Same logic, in the same order, as :func:`firmware_py.vehicle.control.step` (read its docstring: sensor check,
watchdog, modes, depth rate eq. 4-11, reference point, error posture eq. 4-9, Kanayama commands eq. 4-8, the
three channels, bow = -stern, output guard, telemetry), with every value an int32 word of a static fraction
(:mod:`.fx_formats`) and every operation one of :mod:`firmware_py.fx_words` (int32 words, int64 products and
accumulators, one rounding each: nearest, ties toward +inf; saturation at +-(2^31 - 1)). Python ints emulate
the C exactly; the step has no float.

- **Boundary.** Sensors in: words in ``SENSOR_FRAC`` (FX_NAN marks a non-finite value: SENSOR_NONFINITE).
  Actuators out: words in ``ACTUATOR_FRAC``. Telemetry: ``state.telemetry_q[i]`` with the fraction
  ``state.tel_frac[i]`` (the shell's rows static, the channels' rows their own word formats, 0 for counts and
  enums; counts saturate at the word).
- **Time.** ``t = ticks Ts`` from the int64 constant Ts in Q40 (``F_TS_HI``), one rounding to ``F_TIME_S``: the
  mission clock does not drift (nothing accumulates a rounded Ts). The time since the last accepted frame of
  the per-tick bounds is ``n Ts`` in ``F_DT_S`` (saturated at 128 s: after a longer loss the bounds stop
  growing).
- **Depth rate** by difference (eq. 4-11): ``dz / (n Ts)`` by one int64 division, the numerator shifted as far as
  int64 allows (at most 2^40: ``F_DEPTH_FT`` + 36 fraction bits of n Ts in the denominator) so that one tick's
  difference keeps full resolution; the same value is checked against ``SNS_ZDOT_MAX`` and fed to the depth
  channel.
- **Guidance:** :mod:`firmware_py.guidance.fx` (reference point, error posture, commands, wrap, hypot).
- **Channels:** the word entries ``step_q`` / ``set_u_q`` of the channel module (:mod:`firmware_py.targets.fixed`,
  or the C channel through :mod:`firmware_py.targets.c_channel`): course psi_dot (``F_RATE_RPS``) <- rudders
  (``F_SURFACE_RAD``), depth z_dot (``F_SPEED_FPS``) <- planes, surge u (``F_SPEED_FPS``) <- shaft in channel
  units (``F_SURGE_U``), times ``SPD_U_UNIT`` (``F_RPM``) to RPM.

The state's words are set by :func:`setup` (init: buffers), the parameter pick-up
(:func:`firmware_py.vehicle.firmware.pull_params` -> :func:`pull_words`) and :func:`reset_q`.
"""
from __future__ import annotations

import math

import numpy as np

from ..dac.channel import FAULT_OUTPUT
from ..fx_words import FX_MAX, FX_NAN, fx_div, fx_from_double, fx_mul, fx_rescale, fx_rshr, fx_sat
from ..guidance import fx as gfx
from .fx_formats import (ACTUATOR_FRAC, F_ANGLE_RAD, F_DEPTH_FT, F_DT_S, F_GAIN, F_POS_FT, F_RATE_RPS, F_RPM,
                         F_SPEED_FPS, F_SURFACE_RAD, F_SURGE_U, F_TIME_S, F_TS_HI, SENSOR_FRAC)
from .layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, Fault, Mode
from .mission import KIND_WAYPOINTS

__all__ = ["setup", "pull_words", "reset_q", "step_q", "safe_outputs_q", "time_q", "host_angle", "HOST_ANGLES",
           "TEL_FRAC_STATIC"]

_F_LOSS, _F_STALE, _F_NONFINITE, _F_RANGE, _F_CHANNEL, _F_JUMP = (
    int(Fault.SENSOR_LOSS), int(Fault.SENSOR_STALE), int(Fault.SENSOR_NONFINITE), int(Fault.SENSOR_RANGE),
    int(Fault.CHANNEL), int(Fault.SENSOR_JUMP))
_NOT_LOSS = ~_F_LOSS
_BOOT, _STANDBY, _MISSION, _FAILSAFE = int(Mode.BOOT), int(Mode.STANDBY), int(Mode.MISSION), int(Mode.FAILSAFE)
_MODE_OF = {int(m): m for m in Mode}
_N_SENS, _N_ACT, _N_TEL = len(SENSOR_FIELDS), len(ACTUATOR_FIELDS), len(TELEMETRY_FIELDS)
_T = {n: i for i, n in enumerate(TELEMETRY_FIELDS)}
_CH0 = _T["crs_h1"]
_CH_STRIDE = _T["dep_h1"] - _T["crs_h1"]
_ACT0 = _T["act_stern_rudder_rad"]
_S = {n: i for i, n in enumerate(SENSOR_FIELDS)}
_SX, _SY, _SZ, _SPSI, _SU, _SZDOT, _SPSIDOT = (_S["x_ft"], _S["y_ft"], _S["z_ft"], _S["psi_rad"], _S["u_fps"],
                                               _S["zdot_fps"], _S["psidot_rps"])
#: sensor indices of the Euler angles, which the host boundary wraps as the wire's transmitter does
HOST_ANGLES = (_S["phi_rad"], _S["theta_rad"], _S["psi_rad"])
#: the float shells' sanity bound on an angle (rad): a larger one is not wrapped (it stays out of range)
_HOST_WRAP_MAX_RAD = 1e4
_TWO_PI = 2.0 * math.pi


def host_angle(x: float) -> float:
    """An Euler angle as the fx32 build receives it (host boundary, not step code): wrapped into [-pi, pi] with
    ``math.remainder`` (exact), as the CAN transmitter wraps it (``hil_bridge/can/codec.py``), so that an unwrapped
    in-process heading fits its word (``F_ANGLE_RAD``: |a| < 8 rad); beyond 1e4 rad (the float shells' sanity
    bound) and non-finite values are returned as they are (out of range, non-finite)."""
    return math.remainder(x, _TWO_PI) if abs(x) <= _HOST_WRAP_MAX_RAD else x


#: the channels' input (y, v) and output fractions: course, depth, surge
_CH_F = ((F_RATE_RPS, F_SURFACE_RAD), (F_SPEED_FPS, F_SURFACE_RAD), (F_SPEED_FPS, F_SURGE_U))
#: the depth-rate numerator's largest left shift (eq. 4-11): dz 2^s / (n Ts in Q(s + F_DEPTH_FT - F_SPEED_FPS))
_ZD_SHIFT = 40


def _static_frac() -> list:
    f = [0] * _N_TEL
    for name, v in (("t_s", F_TIME_S), ("mission_t_s", F_TIME_S), ("x_ft", F_POS_FT), ("y_ft", F_POS_FT),
                    ("z_ft", F_DEPTH_FT), ("psi_rad", F_ANGLE_RAD), ("u_fps", F_SPEED_FPS), ("ref_x_ft", F_POS_FT),
                    ("ref_y_ft", F_POS_FT), ("ref_z_ft", F_DEPTH_FT), ("ref_psi_rad", F_ANGLE_RAD),
                    ("ref_u_fps", F_SPEED_FPS), ("ref_r_rps", F_RATE_RPS), ("ref_zdot_fps", F_SPEED_FPS),
                    ("err_x_ft", F_POS_FT), ("err_y_ft", F_POS_FT), ("err_psi_rad", F_ANGLE_RAD),
                    ("err_z_ft", F_DEPTH_FT), ("range_ft", F_POS_FT), ("u_cmd_fps", F_SPEED_FPS),
                    ("r_cmd_rps", F_RATE_RPS), ("zdot_cmd_fps", F_SPEED_FPS)):
        f[_T[name]] = v
    for k, (fy, _) in enumerate(_CH_F):
        f[_CH0 + k * _CH_STRIDE + 3] = fy                      # the channel's measured output y
        f[_CH0 + k * _CH_STRIDE + 6] = F_RPM if k == 2 else F_SURFACE_RAD    # u_raw (surge: RPM)
    for i, fa in enumerate(ACTUATOR_FRAC):
        f[_ACT0 + i] = fa
    return f


#: the telemetry fractions that do not depend on the channel images (theta, y_model, track_err: the channels')
TEL_FRAC_STATIC = tuple(_static_frac())


def setup(st) -> None:
    """The fx shell's word buffers (init only): Python lists of ints, the segment table an int32 array."""
    st.ts_q40 = int(round(st.ts * (1 << F_TS_HI)))
    st.sens_q = [0] * _N_SENS
    st._sens_in_q = [0] * _N_SENS         # the host boundary's quantized frame (control.step)
    st.ref_q = [0] * 7
    st.err_q = [0] * 4
    st.cmd_q = [0] * 3
    st.out_q = [0] * _N_ACT
    st.act_q = [0] * _N_ACT
    st.telemetry_q = [0] * _N_TEL
    st.tel_frac = list(TEL_FRAC_STATIC)
    st.sns_lim_q = [0] * _N_SENS
    st.sns_jrate_q = [0] * _N_SENS
    st.sns_jtol_q = [0] * _N_SENS
    st.seg_q = np.zeros((st.seg.shape[0], st.seg.shape[1]), dtype=np.int32)


def load_segments_q(st, segments) -> None:
    """The mission's segment table as words (mission load: may raise ValueError when a value does not fit)."""
    st.seg_q[...] = 0
    gfx.segments_q(segments, segments.shape[0], st.seg_q)


def _word(name: str, x: float, f: int) -> int:
    """A parameter as a word of fraction f; ValueError naming it when it does not fit (application layer)."""
    q = fx_from_double(float(x), f)
    if q == FX_NAN or abs(q) >= FX_MAX:
        raise ValueError(f"parameter {name} = {x!r} does not fit the fx32 word of fraction {f} "
                         f"(|value| < {2.0 ** (31 - f):g})")
    return q


def _limit(x: float, f: int) -> int:
    """A plausibility limit as a word, at most FX_MAX - 1: a value beyond the word range (the boundary saturated it
    to +-FX_MAX) fails every limit (e.g. |psi| >= 8 rad: SENSOR_RANGE, where the float shells' bound is 1e4 rad)."""
    q = fx_from_double(float(x), f)
    return FX_MAX - 1 if q > FX_MAX - 1 else q


def pull_words(st, g) -> None:
    """The parameter pick-up into words (application layer: may allocate). ``g(name)`` is the live value."""
    st.kx_q, st.ky_q = _word("PF_KX", g("PF_KX"), F_GAIN), _word("PF_KY", g("PF_KY"), F_GAIN)
    st.kpsi_q, st.kz_q = _word("PF_KPSI", g("PF_KPSI"), F_GAIN), _word("PF_KZ", g("PF_KZ"), F_GAIN)
    st.r0_q = _word("PF_R0", g("PF_R0"), F_POS_FT)
    st.u_cmd_min_q = _word("PF_U_MIN", g("PF_U_MIN"), F_SPEED_FPS)
    st.u_cmd_max_q = _word("PF_U_MAX", g("PF_U_MAX"), F_SPEED_FPS)
    st.r_cmd_max_q = _word("PF_R_MAX", g("PF_R_MAX"), F_RATE_RPS)
    st.zdot_cmd_max_q = _word("PF_ZDOT_MAX", g("PF_ZDOT_MAX"), F_SPEED_FPS)
    st.surf_max_q = _word("ACT_SURF_MAX", g("ACT_SURF_MAX"), F_SURFACE_RAD)
    st.rpm_min_q = _word("ACT_RPM_MIN", g("ACT_RPM_MIN"), F_RPM)
    st.rpm_max_q = _word("ACT_RPM_MAX", g("ACT_RPM_MAX"), F_RPM)
    st.spd_unit_q = _word("SPD_U_UNIT", st.spd_unit, F_RPM)
    st.adp_min_speed_q = _word("ADP_MIN_SPEED", g("ADP_MIN_SPEED"), F_SPEED_FPS)
    spd, rate, pos = g("SNS_SPEED_MAX"), g("SNS_RATE_MAX"), g("SNS_POS_MAX")
    tilt, zdot = g("SNS_TILT_MAX"), g("SNS_ZDOT_MAX")
    st.sns_zmin_q, st.sns_zmax_q = _limit(g("SNS_DEPTH_MIN"), F_DEPTH_FT), _limit(g("SNS_DEPTH_MAX"), F_DEPTH_FT)
    st.sns_zdot_q = _limit(zdot, F_SPEED_FPS)
    # |sensor| limits in SENSOR_FIELDS order (depth: its window; psi: every unsaturated word, |psi| < 8 rad)
    lims = (spd,) * 3 + (rate,) * 3 + (pos,) * 2 + (1e300,) + (tilt,) * 2 + (1e300, zdot, rate)
    acc, angacc = g("SNS_ACC_MAX"), g("SNS_ANGACC_MAX")
    vtol, rtol, ptol, atol = g("SNS_VEL_TOL"), g("SNS_RATE_TOL"), g("SNS_POS_TOL"), g("SNS_ATT_TOL")
    # per-tick bounds: rate (the sensor's unit per second, its word's fraction) and tolerance; depth: none
    jr = (acc,) * 3 + (angacc,) * 3 + (spd,) * 2 + (0.0,) + (rate,) * 3 + (acc, angacc)
    jt = (vtol,) * 3 + (rtol,) * 3 + (ptol,) * 2 + (0.0,) + (atol,) * 3 + (vtol, rtol)
    for i, f in enumerate(SENSOR_FRAC):
        st.sns_lim_q[i] = _limit(lims[i], f)
        st.sns_jrate_q[i] = _limit(jr[i], f)
        st.sns_jtol_q[i] = _limit(jt[i], f)


def time_q(st, ticks: int) -> int:
    """``ticks Ts`` as a word of F_TIME_S: one rounding of the exact int64 product with Ts in Q40 (no drift)."""
    return fx_sat(fx_rshr(ticks * st.ts_q40, F_TS_HI - F_TIME_S))


def _dt_q(st, n: int) -> int:
    """``n Ts`` (s) in F_DT_S, saturated (n < 2^22 keeps n Ts_Q40 in int64: n is capped by the caller)."""
    return fx_sat(fx_rshr(n * st.ts_q40, F_TS_HI - F_DT_S))


def _zdot_q(st, dz: int, n: int) -> int:
    """Depth rate by difference (eq. 4-11): ``dz / (n Ts)``, dz an int64 difference of F_DEPTH_FT words (|dz| <
    2^32), n >= 1 ticks (capped at 2^22); a word of F_SPEED_FPS, saturated. The numerator is shifted left by
    s = min(40, 59 - bitlen|dz|) (|dz 2^s| < 2^59: fx_div's bound) and n Ts rounded to the matching fraction
    s + F_DEPTH_FT - F_SPEED_FPS (22..36)."""
    s = _ZD_SHIFT
    b = abs(dz).bit_length()
    if b > 59 - s:
        s = 59 - b
    den = fx_rshr(n * st.ts_q40, F_TS_HI - (s + F_DEPTH_FT - F_SPEED_FPS))
    return fx_sat(fx_div(dz << s, den))


def _age(st) -> int:
    n = st.z_age + 1
    return n if n < (1 << 22) else (1 << 22)       # n Ts_Q40 < 2^63; 2^22 ticks = 2.9 h at 400 Hz


def _check_sensors_q(st, s) -> int:
    """0 if the word frame is usable, else the fault bit (non-finite, out of range, or a jump)."""
    lim = st.sns_lim_q
    z = s[_SZ]
    ok = st.sns_zmin_q <= z <= st.sns_zmax_q
    for i in range(_N_SENS):
        if abs(s[i]) > lim[i]:                     # FX_NAN (|.| = 2^31) fails every limit
            ok = False
    if not ok:
        for i in range(_N_SENS):
            if s[i] == FX_NAN:
                return _F_NONFINITE
        return _F_RANGE
    if not st.have_z:
        return 0              # the first frame since boot/reset: accepted as the new reference
    n = _age(st)
    if abs(_zdot_q(st, z - st.z_prev_q, n)) > st.sns_zdot_q:     # depth rate by difference (eq. 4-11)
        return _F_JUMP
    dt = _dt_q(st, n)
    r = st.sens_q
    jr, jt = st.sns_jrate_q, st.sns_jtol_q
    for i in range(_N_SENS):
        if i == _SZ:
            continue                               # depth: its difference rate above
        d = s[i] - r[i]
        if i == _SPSI:
            d = gfx.wrap_pi_q(d)                   # heading: the short way round
        if abs(d) > fx_rshr(jr[i] * dt, F_DT_S) + jt[i]:     # bound = rate dt + tolerance (int64)
            return _F_JUMP
    return 0


def safe_outputs_q(st) -> None:
    o = st.out_q
    o[0] = 0
    o[1] = 0
    o[2] = 0
    o[3] = 0
    o[4] = st.rpm_min_q


def reset_q(st) -> None:
    """The word state's part of :func:`firmware_py.vehicle.control.reset` (after the scalar reset values)."""
    st.z_prev_q = 0
    st.y_crs_q = st.y_dep_q = st.y_spd_q = 0
    for a in (st.ref_q, st.err_q, st.cmd_q, st.sens_q, st.act_q, st.telemetry_q):
        for i in range(len(a)):
            a[i] = 0
    safe_outputs_q(st)
    _telemetry_q(st, st.out_q)


def _track_q(chm, c, y: int, f_y: int, u: int, f_u: int) -> None:
    # channel follows the plant with frozen theta while its output is not applied (bumpless transfer)
    chm.step_q(c, y, f_y, y, f_y, False, f_u)
    chm.set_u_q(c, u, f_u)


def step_q(state, sensors_q, fresh: bool, actuators_q) -> None:
    """One fixed firmware step on words (the configuration as the last parameter pick-up left it).

    Parameters
    ----------
    state : VehicleState
        An "fx" state.
    sensors_q : sequence of int
        (14,) words in ``SENSOR_FRAC`` (ignored when ``fresh`` is False); FX_NAN: non-finite.
    fresh : bool
        False: no new sensor frame arrived this tick.
    actuators_q : mutable sequence of int
        (5,) receives the words in ``ACTUATOR_FRAC``; always within the actuator limits.
    """
    st = state
    usable = False
    if fresh:
        bad = _check_sensors_q(st, sensors_q)
        if bad:
            st.input_rejects += 1
            st.faults_latched |= bad
        else:
            usable = True
    else:
        st.stale_ticks += 1
        st.faults_latched |= _F_STALE
    s = st.sens_q
    if usable:
        for i in range(_N_SENS):
            s[i] = sensors_q[i]
        st.bad_ticks = 0
        st.good_ticks += 1
    else:
        st.bad_ticks += 1
        st.good_ticks = 0
    if st.mode != _BOOT:
        if st.bad_ticks >= st.wd_stale and not (st.faults_active & _F_LOSS):
            st.faults_active |= _F_LOSS
            st.faults_latched |= _F_LOSS
            st.watchdog_trips += 1
        elif (st.faults_active & _F_LOSS) and st.good_ticks >= st.wd_recov:
            st.faults_active &= _NOT_LOSS
    # depth rate by difference (eq. 4-11) from the last two usable frames
    zdot_diff = 0
    if usable:
        z = s[_SZ]
        zdot_diff = _zdot_q(st, z - st.z_prev_q, _age(st)) if st.have_z else s[_SZDOT]
        st.have_z = True
        st.z_prev_q = z
        st.z_age = 0
    elif st.have_z:
        st.z_age += 1
    # --- mode manager ---
    mode = int(st.mode)
    if mode == _BOOT:
        if usable:
            mode = _STANDBY
    elif st.faults_active:
        if mode != _FAILSAFE:
            st.failsafe_from_mission = mode == _MISSION
            mode = _FAILSAFE
    elif mode == _FAILSAFE:
        if st.wd_resume and st.armed and st.failsafe_from_mission and st.mission_clock:
            mode = _MISSION
        else:
            mode = _STANDBY
            st.mission_clock = False
        st.failsafe_from_mission = False
    st.mode = _MODE_OF[mode]
    # --- outputs ---
    y_crs = s[_SPSIDOT]
    y_dep = zdot_diff if st.zdot_mode == 1 else s[_SZDOT]
    y_spd = s[_SU]
    ref = st.ref_q
    if st.mission_clock:
        st.mission_index = gfx.reference_at_q(st.seg_q, st.n_seg, time_q(st, st.mission_ticks), ref)
    st.adapting = False
    chm = st.chm
    o = st.out_q
    if mode == _MISSION:
        if usable:
            err, cmd = st.err_q, st.cmd_q
            gfx.error_posture_q(s[_SX], s[_SY], s[_SZ], s[_SPSI], ref[0], ref[1], ref[2], ref[3], st.r0_q, err)
            gfx.commands_q(err, ref[4], ref[5], ref[6], st.kx_q, st.ky_q, st.kpsi_q, st.kz_q, st.u_cmd_min_q,
                           st.u_cmd_max_q, st.r_cmd_max_q, st.zdot_cmd_max_q, cmd)
            adapt = y_spd >= st.adp_min_speed_q
            st.adapting = adapt
            uc = chm.step_q(st.crs, y_crs, F_RATE_RPS, cmd[1], F_RATE_RPS, adapt, F_SURFACE_RAD)
            ud = chm.step_q(st.dep, y_dep, F_SPEED_FPS, cmd[2], F_SPEED_FPS, adapt, F_SURFACE_RAD)
            us = chm.step_q(st.spd, y_spd, F_SPEED_FPS, cmd[0], F_SPEED_FPS, adapt, F_SURGE_U)
            us = fx_mul(us, st.spd_unit_q, F_SURGE_U)       # channel units -> RPM (F_RPM)
            if (st.crs.faults | st.dep.faults | st.spd.faults) & FAULT_OUTPUT:
                st.faults_active |= _F_CHANNEL
                st.faults_latched |= _F_CHANNEL
            o[0] = uc
            o[1] = -uc                 # symmetric saturation: the negation of a word is a word
            o[2] = ud
            o[3] = -ud
            o[4] = us
        # else: hold the last outputs until the watchdog decides
    else:
        safe_outputs_q(st)
        if usable:
            _track_q(chm, st.crs, y_crs, F_RATE_RPS, 0, F_SURFACE_RAD)
            _track_q(chm, st.dep, y_dep, F_SPEED_FPS, 0, F_SURFACE_RAD)
            # the applied shaft speed in channel units: RPM / SPD_U_UNIT (int64 division, nearest)
            u_ch = fx_sat(fx_div(o[4] << F_SURGE_U, st.spd_unit_q)) if st.spd_unit_q > 0 else 0
            _track_q(chm, st.spd, y_spd, F_SPEED_FPS, u_ch, F_SURGE_U)
    # final output guard: within limits, whatever happened above (FX_NAN: the safe value)
    lim = st.surf_max_q
    for i in range(4):
        v = o[i]
        if v == FX_NAN:
            v = 0
        actuators_q[i] = -lim if v < -lim else (lim if v > lim else v)
    v = o[4]
    if v == FX_NAN:
        v = st.rpm_min_q
    actuators_q[4] = st.rpm_min_q if v < st.rpm_min_q else (st.rpm_max_q if v > st.rpm_max_q else v)
    st.y_crs_q, st.y_dep_q, st.y_spd_q = y_crs, y_dep, y_spd
    _telemetry_q(st, actuators_q)
    if st.mission_clock:
        st.mission_ticks += 1
    st.tick += 1


def _telemetry_q(st, act) -> None:
    t, tf = st.telemetry_q, st.tel_frac
    s, r = st.sens_q, st.ref_q
    t[0] = fx_sat(st.tick)
    t[1] = time_q(st, st.tick)
    t[2] = time_q(st, st.mission_ticks)
    t[3] = int(st.mode)
    t[4] = 1 if st.armed else 0
    t[5] = st.faults_active
    t[6] = st.faults_latched
    t[7] = s[_SX]
    t[8] = s[_SY]
    t[9] = s[_SZ]
    t[10] = s[_SPSI]
    t[11] = s[_SU]
    for k in range(7):
        t[12 + k] = r[k]
    t[15] = gfx.wrap_pi_q(r[3])
    e = st.err_q
    for k in range(4):
        t[19 + k] = e[k]
    t[23] = gfx.hypot_q(fx_sat(r[0] - s[_SX]), fx_sat(r[1] - s[_SY]))
    c3 = st.cmd_q
    t[24] = c3[0]
    t[25] = c3[1]
    t[26] = c3[2]
    i = _CH0
    gp = sf = ovf = 0
    for k, (c, y) in enumerate(((st.crs, st.y_crs_q), (st.dep, st.y_dep_q), (st.spd, st.y_spd_q))):
        th, thf = c.theta_q, c.theta_frac
        for j in range(3):
            t[i + j] = int(th[j])
            tf[i + j] = thf[j]
        t[i + 3] = y
        t[i + 4] = c.y_model_q
        tf[i + 4] = c.f_ym
        t[i + 5] = c.track_err_q
        tf[i + 5] = c.f_ym
        # u_raw in the channel's u format -> the telemetry's (surface rad; surge: times SPD_U_UNIT, RPM)
        t[i + 6] = (fx_mul(c.u_raw_q, st.spd_unit_q, c.f_u) if k == 2
                    else fx_rescale(c.u_raw_q, c.f_u, F_SURFACE_RAD))
        t[i + 7] = c.sat
        gp += c.gp_bound_hits
        sf += c.sat_freezes
        ovf += c.ovf_total_q
        i += _CH_STRIDE
    for k in range(_N_ACT):
        t[i + k] = act[k]
    i += _N_ACT
    t[i] = 1 if st.adapting else 0
    t[i + 1] = fx_sat(st.input_rejects)
    t[i + 2] = fx_sat(st.stale_ticks)
    t[i + 3] = fx_sat(st.watchdog_trips)
    t[i + 4] = fx_sat(gp)
    t[i + 5] = fx_sat(sf)
    st.overflow_count = ovf
    t[i + 6] = fx_sat(ovf)
    cur = st.mission_index + 1 if st.mission_kind == KIND_WAYPOINTS else st.mission_index
    t[i + 7] = min(cur, st.n_seg - 1)
    t[i + 8] = 1 if st.rebuild_pending else 0
    t[i + 9] = fx_sat(st.param_version)
