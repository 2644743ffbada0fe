"""Vehicle firmware: sensor watchdog, mode manager, path follower and three DAC channels, step code.

One fixed step (:func:`step`), in this order:

1. **Parameters.** If ``params.version`` changed, the scalar parameters (gains, R0, limits, watchdog
   ticks, thresholds) are copied in; a changed *rebuild* parameter only raises ``rebuild_pending``
   (telemetry) until the node calls :func:`apply_params` between ticks.
2. **Sensor check.** A frame is usable when ``fresh``, all 14 values are finite and within the static
   ``SNS_*`` plausibility limits, and its change from the last *accepted* frame keeps the per-tick physics
   bounds (below). A fresh but unusable frame counts in ``input_rejects`` and latches
   ``Fault.SENSOR_NONFINITE``, ``Fault.SENSOR_RANGE`` or ``Fault.SENSOR_JUMP``; it is never used.
3. **Watchdog.** ``WD_STALE_TICKS`` (default 3) consecutive ticks without a usable frame (missing,
   non-finite, out of range or a jump) set the active fault ``SENSOR_LOSS`` -> FAILSAFE in that same tick, so a
   3-tick sensor loss reaches FAILSAFE on its 3rd tick. Before that the last outputs are held (they
   are finite and within limits). ``WD_RECOV_TICKS`` (default 10) consecutive usable frames clear
   ``SENSOR_LOSS``.
4. **Modes.** BOOT -> STANDBY on the first usable frame. STANDBY -> MISSION by command ``mode MISSION``
   (needs ``arm`` and no active fault). MISSION -> STANDBY by ``mode STANDBY`` or ``disarm``. Any active
   fault -> FAILSAFE. FAILSAFE -> STANDBY when all active faults are clear; with ``WD_RESUME`` = 1 and the
   vehicle armed it goes back to MISSION instead when the failsafe interrupted a mission (the mission
   clock keeps running meanwhile, so the vehicle rejoins the timetable). ``failsafe_test`` sets the
   active fault ``TEST``; it, and ``CHANNEL`` (a DAC channel produced a non-finite control), are cleared
   only by ``reset``.
5. **Outputs.** MISSION: reference point at the mission time (closed form, :mod:`..guidance.reference`),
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

Telemetry: ``state.telemetry`` (float64, :data:`TELEMETRY_FIELDS` order) is written at the end of every
step. Step is allocation-free (checked with tracemalloc in the tests): preallocated arrays, Python floats.

On the native targets (c-f32, c-fx32) :func:`init` returns the C shell
(:class:`firmware_py.targets.native.NativeVehicleState`): this step, operation by operation, in
``firmware_py/c/vehicle.c``; ``init(image, shell="python")`` keeps this module's step (the reference).
"""
from __future__ import annotations

import enum
import math

import numpy as np

from .. import dac
from ..targets import channel_module
from ..targets.registry import TARGETS, get_target
from ..guidance.path_follower import commands as pf_commands
from ..guidance.path_follower import error_posture, wrap_pi
from ..guidance.reference import reference_at
from ..params import PARAMS, ParamTable, param_index
from .mission import KIND_WAYPOINTS, MAX_ITEMS

__all__ = ["Mode", "Fault", "VehicleState", "init", "reset", "step", "command", "apply_params", "apply_mission",
           "TELEMETRY_FIELDS", "TELEMETRY_UNITS", "TELEMETRY_INDEX", "SENSOR_FIELDS", "ACTUATOR_FIELDS",
           "COMMANDS"]

#: sensor vector order (as :data:`sim_plant.sensors.SENSOR_FIELDS`; the firmware does not import sim_plant)
SENSOR_FIELDS = ("u_fps", "v_fps", "w_fps", "p_rps", "q_rps", "r_rps", "x_ft", "y_ft", "z_ft", "phi_rad",
                 "theta_rad", "psi_rad", "zdot_fps", "psidot_rps")
ACTUATOR_FIELDS = ("stern_rudder_rad", "bow_rudder_rad", "stern_planes_rad", "bow_planes_rad", "shaft_rpm")
COMMANDS = ("arm", "disarm", "mode", "failsafe_test", "link_conflict", "reset", "mission_current")


class Mode(enum.IntEnum):
    """Vehicle modes."""

    BOOT = 0
    STANDBY = 1
    MISSION = 2
    FAILSAFE = 3


class Fault(enum.IntFlag):
    """Fault bits (``state.faults_active`` force FAILSAFE; ``state.faults_latched`` keep history)."""

    NONE = 0
    SENSOR_LOSS = 1        # WD_STALE_TICKS ticks without a usable frame (active)
    SENSOR_STALE = 2       # a tick without a fresh frame (latched only)
    SENSOR_NONFINITE = 4   # a frame with NaN/inf (latched only)
    SENSOR_RANGE = 8       # a frame outside the SNS_* limits (latched only)
    TEST = 16              # failsafe_test command (active until reset)
    CHANNEL = 32           # a DAC channel produced a non-finite control (active until reset)
    SENSOR_JUMP = 64       # a frame whose change from the last good one breaks the per-tick physics bounds (latched only)
    LINK_CONFLICT = 128    # the link saw a second sender on one frame ID (active until reset; set by the node)


# plain ints for the step's hot path (IntFlag operators run Python code; the state keeps plain int bit sets)
_F_LOSS, _F_STALE, _F_NONFINITE, _F_RANGE, _F_CHANNEL = (int(Fault.SENSOR_LOSS), int(Fault.SENSOR_STALE),
                                                         int(Fault.SENSOR_NONFINITE), int(Fault.SENSOR_RANGE),
                                                         int(Fault.CHANNEL))
_F_JUMP = int(Fault.SENSOR_JUMP)
_N_SENS = len(SENSOR_FIELDS)
_NOT_LOSS = ~_F_LOSS


_T = []


def _tf(name, unit):
    _T.append((name, unit))


for _n, _u in (("tick", "1"), ("t_s", "s"), ("mission_t_s", "s"), ("mode", "enum"), ("armed", "bool"),
               ("faults_active", "bits"), ("faults_latched", "bits"), ("x_ft", "ft"), ("y_ft", "ft"),
               ("z_ft", "ft"), ("psi_rad", "rad"), ("u_fps", "ft/s"), ("ref_x_ft", "ft"), ("ref_y_ft", "ft"),
               ("ref_z_ft", "ft"), ("ref_psi_rad", "rad"), ("ref_u_fps", "ft/s"), ("ref_r_rps", "rad/s"),
               ("ref_zdot_fps", "ft/s"), ("err_x_ft", "ft"), ("err_y_ft", "ft"), ("err_psi_rad", "rad"),
               ("err_z_ft", "ft"), ("range_ft", "ft"), ("u_cmd_fps", "ft/s"), ("r_cmd_rps", "rad/s"),
               ("zdot_cmd_fps", "ft/s")):
    _tf(_n, _u)
for _ch, _yu, _uu in (("crs", "rad/s", "rad"), ("dep", "ft/s", "rad"), ("spd", "ft/s", "RPM")):
    _tf(f"{_ch}_h1", "1"); _tf(f"{_ch}_k1", "1"); _tf(f"{_ch}_gp", "1")
    _tf(f"{_ch}_y", _yu); _tf(f"{_ch}_y_model", _yu); _tf(f"{_ch}_track_err", _yu)
    _tf(f"{_ch}_u_raw", _uu); _tf(f"{_ch}_sat", "-1/0/1")
for _n in ACTUATOR_FIELDS:
    _tf("act_" + _n, "RPM" if _n == "shaft_rpm" else "rad")
for _n, _u in (("adapting", "bool"), ("input_rejects", "count"), ("stale_ticks", "count"),
               ("watchdog_trips", "count"), ("gp_bound_hits", "count"), ("sat_freezes", "count"),
               ("overflow_count", "count"), ("mission_index", "1"), ("rebuild_pending", "bool"),
               ("param_version", "1")):
    _tf(_n, _u)

#: telemetry vector names (units in :data:`TELEMETRY_UNITS`)
TELEMETRY_FIELDS = tuple(n for n, _ in _T)
TELEMETRY_UNITS = tuple(u for _, u in _T)
TELEMETRY_INDEX = {n: i for i, n in enumerate(TELEMETRY_FIELDS)}
del _T, _n, _u, _ch, _yu, _uu

_TI = TELEMETRY_INDEX
_P = {p.name: i for i, p in enumerate(PARAMS)}
_REBUILD = np.array([p.rebuild for p in PARAMS])
_CH_TELEM = (("crs", "course"), ("dep", "depth"), ("spd", "surge"))


def _float_target(target) -> bool:
    try:
        return get_target(target).is_float
    except ValueError:
        return False


class VehicleState:
    """Preallocated firmware state for one :class:`~firmware_py.design.vehicle_image.VehicleImage`."""

    #: a step function replacing :func:`step`'s Python body (the C shell of the native targets), else None
    native_step = None

    def __init__(self, image, params: ParamTable | None = None):
        self.image = image
        self.dtype = image.dtype
        dt = self.dtype
        self.ts = float(image.ts_s)
        if params is None:
            params = image.params
        self.params = params
        self.models = dict(image.models)
        self.ch_images = dict(image.channels)
        self.chm = channel_module(image.target)    # channel step code of the image's arithmetic target
        self.ch = {name: self.chm.init(img) for name, img in self.ch_images.items()}
        self.crs, self.dep, self.spd = self.ch["course"], self.ch["depth"], self.ch["surge"]
        self.seg = np.zeros((MAX_ITEMS + 1, 8), dtype=dt)
        self.n_seg = 0
        self.mission_kind = 0
        self._load_segments(image.segments, image.mission_kind)
        self.sens = np.zeros(len(SENSOR_FIELDS), dtype=dt)     # last usable frame
        self.ref = np.zeros(7, dtype=dt)                        # x y z psi u r zdot of the reference point
        self.err = np.zeros(4, dtype=dt)                        # x_e y_e psi_e z_e
        self.cmd = np.zeros(3, dtype=dt)                        # u r zdot commands
        self.out = np.zeros(len(ACTUATOR_FIELDS), dtype=dt)     # last actuator outputs
        self.telemetry = np.zeros(len(TELEMETRY_FIELDS), dtype=np.float64)
        self._img_vals = np.array(image.param_values, dtype=np.float64)
        self.sns_lim = np.zeros(len(SENSOR_FIELDS))
        self.sns_abs = np.zeros(len(SENSOR_FIELDS))
        self.sns_ok = np.zeros(len(SENSOR_FIELDS), dtype=bool)
        # per-tick bounds, SENSOR_FIELDS order: bound = sns_jrate * dt + sns_jtol (set by _pull_params)
        self.sns_jrate = np.zeros(len(SENSOR_FIELDS))
        self.sns_jtol = np.zeros(len(SENSOR_FIELDS))
        self.sns_jlim = np.zeros(len(SENSOR_FIELDS))
        # overflow counters that can count: the float targets' are structurally zero (IEEE floats do not
        # saturate), so the telemetry sums only the fixed-point and analog ones; a channel state that keeps
        # its own total (``ovf_total``, the C fixed-point build) is read instead of summed
        counting = [c for c in self.ch.values()
                    if getattr(c, "overflow", None) is not None and not _float_target(image.target)]
        self._ovf_totals = tuple(c for c in counting if hasattr(c, "ovf_total"))
        self._ovf_counts = tuple(c.overflow.counts for c in counting if not hasattr(c, "ovf_total"))
        self._pull_params()
        reset(self)

    def _load_segments(self, segments, kind):
        n = segments.shape[0]
        if not 1 <= n <= self.seg.shape[0]:
            raise ValueError(f"mission has {n} segments; the firmware holds 1..{self.seg.shape[0]}")
        self.seg[...] = 0
        self.seg[:n] = segments
        self.n_seg = n
        self.mission_kind = int(kind)

    def _pull_params(self):
        v = self.params.values
        g = lambda name: float(v[_P[name]])  # noqa: E731
        self.kx, self.ky, self.kpsi, self.kz = g("PF_KX"), g("PF_KY"), g("PF_KPSI"), g("PF_KZ")
        self.r0 = g("PF_R0")
        self.u_cmd_min, self.u_cmd_max = g("PF_U_MIN"), g("PF_U_MAX")
        self.r_cmd_max, self.zdot_cmd_max = g("PF_R_MAX"), g("PF_ZDOT_MAX")
        self.zdot_mode = int(g("DEP_ZDOT_MODE"))
        self.surf_max = g("ACT_SURF_MAX")
        self.rpm_min, self.rpm_max = g("ACT_RPM_MIN"), g("ACT_RPM_MAX")
        self.spd_unit = float(self._img_vals[_P["SPD_U_UNIT"]])    # the surge image's scaling (set at build)
        self.adp_min_speed = g("ADP_MIN_SPEED")
        self.wd_stale = int(g("WD_STALE_TICKS"))
        self.wd_recov = int(g("WD_RECOV_TICKS"))
        self.wd_resume = g("WD_RESUME") >= 0.5
        self.sns_speed, self.sns_rate, self.sns_pos = g("SNS_SPEED_MAX"), g("SNS_RATE_MAX"), g("SNS_POS_MAX")
        self.sns_zmin, self.sns_zmax = g("SNS_DEPTH_MIN"), g("SNS_DEPTH_MAX")
        self.sns_tilt, self.sns_zdot = g("SNS_TILT_MAX"), g("SNS_ZDOT_MAX")
        # |sensor| limits in SENSOR_FIELDS order for the sensor check's fast path (depth: its own window;
        # psi: 1e4 rad, a wrapped-angle sanity bound); clipped to the largest double so inf never passes
        big = float(np.finfo(np.float64).max)
        lims = (self.sns_speed,) * 3 + (self.sns_rate,) * 3 + (self.sns_pos,) * 2 + (big,) + \
               (self.sns_tilt,) * 2 + (1e4, self.sns_zdot, self.sns_rate)
        self.sns_lim[...] = [min(float(x), big) for x in lims]
        self.sns_acc, self.sns_angacc = g("SNS_ACC_MAX"), g("SNS_ANGACC_MAX")
        self.sns_vel_tol, self.sns_rate_tol = g("SNS_VEL_TOL"), g("SNS_RATE_TOL")
        self.sns_pos_tol, self.sns_att_tol = g("SNS_POS_TOL"), g("SNS_ATT_TOL")
        # depth (index 8): no element bound, its difference rate is checked against SNS_ZDOT_MAX instead
        self.sns_jrate[...] = (self.sns_acc,) * 3 + (self.sns_angacc,) * 3 + (self.sns_speed,) * 2 + (0.0,) + \
                              (self.sns_rate,) * 3 + (self.sns_acc, self.sns_angacc)
        self.sns_jtol[...] = (self.sns_vel_tol,) * 3 + (self.sns_rate_tol,) * 3 + (self.sns_pos_tol,) * 2 + (big,) + \
                             (self.sns_att_tol,) * 3 + (self.sns_vel_tol, self.sns_rate_tol)
        self.sns_jlim_n = 0      # sns_jlim holds the bounds for this many ticks since the last frame (0: none yet)
        self.param_version = self.params.version
        # rebuild parameters differing from the channel images' snapshot
        self.rebuild_pending = bool(np.any(_REBUILD & (v != self._img_vals)))


#: targets whose whole vehicle step can run in C (firmware_py/c/vehicle.c)
_C_SHELL_TARGETS = tuple(t.name for t in TARGETS.values() if t.c_shell)


def init(image, params: ParamTable | None = None, shell: str = "auto") -> VehicleState:
    """Allocate the firmware state for ``image`` (firmware ``init``); mode BOOT.

    Parameters
    ----------
    image : VehicleImage
    params : ParamTable, optional
        The live parameter table to watch; default the table the image was built from.
    shell : {"auto", "c", "python"}
        Who runs the vehicle step around the channels: "auto" is C for the native targets (c-f32, c-fx32:
        :class:`firmware_py.targets.native.NativeVehicleState`, one ctypes call per step) and Python
        otherwise; "python" forces this module's step (the reference the C shell is tested against);
        "c" requires the C shell.
    """
    if shell not in ("auto", "c", "python"):
        raise ValueError(f"shell must be 'auto', 'c' or 'python', not {shell!r}")
    if shell != "python" and image.target in _C_SHELL_TARGETS:
        from ..targets.native import NativeVehicleState
        return NativeVehicleState(image, params)
    if shell == "c":
        raise ValueError(f"the C vehicle shell runs {' and '.join(_C_SHELL_TARGETS)} images, not {image.target!r}")
    return VehicleState(image, params)


def reset(state: VehicleState) -> None:
    """Firmware reset: channels to theta0, mode BOOT, disarmed, mission clock 0, faults and counters cleared."""
    for c in state.ch.values():
        state.chm.reset(c)
    state.mode = Mode.BOOT
    state.armed = False
    state.faults_active = 0
    state.faults_latched = 0
    state.tick = 0
    state.mission_t = 0.0
    state.mission_ticks = 0
    state.mission_clock = False
    state.mission_index = 0
    state.failsafe_from_mission = False
    state.bad_ticks = 0
    state.good_ticks = 0
    state.input_rejects = 0
    state.stale_ticks = 0
    state.watchdog_trips = 0
    state.overflow_count = 0
    state.adapting = False
    state.have_z = False
    state.z_prev = 0.0
    state.z_age = 0
    state.y_crs = state.y_dep = state.y_spd = 0.0
    state.ref[...] = 0
    state.err[...] = 0
    state.cmd[...] = 0
    _safe_outputs(state)
    state.telemetry[...] = 0
    _telemetry(state)


def _safe_outputs(st) -> None:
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
        # slow path: which fault (the first failing check, in this order)
        for i in range(14):
            if not math.isfinite(float(s[i])):
                return _F_NONFINITE
        sp, ra = st.sns_speed, st.sns_rate
        for i in (0, 1, 2):
            if abs(float(s[i])) > sp:
                return _F_RANGE
        for i in (3, 4, 5, 13):
            if abs(float(s[i])) > ra:
                return _F_RANGE
        if abs(float(s[6])) > st.sns_pos or abs(float(s[7])) > st.sns_pos:
            return _F_RANGE
        if z < st.sns_zmin or z > st.sns_zmax:
            return _F_RANGE
        if abs(float(s[9])) > st.sns_tilt or abs(float(s[10])) > st.sns_tilt:
            return _F_RANGE
        if abs(float(s[11])) > 1e4 or abs(float(s[12])) > st.sns_zdot:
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


def _track(c, y, u_applied, chm=dac) -> None:
    # channel follows the plant with frozen theta while its output is not applied (bumpless transfer)
    chm.step(c, y, y, adapt=False)
    c.u = u_applied
    c.u_raw = u_applied
    c.sat = 0


def step(state: VehicleState, sensors, fresh: bool, actuators_out) -> None:
    """One fixed firmware step.

    Parameters
    ----------
    state : VehicleState
    sensors : numpy.ndarray
        (14,) in :data:`SENSOR_FIELDS` order (ignored when ``fresh`` is False).
    fresh : bool
        False: no new sensor frame arrived this tick.
    actuators_out : numpy.ndarray
        (5,) receives [stern rudder, bow rudder, stern planes, bow planes (rad), shaft (RPM)]; always
        finite and within the actuator limits.
    """
    st = state
    if st.native_step is not None:       # the C shell (native targets): the whole step in one call
        st.native_step(st, sensors, fresh, actuators_out)
        return
    if st.params.version != st.param_version:
        st._pull_params()
    # --- sensor check and watchdog ---
    usable = False
    if fresh:
        bad = _check_sensors(st, sensors)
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
        zdot_diff = (z - st.z_prev) / (st.ts * st.z_age) if st.have_z else float(st.sens[12])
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
        st.mission_index = reference_at(st.seg, st.n_seg, st.mission_t, st.ref)
    st.adapting = False
    if mode == Mode.MISSION:
        if usable:
            ref = st.ref
            error_posture(float(s[6]), float(s[7]), float(s[8]), float(s[11]), float(ref[0]), float(ref[1]),
                          float(ref[2]), float(ref[3]), st.r0, st.err)
            pf_commands(st.err, float(ref[4]), float(ref[5]), float(ref[6]), st.kx, st.ky, st.kpsi, st.kz,
                        st.u_cmd_min, st.u_cmd_max, st.r_cmd_max, st.zdot_cmd_max, st.cmd)
            adapt = y_spd >= st.adp_min_speed
            st.adapting = adapt
            uc = st.chm.step(st.crs, y_crs, float(st.cmd[1]), adapt)
            ud = st.chm.step(st.dep, y_dep, float(st.cmd[2]), adapt)
            us = st.chm.step(st.spd, y_spd, float(st.cmd[0]), adapt) * st.spd_unit   # channel units -> RPM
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
            _track(st.spd, y_spd, float(st.out[4]) / st.spd_unit, st.chm)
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
        st.mission_t = st.mission_ticks * st.ts
    st.tick += 1


def _telemetry(st, act=None) -> None:
    t = st.telemetry
    s = st.sens
    t[0] = st.tick
    t[1] = st.tick * st.ts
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
    t[15] = wrap_pi(float(r[3]))
    t[19:23] = st.err
    t[23] = math.hypot(float(r[0]) - float(s[6]), float(r[1]) - float(s[7]))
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


def _parse_mode(value):
    if isinstance(value, str):
        try:
            return Mode[value.strip().upper()]
        except KeyError:
            return None
    try:
        return Mode(int(value))
    except (TypeError, ValueError):
        return None


def command(state: VehicleState, name: str, value=None) -> tuple:
    """Apply an operator command between steps; returns (ok, reason).

    Commands: ``arm`` (STANDBY only), ``disarm`` (any mode; MISSION -> STANDBY), ``mode`` with value
    STANDBY or MISSION (name or number; MISSION needs armed, STANDBY and no active fault),
    ``failsafe_test`` (active fault TEST -> FAILSAFE now), ``link_conflict`` (the node saw a second sender
    on one frame ID: active fault LINK_CONFLICT -> FAILSAFE now), ``reset`` (:func:`reset`: BOOT, disarmed, theta0,
    faults and counters cleared), ``mission_current`` with an item index (the mission clock jumps to that
    item's time).
    """
    st = state
    if name == "arm":
        if st.mode != Mode.STANDBY:
            return False, f"arm refused in {Mode(st.mode).name} (needs STANDBY)"
        if st.faults_active:
            return False, f"arm refused: active faults {Fault(st.faults_active)!r}"
        st.armed = True
        return True, ""
    if name == "disarm":
        st.armed = False
        if st.mode == Mode.MISSION:
            st.mode = Mode.STANDBY
        st.mission_clock = False
        st.failsafe_from_mission = False
        return True, ""
    if name == "mode":
        m = _parse_mode(value)
        if m is None or m not in (Mode.STANDBY, Mode.MISSION):
            return False, f"mode must be STANDBY or MISSION, got {value!r}"
        if m == Mode.STANDBY:
            if st.mode == Mode.MISSION:
                st.mode = Mode.STANDBY
                st.mission_clock = False
                return True, ""
            if st.mode == Mode.STANDBY:
                return True, ""
            return False, f"cannot command STANDBY from {Mode(st.mode).name}"
        if st.mode == Mode.MISSION:
            return True, ""
        if st.mode != Mode.STANDBY:
            return False, f"MISSION refused in {Mode(st.mode).name} (needs STANDBY)"
        if not st.armed:
            return False, "MISSION refused: not armed"
        if st.faults_active:
            return False, f"MISSION refused: active faults {Fault(st.faults_active)!r}"
        st.mode = Mode.MISSION
        st.mission_t = 0.0
        st.mission_ticks = 0
        st.mission_clock = True
        st.mission_index = 0
        return True, ""
    if name in ("failsafe_test", "link_conflict"):
        bit = int(Fault.TEST if name == "failsafe_test" else Fault.LINK_CONFLICT)
        st.faults_active |= bit
        st.faults_latched |= bit
        if st.mode != Mode.FAILSAFE:
            st.failsafe_from_mission = st.mode == Mode.MISSION
            st.mode = Mode.FAILSAFE
        _safe_outputs(st)
        return True, ""
    if name == "reset":
        reset(st)
        return True, ""
    if name == "mission_current":
        try:
            i = int(value)
        except (TypeError, ValueError):
            return False, f"mission item index {value!r} is not an integer"
        n_items = st.n_seg  # schedule rows, or waypoints (n - 1 legs + the last waypoint)
        if i != value or not 0 <= i < n_items:
            return False, f"mission item {value!r} outside 0..{n_items - 1}"
        st.mission_ticks = int(round(float(st.seg[i, 0]) / st.ts))
        st.mission_t = st.mission_ticks * st.ts
        st.mission_index = i
        return True, ""
    return False, f"unknown command {name!r} (known: {', '.join(COMMANDS)})"


def apply_params(state: VehicleState, params: ParamTable | None = None) -> tuple:
    """Between ticks: pick up parameter changes; rebuild channel images whose constants changed.

    A rebuilt channel gets a fresh filter state with theta0 of the new image (its initial model is
    unchanged). Returns (ok, reason); on a design error nothing changes.
    """
    from ..design.vehicle_image import CHANNEL_PREFIX, build_channel_image

    st = state
    if params is not None:
        st.params = params
    v = st.params.values
    changed = [PARAMS[i].name for i in np.flatnonzero(_REBUILD & (v != st._img_vals))]
    rebuild = set()
    for name in changed:
        if name == "ACT_SURF_MAX":
            rebuild.update(("course", "depth"))
        elif name in ("ACT_RPM_MIN", "ACT_RPM_MAX"):
            rebuild.add("surge")
        elif name in ("ADP_SAT_FREEZE", "ADP_INTEGRATOR", "ADP_SUBSTEPS"):
            rebuild.update(("course", "depth", "surge"))
        else:
            rebuild.update(ch for ch, pre in CHANNEL_PREFIX.items() if name.startswith(pre + "_"))
    try:
        new = {ch: build_channel_image(st.params, ch, st.models[ch], st.ts, st.image.target) for ch in rebuild}
    except ValueError as exc:
        return False, str(exc)
    for ch, img in new.items():
        st.ch_images[ch] = img
        st.ch[ch] = st.chm.init(img)
    st.crs, st.dep, st.spd = st.ch["course"], st.ch["depth"], st.ch["surge"]
    st._img_vals[:] = v
    st._pull_params()
    return True, ("rebuilt " + ", ".join(sorted(rebuild))) if rebuild else ""


def apply_mission(state: VehicleState, mission) -> tuple:
    """Between ticks: load a validated :class:`~.mission.MissionStore` into the preallocated table.

    Refused (ok False) while in MISSION, or when the mission asks more than the vehicle can do with the
    live parameters and tick (:meth:`~.mission.MissionStore.check`). Returns (ok, reason).
    """
    from ..guidance.reference import build_segments
    from .mission import MissionLimits

    if state.mode == Mode.MISSION:
        return False, "mission upload refused while in MISSION (command STANDBY first)"
    ok, why = mission.check(MissionLimits.from_params(state.params, state.ts))
    if not ok:
        return False, why
    seg = build_segments(mission.kind, mission.items, mission.start)
    try:
        state._load_segments(seg, mission.kind)
    except ValueError as exc:
        return False, str(exc)
    state.mission_t = 0.0
    state.mission_ticks = 0
    state.mission_index = 0
    return True, ""
