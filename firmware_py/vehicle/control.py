"""Vehicle control step: sensor check, watchdog, mode manager, path follower, three DAC channels, telemetry.

The pure per-tick code of the vehicle (PX4's module ``Run()``): :class:`VehicleState` (init), :func:`reset`
and :func:`step`. Its configuration is the state's scalar attributes, set by the application layer
(:mod:`.firmware`); it handles no parameter and imports nothing of ``firmware_py.design``.

One fixed step (:func:`step`), in this order:

1. **Sensor check.** A frame is usable when ``fresh``, all 14 values are finite and within the static
   ``SNS_*`` plausibility limits, and its change from the last *accepted* frame keeps the per-tick physics
   bounds (below). A fresh but unusable frame counts in ``input_rejects`` and latches
   ``Fault.SENSOR_NONFINITE``, ``Fault.SENSOR_RANGE`` or ``Fault.SENSOR_JUMP``; it is never used.
2. **Watchdog.** ``WD_STALE_TICKS`` (default 3) consecutive ticks without a usable frame (missing,
   non-finite, out of range or a jump) set the active fault ``SENSOR_LOSS`` -> FAILSAFE in that same tick, so a
   3-tick sensor loss reaches FAILSAFE on its 3rd tick. Before that the last outputs are held (they
   are finite and within limits). ``WD_RECOV_TICKS`` (default 10) consecutive usable frames clear
   ``SENSOR_LOSS``.
3. **Modes.** BOOT -> STANDBY on the first usable frame. STANDBY -> MISSION by command ``mode MISSION``
   (needs ``arm`` and no active fault). MISSION -> STANDBY by ``mode STANDBY`` or ``disarm``. Any active
   fault -> FAILSAFE. FAILSAFE -> STANDBY when all active faults are clear; with ``WD_RESUME`` = 1 and the
   vehicle armed it goes back to MISSION instead when the failsafe interrupted a mission (the mission
   clock keeps running meanwhile, so the vehicle rejoins the timetable). ``failsafe_test`` sets the
   active fault ``TEST``; it, and ``CHANNEL`` (a DAC channel produced a non-finite control), are cleared
   only by ``reset``.
4. **Outputs.** MISSION: reference point at the mission time (closed form, :mod:`..guidance.reference`),
   error posture and Kanayama commands (eq. 4-8, 4-9), then the channels: course psi_dot <- rudders,
   depth z_dot <- planes, surge u <- shaft. The bow surfaces get the negative of the stern's (AUVPATH1.M).
   Adaptation is suppressed below ``ADP_MIN_SPEED`` (1 ft/s, ch. IV.D.3) and, inside the channels,
   when an update would push a saturated actuator further (``sat_freeze``).
   **Safe outputs** in BOOT, STANDBY and FAILSAFE: rudders and planes 0 rad, shaft ``ACT_RPM_MIN``
   (110 RPM). Meanwhile the channels keep their filters running on the measured outputs with the
   applied (safe) actuator values and frozen theta, so a later MISSION starts from consistent filter
   states (bumpless transfer).

Per-tick bounds (rate-of-change plausibility against a rogue sender with valid E2E protection, DESIGN.md
"Trust boundaries"). With n the ticks since the last accepted frame (1 when it was the previous tick; after a
loss of n - 1 ticks the vehicle may have moved n times as far) and dt = n Ts, a frame is a jump when

- |du|, |dv|, |dw|, |dz_dot| > ``SNS_ACC_MAX`` dt + ``SNS_VEL_TOL``;
- |dp|, |dq|, |dr|, |dpsi_dot| > ``SNS_ANGACC_MAX`` dt + ``SNS_RATE_TOL``;
- |dx|, |dy| > ``SNS_SPEED_MAX`` dt + ``SNS_POS_TOL``;
- |dphi|, |dtheta|, |wrap_pi(dpsi)| > ``SNS_RATE_MAX`` dt + ``SNS_ATT_TOL``;
- the depth rate by difference |dz| / dt (eq. 4-11, as the depth channel would use it) > ``SNS_ZDOT_MAX``.

The first frame after boot or ``reset`` has no reference and is accepted as the new one (static limits
only). A rejected frame leaves the reference as it was, so a rogue value that persists ends in
SENSOR_LOSS -> FAILSAFE while genuine data, consistent with the last accepted frame, is accepted again
and recovers. The last accepted frame is ``sens``, its age ``z_age`` and its existence ``have_z`` (the
depth-difference memory below, which is exactly this reference).

Depth rate: ``DEP_ZDOT_MODE`` 0 uses the sensor's z_dot (eq. 4-10); 1 (default, as AUVPATH1.M) the
difference of the depths of the last two usable frames divided by the time between them (eq. 4-11).

Telemetry: ``state.telemetry`` (the image's dtype, :data:`~.layout.TELEMETRY_FIELDS` order) is written at the
end of every step. Step is allocation-free (checked with tracemalloc in the tests): preallocated arrays, Python
floats. The C vehicle shells are this step, operation by operation: ``firmware_py/c/vehicle.c`` (f32) and
``firmware_py/c/vehicle_fx32.c`` (the "fx" shell's :func:`step_q`).

Arithmetic of the shell (``state.shell_math``), chosen from the image:

- ``"f32"`` (a float32 image: f32, c-f32): the C f32 build, single precision only. The sensor frame is rounded to
  float32 on entry, every scalar operation is a float32 operation (a double operation rounded with
  :func:`~firmware_py.fw_math.f32`), the arrays, parameters and telemetry are float32, sine and cosine are the
  firmware's float32 kernels (:func:`~firmware_py.fw_math.sincos_f32`).
- ``"fx"`` (the fixed-point word lengths that have a C build: fx32, c-fx32): integer only, :mod:`.control_fx`
  (:func:`step_q` on int32 words, the C ``vehicle_fx32.c``). :func:`step` is its host boundary: the float
  sensors become words (:func:`~firmware_py.fx_words.fx_from_double`, SENSOR_FRAC; the Euler angles first wrapped
  into [-pi, pi] as on the wire, :func:`~.control_fx.host_angle`), the actuator words floats,
  and ``state.telemetry`` is the float view of ``state.telemetry_q`` / ``state.tel_frac``.
- ``"libm"`` (f64, the other fixed-point word lengths, analog, record): double on Python floats with
  :mod:`math`'s sine and cosine.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from .. import dac
from ..fw_math import f32
from ..fx_words import fx_from_double, fx_to_double
from ..guidance.path_follower import commands as pf_commands
from ..guidance.path_follower import commands_f32, error_posture, error_posture_f32, hypot_f32, wrap_pi, wrap_pi_f32
from ..guidance.reference import reference_at, reference_at_f32
from ..targets import channel_module
from ..targets.registry import TARGETS, get_target
from . import control_fx
from .control_fx import step_q
from .fx_formats import ACTUATOR_FRAC, SENSOR_FRAC
from .layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, Fault, Mode
from .mission import KIND_WAYPOINTS, MAX_ITEMS

__all__ = ["VehicleState", "reset", "step", "step_q"]

# plain ints for the step's hot path (IntFlag operators run Python code; the state keeps plain int bit sets)
_F_LOSS, _F_STALE, _F_NONFINITE, _F_RANGE, _F_CHANNEL = (int(Fault.SENSOR_LOSS), int(Fault.SENSOR_STALE),
                                                         int(Fault.SENSOR_NONFINITE), int(Fault.SENSOR_RANGE),
                                                         int(Fault.CHANNEL))
_F_JUMP = int(Fault.SENSOR_JUMP)
_N_SENS = len(SENSOR_FIELDS)
_NOT_LOSS = ~_F_LOSS
#: word lengths of the fixed-point targets with a C build (registry): their shell is the integer one ("fx")
_FW_WORDS = frozenset(t.word_bits for t in TARGETS.values() if t.native and t.is_fixed)


def shell_math(image) -> str:
    """The vehicle shell's arithmetic for ``image``: "f32", "fx" or "libm" (module docstring)."""
    if np.dtype(image.dtype) == np.float32:
        return "f32"
    t = get_target(image.target)
    return "fx" if t.is_fixed and t.word_bits in _FW_WORDS else "libm"


class VehicleState:
    """Preallocated firmware state for one :class:`~firmware_py.design.vehicle_image.VehicleImage` (allocation
    only: :func:`firmware_py.vehicle.firmware.init` then picks up the parameters and resets it)."""

    #: a step function replacing :func:`step`'s Python body (the C shell of the native targets), else None
    native_step = None

    def __init__(self, image, params=None):
        self.image = image
        self.dtype = image.dtype
        dt = self.dtype
        self.shell_math = shell_math(image)
        self._setup_math()
        self.ts = float(image.ts_s)
        self._ts = self._r(self.ts)      # the step's tick in its arithmetic (float32 in the f32 shell); ts: exact
        self.params = image.params if params is None else params   # the live table (read by the pick-up)
        self.models = dict(image.models)
        self.ch_images = dict(image.channels)
        self.chm = channel_module(image.target)    # channel step code of the image's arithmetic target
        self.ch = {name: self.chm.init(img) for name, img in self.ch_images.items()}
        self.crs, self.dep, self.spd = self.ch["course"], self.ch["depth"], self.ch["surge"]
        self.seg = np.zeros((MAX_ITEMS + 1, 8), dtype=dt)
        if self.shell_math == "fx":
            control_fx.setup(self)              # the integer shell's word buffers
        self.n_seg = 0
        self.mission_kind = 0
        self.load_segments(image.segments, image.mission_kind)
        self.sens = np.zeros(len(SENSOR_FIELDS), dtype=dt)     # last usable frame
        self.ref = np.zeros(7, dtype=dt)                        # x y z psi u r zdot of the reference point
        self.err = np.zeros(4, dtype=dt)                        # x_e y_e psi_e z_e
        self.cmd = np.zeros(3, dtype=dt)                        # u r zdot commands
        self.out = np.zeros(len(ACTUATOR_FIELDS), dtype=dt)     # last actuator outputs
        self.telemetry = np.zeros(len(TELEMETRY_FIELDS), dtype=dt)
        self._img_vals = np.array(image.param_values, dtype=np.float64)   # parameters the channel images hold
        self.sns_lim = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        self.sns_abs = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        self.sns_ok = np.zeros(len(SENSOR_FIELDS), dtype=bool)
        # per-tick bounds, SENSOR_FIELDS order: bound = sns_jrate * dt + sns_jtol (set by the parameter pick-up)
        self.sns_jrate = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        self.sns_jtol = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        self.sns_jlim = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        # the f32 shell's sensor frame, rounded to float32 on entry (the C build's ``const float *sens_in``)
        self._sin32 = np.zeros(len(SENSOR_FIELDS), dtype=np.float32) if self.shell_math == "f32" else None
        # overflow counters that can count: the float targets' are structurally zero (IEEE floats do not
        # saturate), so the telemetry sums only the fixed-point and analog ones; a channel state that keeps
        # its own total (``ovf_total``, the C fixed-point build) is read instead of summed
        counting = [c for c in self.ch.values()
                    if getattr(c, "overflow", None) is not None and not get_target(image.target).is_float]
        self._ovf_totals = tuple(c for c in counting if hasattr(c, "ovf_total"))
        self._ovf_counts = tuple(c.overflow.counts for c in counting if not hasattr(c, "ovf_total"))

    def _setup_math(self) -> None:
        """The shell's arithmetic hooks (init only): rounding, wrap, hypot, the guidance functions."""
        m = self.shell_math
        # [segment index, sin psi_i, cos psi_i, sin psi_ref, cos psi_ref] of the f32 reference (reference_at_f32)
        self._sc = [-1, 0.0, 0.0, 0.0, 0.0]
        if m == "f32":
            self._r, self._wrap, self._hypot = f32, wrap_pi_f32, hypot_f32
            self._ref_at = functools.partial(reference_at_f32, cache=self._sc)
            self._posture, self._commands = error_posture_f32, commands_f32
            self._check = _check_sensors_f32
        else:
            self._r, self._wrap, self._hypot, self._check = float, wrap_pi, math.hypot, _check_sensors
            self._ref_at, self._posture, self._commands = reference_at, error_posture, pf_commands

    def load_segments(self, segments, kind) -> None:
        """Copy a mission's reference segments into the preallocated table; ValueError if they do not fit."""
        n = segments.shape[0]
        if not 1 <= n <= self.seg.shape[0]:
            raise ValueError(f"mission has {n} segments; the firmware holds 1..{self.seg.shape[0]}")
        self._sc[0] = -1                      # the f32 reference's cached segment heading is stale
        self.seg[...] = 0
        self.seg[:n] = segments
        if self.shell_math == "fx":
            control_fx.load_segments_q(self, segments)
        self.n_seg = n
        self.mission_kind = int(kind)


#: the scalar state :func:`reset` restores, with its reset value
_RESET_VALUES = (("mode", Mode.BOOT), ("armed", False), ("faults_active", 0), ("faults_latched", 0), ("tick", 0),
                 ("mission_t", 0.0), ("mission_ticks", 0), ("mission_clock", False), ("mission_index", 0),
                 ("failsafe_from_mission", False), ("bad_ticks", 0), ("good_ticks", 0), ("input_rejects", 0),
                 ("stale_ticks", 0), ("watchdog_trips", 0), ("overflow_count", 0), ("adapting", False),
                 ("have_z", False), ("z_prev", 0.0), ("z_age", 0), ("y_crs", 0.0), ("y_dep", 0.0), ("y_spd", 0.0))


def reset(state: VehicleState) -> None:
    """Firmware reset: channels to theta0, mode BOOT, disarmed, mission clock 0, faults and counters cleared."""
    for c in state.ch.values():
        state.chm.reset(c)
    for name, value in _RESET_VALUES:
        setattr(state, name, value)
    state.ref[...] = 0
    state.err[...] = 0
    state.cmd[...] = 0
    if state.shell_math == "fx":
        control_fx.reset_q(state)
        _float_views(state)
        return
    _safe_outputs(state)
    state.telemetry[...] = 0
    _telemetry(state)
    _safe_outputs(state)
    state.telemetry[...] = 0
    _telemetry(state)


def _safe_outputs(st) -> None:
    if st.shell_math == "fx":
        control_fx.safe_outputs_q(st)
    o = st.out
    o[0] = 0.0
    o[1] = 0.0
    o[2] = 0.0
    o[3] = 0.0
    o[4] = st.rpm_min


def _check_sensors(st, s) -> int:
    """0 if the frame is usable, else the fault bit (non-finite, out of range, or a jump from the last accepted)."""
    # fast path: |s| <= limit element-wise (NaN and inf fail: the limits are finite) and the depth window
    np.abs(s, out=st.sns_abs)
    np.less_equal(st.sns_abs, st.sns_lim, out=st.sns_ok)
    z = float(s[8])
    # (count_nonzero: a fraction of a microsecond, where ndarray.all() costs 1-2 us on 14 elements)
    if not (np.count_nonzero(st.sns_ok) == _N_SENS and st.sns_zmin <= z <= st.sns_zmax):
        # slow path: which fault. A non-finite value first; a finite frame failing the fast path is outside
        # a limit (sns_lim holds exactly the static limits, the depth window is checked above)
        for i in range(14):
            if not math.isfinite(float(s[i])):
                return _F_NONFINITE
        return _F_RANGE
    if not st.have_z:
        return 0              # the first frame since boot/reset: accepted as the new reference
    # per-tick bounds against the last accepted frame st.sens, accepted n = z_age + 1 ticks ago
    n = st.z_age + 1
    dt = st.ts * n
    if abs((z - st.z_prev) / dt) > st.sns_zdot:          # depth rate by difference (eq. 4-11)
        return _F_JUMP
    if n != st.sns_jlim_n:                               # bounds for this age (most ticks: as the last tick's)
        np.multiply(st.sns_jrate, dt, out=st.sns_jlim)
        np.add(st.sns_jlim, st.sns_jtol, out=st.sns_jlim)
        st.sns_jlim_n = n
    np.subtract(s, st.sens, out=st.sns_abs)              # float64 - dtype: exact widening, as vehicle.c does
    np.abs(st.sns_abs, out=st.sns_abs)
    st.sns_abs[11] = abs(wrap_pi(float(s[11]) - float(st.sens[11])))     # heading: the short way round
    np.less_equal(st.sns_abs, st.sns_jlim, out=st.sns_ok)
    return 0 if np.count_nonzero(st.sns_ok) == _N_SENS else _F_JUMP


def _check_sensors_f32(st, s) -> int:
    """:func:`_check_sensors` of the f32 shell: ``s`` the float32 frame, limits and bounds float32, the scalar
    operations in float32 (vehicle.c's f32 instance)."""
    np.abs(s, out=st.sns_abs)
    np.less_equal(st.sns_abs, st.sns_lim, out=st.sns_ok)
    z = float(s[8])
    if not (np.count_nonzero(st.sns_ok) == _N_SENS and st.sns_zmin <= z <= st.sns_zmax):
        for i in range(14):
            if not math.isfinite(float(s[i])):
                return _F_NONFINITE
        return _F_RANGE
    if not st.have_z:
        return 0
    n = st.z_age + 1
    dt = f32(st._ts * n)
    if abs(f32(f32(z - st.z_prev) / dt)) > st.sns_zdot:   # depth rate by difference (eq. 4-11)
        return _F_JUMP
    if n != st.sns_jlim_n:
        np.multiply(st.sns_jrate, dt, out=st.sns_jlim)    # float32 arrays, dt a float32 value: float32 operations
        np.add(st.sns_jlim, st.sns_jtol, out=st.sns_jlim)
        st.sns_jlim_n = n
    np.subtract(s, st.sens, out=st.sns_abs)
    np.abs(st.sns_abs, out=st.sns_abs)
    st.sns_abs[11] = abs(wrap_pi_f32(f32(float(s[11]) - float(st.sens[11]))))
    np.less_equal(st.sns_abs, st.sns_jlim, out=st.sns_ok)
    return 0 if np.count_nonzero(st.sns_ok) == _N_SENS else _F_JUMP


def _track(c, y, u_applied, chm=dac) -> None:
    # channel follows the plant with frozen theta while its output is not applied (bumpless transfer)
    chm.step(c, y, y, adapt=False)
    c.u = u_applied
    c.u_raw = u_applied
    c.sat = 0



def step(state: VehicleState, sensors, fresh: bool, actuators_out) -> None:
    """One fixed firmware step (the Python body; the configuration as the last parameter pick-up left it).

    Parameters
    ----------
    state : VehicleState
    sensors : numpy.ndarray
        (14,) in :data:`~.layout.SENSOR_FIELDS` order (ignored when ``fresh`` is False).
    fresh : bool
        False: no new sensor frame arrived this tick.
    actuators_out : numpy.ndarray
        (5,) receives [stern rudder, bow rudder, stern planes, bow planes (rad), shaft (RPM)]; always
        finite and within the actuator limits.
    """
    st = state
    if st.shell_math == "fx":
        _step_fx(st, sensors, fresh, actuators_out)
        return
    rnd = st._r               # float32 rounding in the f32 shell, float() (the identity) in the double ones
    # --- sensor check and watchdog ---
    usable = False
    if fresh:
        if st._sin32 is not None:            # the f32 build reads a float frame
            st._sin32[...] = sensors
            sensors = st._sin32
        bad = st._check(st, sensors)
        if bad:
            st.input_rejects += 1
            st.faults_latched |= bad
        else:
            usable = True
    else:
        st.stale_ticks += 1
        st.faults_latched |= _F_STALE
    if usable:
        st.sens[...] = sensors
        st.bad_ticks = 0
        st.good_ticks += 1
    else:
        st.bad_ticks += 1
        st.good_ticks = 0
    if st.mode != Mode.BOOT:
        if st.bad_ticks >= st.wd_stale and not (st.faults_active & _F_LOSS):
            st.faults_active |= _F_LOSS
            st.faults_latched |= _F_LOSS
            st.watchdog_trips += 1
        elif (st.faults_active & _F_LOSS) and st.good_ticks >= st.wd_recov:
            st.faults_active &= _NOT_LOSS
    # depth rate by difference (eq. 4-11) from the last two usable frames
    zdot_diff = 0.0
    if usable:
        z = float(st.sens[8])
        st.z_age += 1
        zdot_diff = rnd(rnd(z - st.z_prev) / rnd(st._ts * st.z_age)) if st.have_z else float(st.sens[12])
        st.have_z = True
        st.z_prev = z
        st.z_age = 0
    elif st.have_z:
        st.z_age += 1
    # --- mode manager ---
    mode = st.mode
    if mode == Mode.BOOT:
        if usable:
            mode = Mode.STANDBY
    elif st.faults_active:
        if mode != Mode.FAILSAFE:
            st.failsafe_from_mission = mode == Mode.MISSION
            mode = Mode.FAILSAFE
    elif mode == Mode.FAILSAFE:
        if st.wd_resume and st.armed and st.failsafe_from_mission and st.mission_clock:
            mode = Mode.MISSION
        else:
            mode = Mode.STANDBY
            st.mission_clock = False
        st.failsafe_from_mission = False
    st.mode = mode
    # --- outputs ---
    s = st.sens
    y_crs = float(s[13])
    y_dep = zdot_diff if st.zdot_mode == 1 else float(s[12])
    y_spd = float(s[0])
    if st.mission_clock:
        st.mission_index = st._ref_at(st.seg, st.n_seg, st.mission_t, st.ref)
    st.adapting = False
    if mode == Mode.MISSION:
        if usable:
            ref = st.ref
            if st._sin32 is None:
                st._posture(float(s[6]), float(s[7]), float(s[8]), float(s[11]), float(ref[0]), float(ref[1]),
                            float(ref[2]), float(ref[3]), st.r0, st.err)
            else:           # (MISSION runs the mission clock: the reference left sin, cos of ref[3] in _sc)
                error_posture_f32(float(s[6]), float(s[7]), float(s[8]), float(s[11]), float(ref[0]),
                                  float(ref[1]), float(ref[2]), float(ref[3]), st.r0, st.err,
                                  (st._sc[3], st._sc[4]) if st.mission_clock else None)
            st._commands(st.err, float(ref[4]), float(ref[5]), float(ref[6]), st.kx, st.ky, st.kpsi, st.kz,
                         st.u_cmd_min, st.u_cmd_max, st.r_cmd_max, st.zdot_cmd_max, st.cmd)
            adapt = y_spd >= st.adp_min_speed
            st.adapting = adapt
            uc = rnd(st.chm.step(st.crs, y_crs, float(st.cmd[1]), adapt))
            ud = rnd(st.chm.step(st.dep, y_dep, float(st.cmd[2]), adapt))
            us = rnd(rnd(st.chm.step(st.spd, y_spd, float(st.cmd[0]), adapt)) * st.spd_unit)   # channel units -> RPM
            if (st.crs.faults | st.dep.faults | st.spd.faults) & dac.FAULT_OUTPUT:
                st.faults_active |= _F_CHANNEL
                st.faults_latched |= _F_CHANNEL
            o = st.out
            o[0] = uc
            o[1] = -uc
            o[2] = ud
            o[3] = -ud
            o[4] = us
        # else: hold the last outputs until the watchdog decides
    else:
        _safe_outputs(st)
        if usable:
            _track(st.crs, y_crs, 0.0, st.chm)
            _track(st.dep, y_dep, 0.0, st.chm)
            _track(st.spd, y_spd, rnd(float(st.out[4]) / st.spd_unit), st.chm)
    # final output guard: finite and within limits, whatever happened above
    o = st.out
    lim = st.surf_max
    for i in range(4):
        v = float(o[i])
        if not math.isfinite(v):
            v = 0.0
        actuators_out[i] = -lim if v < -lim else (lim if v > lim else v)
    v = float(o[4])
    if not math.isfinite(v):
        v = st.rpm_min
    actuators_out[4] = st.rpm_min if v < st.rpm_min else (st.rpm_max if v > st.rpm_max else v)
    st.y_crs, st.y_dep, st.y_spd = y_crs, y_dep, y_spd
    _telemetry(st, actuators_out)
    if st.mission_clock:
        st.mission_ticks += 1
        st.mission_t = rnd(rnd(st.mission_ticks) * st._ts)
    st.tick += 1


def _step_fx(st, sensors, fresh: bool, actuators_out) -> None:
    """:func:`step` of an "fx" state: the host boundary around :func:`step_q` (floats <-> words)."""
    sq = st._sens_in_q
    if fresh:
        for i in range(_N_SENS):
            sq[i] = fx_from_double(float(sensors[i]), SENSOR_FRAC[i])
        for i in control_fx.HOST_ANGLES:       # headings wrapped as on the wire (an in-process one may not be)
            sq[i] = fx_from_double(control_fx.host_angle(float(sensors[i])), SENSOR_FRAC[i])
    aq = st.act_q
    step_q(st, sq, fresh, aq)
    for i in range(len(ACTUATOR_FRAC)):
        actuators_out[i] = fx_to_double(aq[i], ACTUATOR_FRAC[i])
    _float_views(st)


def _float_views(st) -> None:
    """The float views every consumer reads: telemetry, the last accepted frame, the outputs, the mission time."""
    t, tq, tf = st.telemetry, st.telemetry_q, st.tel_frac
    for i in range(len(tq)):                  # (int(): the C shell's arrays are numpy int32 views)
        t[i] = fx_to_double(int(tq[i]), int(tf[i]))
    for i in range(_N_SENS):
        st.sens[i] = fx_to_double(int(st.sens_q[i]), SENSOR_FRAC[i])
    for i in range(len(ACTUATOR_FRAC)):
        st.out[i] = fx_to_double(int(st.out_q[i]), ACTUATOR_FRAC[i])
    st.mission_t = fx_to_double(control_fx.time_q(st, st.mission_ticks), control_fx.F_TIME_S)
    for c in st.ch.values():
        st.chm.float_views(c)


def _telemetry(st, act=None) -> None:
    t = st.telemetry
    s = st.sens
    t[0] = st.tick
    t[1] = st._r(st.tick) * st._ts              # (the store rounds: one float32 operation in the f32 shell)
    t[2] = st.mission_t
    t[3] = int(st.mode)
    t[4] = 1.0 if st.armed else 0.0
    t[5] = int(st.faults_active)
    t[6] = int(st.faults_latched)
    t[7] = s[6]
    t[8] = s[7]
    t[9] = s[8]
    t[10] = s[11]
    t[11] = s[0]
    r = st.ref
    t[12:19] = r                  # block copies: one numpy call instead of one per element
    t[15] = st._wrap(float(r[3]))
    t[19:23] = st.err
    rnd = st._r
    t[23] = st._hypot(rnd(float(r[0]) - float(s[6])), rnd(float(r[1]) - float(s[7])))
    t[24:27] = st.cmd
    i = 27
    for c, y in ((st.crs, st.y_crs), (st.dep, st.y_dep), (st.spd, st.y_spd)):
        t[i:i + 3] = c.theta
        t[i + 3] = y
        t[i + 4] = c.y_model
        t[i + 5] = c.track_err
        t[i + 6] = c.u_raw * (st.spd_unit if c is st.spd else 1.0)
        t[i + 7] = c.sat
        i += 8
    t[i:i + 5] = st.out if act is None else act
    i += 5
    t[i] = 1.0 if st.adapting else 0.0
    t[i + 1] = st.input_rejects
    t[i + 2] = st.stale_ticks
    t[i + 3] = st.watchdog_trips
    t[i + 4] = st.crs.gp_bound_hits + st.dep.gp_bound_hits + st.spd.gp_bound_hits
    t[i + 5] = st.crs.sat_freezes + st.dep.sat_freezes + st.spd.sat_freezes
    ovf = 0
    for counts in st._ovf_counts:
        ovf += int(counts.sum())
    for c in st._ovf_totals:
        ovf += c.ovf_total
    st.overflow_count = ovf
    t[i + 6] = ovf
    cur = st.mission_index + 1 if st.mission_kind == KIND_WAYPOINTS else st.mission_index
    t[i + 7] = min(cur, st.n_seg - 1)
    t[i + 8] = 1.0 if st.rebuild_pending else 0.0
    t[i + 9] = st.param_version

