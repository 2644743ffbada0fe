"""Vehicle application layer (PX4-style, around the pure step of :mod:`.control`): what runs between ticks.

:func:`init` allocates the state (the Python step, or the C shell :class:`firmware_py.targets.c_vehicle.NativeVehicleState`
when the target has ``c_shell``), picks up the parameters and resets; :func:`step` picks up the scalar parameters
(gains, limits, watchdog ticks, thresholds) when ``params.version`` changed, then runs the step. A changed
*rebuild* parameter (a channel image constant) only raises ``rebuild_pending``: this layer designs no image. The
caller asks :func:`rebuild_request`, builds the images and hands them in (:func:`install_channel_images`;
:func:`firmware_py.design.rebuild.apply_params` does all three). :func:`command` and :func:`apply_mission`.
"""
from __future__ import annotations

import numpy as np

from ..guidance.reference import build_segments
from ..params import PARAMS, ParamTable
from ..targets.registry import TARGETS, get_target
from . import control, control_fx
from .control import VehicleState, _safe_outputs, reset
from .layout import Fault, Mode
from .mission import MissionLimits, item_index

__all__ = ["VehicleState", "init", "reset", "step", "command", "pull_params", "rebuild_request",
           "install_channel_images", "apply_mission", "COMMANDS"]

COMMANDS = ("arm", "disarm", "mode", "failsafe_test", "link_conflict", "reset", "mission_current")

_P = {p.name: i for i, p in enumerate(PARAMS)}
_REBUILD = np.array([p.rebuild for p in PARAMS])


def pull_params(st: VehicleState) -> None:
    """Copy the live table's scalar parameters into the state; changed rebuild parameters set ``rebuild_pending``."""
    v = st.params.values
    rnd = st._r                          # the f32 shell holds its parameters in float32
    g = lambda name: rnd(float(v[_P[name]]))  # noqa: E731
    st.kx, st.ky, st.kpsi, st.kz = g("PF_KX"), g("PF_KY"), g("PF_KPSI"), g("PF_KZ")
    st.r0 = g("PF_R0")
    st.u_cmd_min, st.u_cmd_max = g("PF_U_MIN"), g("PF_U_MAX")
    st.r_cmd_max, st.zdot_cmd_max = g("PF_R_MAX"), g("PF_ZDOT_MAX")
    st.zdot_mode = int(g("DEP_ZDOT_MODE"))
    st.surf_max = g("ACT_SURF_MAX")
    st.rpm_min, st.rpm_max = g("ACT_RPM_MIN"), g("ACT_RPM_MAX")
    st.spd_unit = rnd(float(st._img_vals[_P["SPD_U_UNIT"]]))    # the surge image's scaling (set at build)
    st.adp_min_speed = g("ADP_MIN_SPEED")
    st.wd_stale = int(g("WD_STALE_TICKS"))
    st.wd_recov = int(g("WD_RECOV_TICKS"))
    st.wd_resume = g("WD_RESUME") >= 0.5
    st.sns_speed, st.sns_rate, st.sns_pos = g("SNS_SPEED_MAX"), g("SNS_RATE_MAX"), g("SNS_POS_MAX")
    st.sns_zmin, st.sns_zmax = g("SNS_DEPTH_MIN"), g("SNS_DEPTH_MAX")
    st.sns_tilt, st.sns_zdot = g("SNS_TILT_MAX"), g("SNS_ZDOT_MAX")
    # |sensor| limits in SENSOR_FIELDS order for the sensor check's fast path (depth: its own window;
    # psi: 1e4 rad, a wrapped-angle sanity bound); clipped to the largest double (float32: float) so inf never
    # passes
    big = float(np.finfo(st.sns_lim.dtype).max)
    lims = (st.sns_speed,) * 3 + (st.sns_rate,) * 3 + (st.sns_pos,) * 2 + (big,) + \
           (st.sns_tilt,) * 2 + (1e4, st.sns_zdot, st.sns_rate)
    st.sns_lim[...] = [min(float(x), big) for x in lims]
    st.sns_acc, st.sns_angacc = g("SNS_ACC_MAX"), g("SNS_ANGACC_MAX")
    st.sns_vel_tol, st.sns_rate_tol = g("SNS_VEL_TOL"), g("SNS_RATE_TOL")
    st.sns_pos_tol, st.sns_att_tol = g("SNS_POS_TOL"), g("SNS_ATT_TOL")
    # depth (index 8): no element bound, its difference rate is checked against SNS_ZDOT_MAX instead
    st.sns_jrate[...] = (st.sns_acc,) * 3 + (st.sns_angacc,) * 3 + (st.sns_speed,) * 2 + (0.0,) + \
                        (st.sns_rate,) * 3 + (st.sns_acc, st.sns_angacc)
    st.sns_jtol[...] = (st.sns_vel_tol,) * 3 + (st.sns_rate_tol,) * 3 + (st.sns_pos_tol,) * 2 + (big,) + \
                       (st.sns_att_tol,) * 3 + (st.sns_vel_tol, st.sns_rate_tol)
    st.sns_jlim_n = 0      # sns_jlim holds the bounds for this many ticks since the last frame (0: none yet)
    if st.shell_math == "fx":                         # the integer shell: its parameters as words
        control_fx.pull_words(st, lambda name: float(v[_P[name]]))
    st.param_version = st.params.version
    st.rebuild_pending = bool(rebuild_request(st))     # rebuild parameters differing from the images' snapshot


def init(image, params: ParamTable | None = None, shell: str = "auto") -> VehicleState:
    """Allocate the firmware state for ``image`` (firmware ``init``), pick up the parameters, reset; mode BOOT.

    Parameters
    ----------
    image : VehicleImage
    params : ParamTable, optional
        The live parameter table to watch; default the table the image was built from.
    shell : {"auto", "c", "python"}
        Who runs the vehicle step around the channels: "auto" is C for the targets with ``c_shell``
        (:class:`firmware_py.targets.c_vehicle.NativeVehicleState`, one ctypes call per step), else Python;
        "python" forces :mod:`.control`'s step (the reference the C shell is tested against); "c" requires C.
    """
    if shell not in ("auto", "c", "python"):
        raise ValueError(f"shell must be 'auto', 'c' or 'python', not {shell!r}")
    if shell != "python" and get_target(image.target).c_shell:
        from ..targets.c_vehicle import NativeVehicleState     # loaded only when a C shell is asked for
        st = NativeVehicleState(image, params)
    elif shell == "c":
        shells = " and ".join(t.name for t in TARGETS.values() if t.c_shell)
        raise ValueError(f"the C vehicle shell runs {shells} images, not {image.target!r}")
    else:
        st = VehicleState(image, params)
    pull_params(st)
    reset(st)
    return st


def step(state: VehicleState, sensors, fresh: bool, actuators_out) -> None:
    """One fixed firmware step: the parameter pick-up when the table changed, then the control step.

    Arguments as :func:`.control.step`; the C shell (``state.native_step``) runs the whole step in one call.
    """
    if state.params.version != state.param_version:
        pull_params(state)
    if state.native_step is not None:       # the C shell (native targets): the whole step in one call
        state.native_step(state, sensors, fresh, actuators_out)
    else:
        control.step(state, sensors, fresh, actuators_out)


def _parse_mode(value):
    try:
        return Mode[value.strip().upper()] if isinstance(value, str) else Mode(int(value))
    except (KeyError, TypeError, ValueError):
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
            if st.mode not in (Mode.MISSION, Mode.STANDBY):
                return False, f"cannot command STANDBY from {Mode(st.mode).name}"
            st.mode = Mode.STANDBY          # (in STANDBY the mission clock is already stopped)
            st.mission_clock = False
            return True, ""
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
        i, why = item_index(value, st.n_seg)   # schedule rows, or waypoints (n - 1 legs + the last waypoint)
        if i is None:
            return False, why
        st.mission_ticks = int(round(float(st.seg[i, 0]) / st.ts))
        st.mission_t = st._r(st._r(st.mission_ticks) * st._ts)
        st.mission_index = i
        return True, ""
    return False, f"unknown command {name!r} (known: {', '.join(COMMANDS)})"


def rebuild_request(state: VehicleState, params: ParamTable | None = None) -> tuple:
    """Between ticks: names of the rebuild parameters whose live values differ from the channel images'
    (``params`` replaces the watched table first); the caller answers with :func:`install_channel_images`."""
    if params is not None:
        state.params = params
    v = state.params.values
    return tuple(PARAMS[i].name for i in np.flatnonzero(_REBUILD & (v != state._img_vals)))


def install_channel_images(state: VehicleState, images: dict) -> None:
    """Between ticks: hand in channel images ({channel: image}, maybe empty) built for the live parameters: a
    fresh filter state with theta0 of each, the live table becomes the images' snapshot, parameters picked up."""
    st = state
    for ch, img in images.items():
        st.ch_images[ch] = img
        st.ch[ch] = st.chm.init(img)
    st.crs, st.dep, st.spd = st.ch["course"], st.ch["depth"], st.ch["surge"]
    st._img_vals[:] = st.params.values
    pull_params(st)


def apply_mission(state: VehicleState, mission) -> tuple:
    """Between ticks: load a validated :class:`~.mission.MissionStore` into the preallocated table.

    Refused (ok False) while in MISSION, or when the mission asks more than the vehicle can do with the
    live parameters and tick (:meth:`~.mission.MissionStore.check`). Returns (ok, reason).
    """
    if state.mode == Mode.MISSION:
        return False, "mission upload refused while in MISSION (command STANDBY first)"
    ok, why = mission.check(MissionLimits.from_params(state.params, state.ts))
    if not ok:
        return False, why
    seg = build_segments(mission.kind, mission.items, mission.start)
    try:
        state.load_segments(seg, mission.kind)
    except ValueError as exc:
        return False, str(exc)
    state.mission_t = 0.0
    state.mission_ticks = 0
    state.mission_index = 0
    return True, ""
