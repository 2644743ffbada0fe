"""Vehicle modes as stock ground stations name and set them: PX4's custom-mode layout.

**Choice.** HEARTBEAT says ``MAV_TYPE_SUBMARINE`` with ``MAV_AUTOPILOT_PX4`` and ``custom_mode`` in PX4's
layout (main mode in bits 16-23, sub mode in bits 24-31):

=========  ===================  =====================  ===============  ===============================
firmware   PX4 main / sub       pymavlink / MAVProxy   MAVSDK           set by
=========  ===================  =====================  ===============  ===============================
BOOT       0 / 0                UNKNOWN                UNKNOWN          (not settable)
STANDBY    AUTO / LOITER        LOITER                 HOLD             ``hold()``, ``pause_mission()``
MISSION    AUTO / MISSION       MISSION                MISSION          ``start_mission()``
FAILSAFE   AUTO / LAND          LAND                   LAND             DO_SET_MODE 1 4 6: failsafe test
=========  ===================  =====================  ===============  ===============================

**Why** (measured: pymavlink 2.4.50, MAVProxy 1.8.75, MAVSDK 4.1.0). pymavlink's ``mode_string_v10`` /
``mode_mapping`` (MAVProxy's names and ``mode NAME``) use PX4's table for a PX4 autopilot, else a table by
vehicle type alone (ArduSub's: our old 1, 2 showed as ACRO, ALT_HOLD). MAVSDK decodes ArduPilot's copter
table for ARDUPILOTMEGA and PX4's layout for anything else, and sets modes by DO_SET_MODE param2 = PX4 main,
param3 = sub mode (``start_mission()`` MISSION, ``hold()``/``pause_mission()`` HOLD); for ArduPilot it has
no submarine table (``arm()``/``start_mission()`` fail in the client, then abort with std::future_error).
PX4's layout is the only one both name; standard modes (AVAILABLE_MODES, CURRENT_MODE) neither decodes.
Known limit: MAVProxy's ``mode MISSION`` fails in the client for any PX4 autopilot (pymavlink's
``set_mode_px4`` gets ``px4_map``'s tuple: "required argument is not a float"); ``long DO_SET_MODE 1 4 4``
works. STANDBY is HOLD: what a GCS's Hold / pause asks for. FAILSAFE is LAND, PX4's "stop and come down",
nearest to what the firmware does (surfaces neutral, shaft at minimum: the vehicle rises). Cost: a
PX4-aware GCS (QGroundControl) also looks for PX4's own parameters.

Mode commands: DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED, param2 main, param3 sub) and the
SET_MODE message (full ``custom_mode``) mean the same; both go through :func:`firmware_py.vehicle.command`.
SYS_STATUS carries ``MAV_SYS_STATUS_PREARM_CHECK`` (present, enabled, healthy when the firmware would
accept ``arm``: MAVSDK's ``is_armable``) and GEOFENCE healthy but not present (MAVProxy starts with the
fence "healthy" and announces "fence breach" when the first SYS_STATUS lacks that health bit).
"""
from __future__ import annotations

import math

from firmware_py import vehicle

__all__ = ["MAV_TYPE_SUBMARINE", "MAV_AUTOPILOT_PX4", "custom_mode", "split_custom_mode", "heartbeat_mode",
           "mode_name", "firmware_mode", "requested_mode", "prearm_ok", "sys_status_bits", "SETTABLE",
           "PREARM_BIT", "GEOFENCE_BIT"]

MAV_TYPE_SUBMARINE = 12
MAV_AUTOPILOT_PX4 = 12
_CUSTOM_MODE_ENABLED, _SAFETY_ARMED, _GUIDED_ENABLED, _AUTO_ENABLED = 1, 128, 8, 4
_STATE = {vehicle.Mode.BOOT: 1, vehicle.Mode.STANDBY: 3, vehicle.Mode.MISSION: 4, vehicle.Mode.FAILSAFE: 5}

# PX4 px4_custom_mode.h
PX4_MAIN_AUTO = 4
PX4_SUB_LOITER, PX4_SUB_MISSION, PX4_SUB_LAND = 3, 4, 6

#: firmware mode -> (PX4 main mode, sub mode, the name pymavlink/MAVProxy show)
_REPORTED = {
    vehicle.Mode.BOOT: (0, 0, "UNKNOWN"),
    vehicle.Mode.STANDBY: (PX4_MAIN_AUTO, PX4_SUB_LOITER, "LOITER"),
    vehicle.Mode.MISSION: (PX4_MAIN_AUTO, PX4_SUB_MISSION, "MISSION"),
    vehicle.Mode.FAILSAFE: (PX4_MAIN_AUTO, PX4_SUB_LAND, "LAND"),
}

#: (main, sub) a ground station may ask for -> firmware command (name, value)
SETTABLE = {
    (PX4_MAIN_AUTO, PX4_SUB_LOITER): ("mode", "STANDBY"),
    (PX4_MAIN_AUTO, PX4_SUB_MISSION): ("mode", "MISSION"),
    (PX4_MAIN_AUTO, PX4_SUB_LAND): ("failsafe_test", None),
}


def custom_mode(main: int, sub: int) -> int:
    """PX4 ``custom_mode`` from main and sub mode."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def split_custom_mode(cm: int) -> tuple:
    """(main, sub) of a PX4 ``custom_mode``."""
    return (int(cm) >> 16) & 0xFF, (int(cm) >> 24) & 0xFF


def heartbeat_mode(mode, armed: bool) -> tuple:
    """HEARTBEAT (type, autopilot, base_mode, custom_mode, system_status) for a firmware mode."""
    m = vehicle.Mode(int(mode))
    main, sub, _ = _REPORTED[m]
    base = _CUSTOM_MODE_ENABLED
    if armed:
        base |= _SAFETY_ARMED
    if m == vehicle.Mode.MISSION:
        base |= _AUTO_ENABLED | _GUIDED_ENABLED
    return MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_PX4, base, custom_mode(main, sub), _STATE[m]


def mode_name(cm: int) -> str:
    """The name a ground station shows for ``custom_mode`` (as pymavlink's PX4 table), else ``Mode(n)``."""
    mm = firmware_mode(cm)
    return _REPORTED[mm][2] if mm is not None else f"Mode({int(cm)})"


def firmware_mode(cm: int):
    """The firmware :class:`~firmware_py.vehicle.Mode` a reported ``custom_mode`` stands for, or None."""
    for m, (main, sub, _) in _REPORTED.items():
        if custom_mode(main, sub) == int(cm):
            return m
    return None


def _whole(v, lo, hi):
    """``v`` as an int when it is a finite whole number in [lo, hi], else None."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(f) or f != math.floor(f) or not lo <= f <= hi:
        return None
    return int(f)


def requested_mode(base_mode, main, sub) -> tuple:
    """A mode request (DO_SET_MODE params 1-3, or SET_MODE split) -> ((command, value) or None, reason).

    ``base_mode`` must carry CUSTOM_MODE_ENABLED; (main, sub) must be one of :data:`SETTABLE`.
    """
    b, mn, sb = _whole(base_mode, 0, 255), _whole(main, 0, 255), _whole(sub, 0, 255)
    if b is None or mn is None or sb is None:
        return None, f"mode request needs whole numbers 0..255, got {base_mode!r}, {main!r}, {sub!r}"
    if not b & _CUSTOM_MODE_ENABLED:
        return None, "DO_SET_MODE needs base mode CUSTOM_MODE_ENABLED"
    cmd = SETTABLE.get((mn, sb))
    if cmd is None:
        return None, (f"mode {mn}/{sb} not settable: AUTO (4) / LOITER 3 = STANDBY, MISSION 4, "
                      "LAND 6 = failsafe test")
    return cmd, ""


def prearm_ok(mode, armed: bool, faults_active: int) -> bool:
    """True when the firmware would accept ``arm`` (STANDBY, no active fault), or is armed in MISSION.

    The same rule as ``arm`` in :func:`firmware_py.vehicle.command` (tests hold the two together).
    """
    if int(faults_active):
        return False
    m = int(mode)
    return m == vehicle.Mode.STANDBY or (m == vehicle.Mode.MISSION and bool(armed))


# MAV_SYS_STATUS_SENSOR bits
_GYRO, _MAG, _ABS_PRESSURE, _GPS, _MOTORS, _GEOFENCE, _AHRS, _PREARM = (1, 4, 8, 32, 32768, 1048576, 2097152,
                                                                         268435456)
_SENSORS = _GYRO | _MAG | _ABS_PRESSURE | _GPS | _MOTORS | _AHRS
PREARM_BIT, GEOFENCE_BIT = _PREARM, _GEOFENCE
_SENSOR_HEALTH_LOSS = _GYRO | _MAG | _ABS_PRESSURE | _GPS | _AHRS


def sys_status_bits(mode, armed: bool, faults_active: int) -> tuple:
    """SYS_STATUS (present, enabled, health) sensor bit sets.

    Present and enabled: gyro, mag, abs pressure (depth), GPS (position), motor outputs, AHRS, pre-arm
    check. Health: sensors cleared while SENSOR_LOSS is active, motors while CHANNEL is; pre-arm healthy
    when :func:`prearm_ok`; GEOFENCE healthy (there is no fence to breach).
    """
    present = _SENSORS | _PREARM
    health = _SENSORS | _GEOFENCE
    if faults_active & vehicle.Fault.SENSOR_LOSS:
        health &= ~_SENSOR_HEALTH_LOSS
    if faults_active & vehicle.Fault.CHANNEL:
        health &= ~_MOTORS
    if prearm_ok(mode, armed, faults_active):
        health |= _PREARM
    return present, present, health
