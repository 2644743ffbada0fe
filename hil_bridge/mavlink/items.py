"""Mission items as MAVLink carries them, and their meaning for this vehicle.

An item is a :class:`MissionItem` with the fields of MISSION_ITEM_INT (params and z float32, x/y int32).
The vehicle understands three commands (all others -> ``MAV_MISSION_UNSUPPORTED``):

=====================  =========================  ===================================================
command                frame                      meaning
=====================  =========================  ===================================================
MAV_CMD_NAV_WAYPOINT   GLOBAL_RELATIVE_ALT_INT    timed waypoint (Table 4-5): **param1 = arrival time
(16)                   (6) or GLOBAL_INT (5)      t_s** in seconds from mission start (not a hold
                                                  time); x, y = lat, lon degE7 about the home point
                                                  (:mod:`.geo`); z = relative altitude in m, i.e.
                                                  -depth (frame 5: altitude above MSL, depth =
                                                  home alt - z). param2-4 are stored and echoed,
                                                  not used (the firmware's path follower has no
                                                  acceptance radius or yaw).
MAV_CMD_DO_CHANGE_SPEED any                       accepted and echoed; ignored (the leg speed follows
(178)                                             from the arrival times). MAVSDK inserts one after a
                                                  waypoint that has a speed.
MAV_CMD_USER_1         MISSION (2)                schedule row (Table 4-4): param1 t_s, param2 course
(31010)                                           rate rad/s, param3 depth rate ft/s, param4 speed
                                                  ft/s; row 0's x, y, z give the reference point's
                                                  start (lat/lon degE7, -depth m), heading 0.
=====================  =========================  ===================================================

A mission is all waypoints (plus speed items) or all schedule rows. Errors and their MAV_MISSION_RESULT:
frame not allowed for the command -> ``UNSUPPORTED_FRAME``; unknown command -> ``UNSUPPORTED``; param1 not
finite, negative, or not after the previous item's time -> ``INVALID_PARAM1``; schedule speed outside
[0, 10] ft/s -> ``INVALID_PARAM4``; latitude outside +-90 deg -> ``INVALID_PARAM5_X``; longitude outside
+-180 deg -> ``INVALID_PARAM6_Y``; z not finite or depth outside [SNS_DEPTH_MIN, SNS_DEPTH_MAX] ft ->
``INVALID_PARAM7``; mixed kinds, fewer than 2 waypoints or a first schedule row not at t = 0 -> ``INVALID``;
more than :data:`~firmware_py.vehicle.mission.MAX_ITEMS` waypoints or rows -> ``NO_SPACE``; mission_type
fence or rally -> ``UNSUPPORTED``; current / autocontinue not 0 or 1 -> ``INVALID``. The mission store's
plausibility (:class:`~firmware_py.vehicle.mission.MissionLimits`: leg speed, minimum interval, depth,
rates) applies to the whole upload; its refusals name the item's seq: interval -> ``INVALID_PARAM1``,
schedule course rate / depth rate / speed -> ``INVALID_PARAM2`` / ``INVALID_PARAM3`` / ``INVALID_PARAM4``,
depth -> ``INVALID_PARAM7``, position -> ``INVALID_PARAM5_X`` / ``INVALID_PARAM6_Y``, leg speed ->
``INVALID``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from firmware_py.vehicle.mission import (DEFAULT_LIMITS, KIND_SCHEDULE, KIND_WAYPOINTS, MAX_ITEMS, MissionError,
                                         MissionLimits, MissionStore, ScheduleRow, Waypoint)

from .geo import FT, Home

__all__ = ["MissionItem", "ItemError", "CMD_WAYPOINT", "CMD_CHANGE_SPEED", "CMD_SCHEDULE_ROW",
           "FRAME_GLOBAL_INT", "FRAME_GLOBAL_RELATIVE_ALT_INT", "FRAME_MISSION", "check_item", "items_to_store",
           "store_to_items", "f32"]

CMD_WAYPOINT = 16
CMD_CHANGE_SPEED = 178
CMD_SCHEDULE_ROW = 31010
FRAME_MISSION = 2
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6

# MAV_MISSION_RESULT values (common.xml)
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4 = 6, 7, 8, 9
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 10, 11, 12
INVALID_SEQUENCE, DENIED = 13, 14

#: the depth window of the default limits (SNS_DEPTH_MIN / SNS_DEPTH_MAX defaults); uploads use the live values
DEPTH_MIN_FT, DEPTH_MAX_FT = DEFAULT_LIMITS.depth_min_ft, DEFAULT_LIMITS.depth_max_ft

# MissionError.field of the mission store -> MAV_MISSION_RESULT
_FIELD_RESULT = {"t_s": INVALID_PARAM1, "course_rate_rps": INVALID_PARAM2, "depth_rate_fps": INVALID_PARAM3,
                 "speed_fps": INVALID_PARAM4, "x_ft": INVALID_PARAM5_X, "y_ft": INVALID_PARAM6_Y,
                 "z_ft": INVALID_PARAM7, "depth": INVALID_PARAM7, "count": NO_SPACE}


def f32(v) -> float:
    """``v`` rounded to float32 (what a MAVLink float field carries), as a Python float."""
    return float(np.float32(v))


class MissionItem(NamedTuple):
    """The fields of MISSION_ITEM_INT (without the target ids)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @classmethod
    def from_msg(cls, m) -> "MissionItem":
        """From a pymavlink MISSION_ITEM_INT message."""
        return cls(int(m.seq), int(m.frame), int(m.command), int(m.current), int(m.autocontinue), float(m.param1),
                   float(m.param2), float(m.param3), float(m.param4), int(m.x), int(m.y), float(m.z),
                   int(getattr(m, "mission_type", 0)))


class ItemError(ValueError):
    """An item the vehicle refuses: ``result`` is the MAV_MISSION_RESULT, the message says why."""

    def __init__(self, result: int, message: str):
        super().__init__(message)
        self.result = result


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def item_depth_ft(item: MissionItem, home: Home) -> float:
    """Depth (ft, down) of a global item."""
    if item.frame == FRAME_GLOBAL_INT:
        return (home.alt_m - item.z) / FT
    return -item.z / FT


def check_item(item: MissionItem, prev: MissionItem | None, first_kind: int | None) -> int:
    """Check one item as it arrives; returns its kind (KIND_WAYPOINTS, KIND_SCHEDULE or -1 for a speed item).

    Raises
    ------
    ItemError
        With the MAV_MISSION_RESULT for the first problem found.
    """
    s = item.seq
    if item.mission_type != 0:
        raise ItemError(UNSUPPORTED, f"item {s}: only mission_type MISSION is supported")
    if item.current not in (0, 1) or item.autocontinue not in (0, 1):
        raise ItemError(INVALID, f"item {s}: current and autocontinue must be 0 or 1")
    if item.command == CMD_CHANGE_SPEED:
        if first_kind == KIND_SCHEDULE:
            raise ItemError(INVALID, f"item {s}: DO_CHANGE_SPEED in a schedule mission")
        return -1
    if item.command == CMD_WAYPOINT:
        kind = KIND_WAYPOINTS
        if item.frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            raise ItemError(UNSUPPORTED_FRAME, f"item {s}: NAV_WAYPOINT needs frame GLOBAL_INT or "
                                               f"GLOBAL_RELATIVE_ALT_INT, got {item.frame}")
    elif item.command == CMD_SCHEDULE_ROW:
        kind = KIND_SCHEDULE
        if item.frame != FRAME_MISSION:
            raise ItemError(UNSUPPORTED_FRAME, f"item {s}: schedule row (USER_1) needs frame MISSION, got {item.frame}")
    else:
        raise ItemError(UNSUPPORTED, f"item {s}: command {item.command} not supported "
                                     "(NAV_WAYPOINT, DO_CHANGE_SPEED, USER_1 schedule row)")
    if first_kind is not None and first_kind != kind:
        raise ItemError(INVALID, f"item {s}: waypoints and schedule rows cannot be mixed")
    if not (_finite(item.param1) and item.param1 >= 0.0):
        raise ItemError(INVALID_PARAM1, f"item {s}: param1 (time, s) = {item.param1!r} must be finite and >= 0")
    if prev is not None and not item.param1 > prev.param1:
        raise ItemError(INVALID_PARAM1, f"item {s}: time {item.param1:g} s is not after item {prev.seq} "
                                        f"({prev.param1:g} s)")
    if kind == KIND_SCHEDULE:
        for name, v in (("param2", item.param2), ("param3", item.param3), ("param4", item.param4)):
            if not _finite(v):
                raise ItemError(INVALID_PARAM4 if name == "param4" else INVALID, f"item {s}: {name} not finite")
        if not 0.0 <= item.param4 <= 10.0:
            raise ItemError(INVALID_PARAM4, f"item {s}: speed {item.param4:g} ft/s outside [0, 10]")
        if prev is None and item.param1 != 0.0:
            raise ItemError(INVALID, f"item {s}: the first schedule row must be at t = 0")
        if prev is not None:
            return kind
    if not -900_000_000 <= item.x <= 900_000_000:
        raise ItemError(INVALID_PARAM5_X, f"item {s}: latitude {item.x * 1e-7:g} deg outside +-90")
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        raise ItemError(INVALID_PARAM6_Y, f"item {s}: longitude {item.y * 1e-7:g} deg outside +-180")
    if not _finite(item.z):
        raise ItemError(INVALID_PARAM7, f"item {s}: z = {item.z!r} is not finite")
    return kind


def items_to_store(items, home: Home, limits: MissionLimits | None = None) -> tuple:
    """Items (uploaded, in seq order) -> (MissionStore, waypoint_seqs).

    ``waypoint_seqs[i]`` is the seq of the item that holds waypoint (or schedule row) i, so the firmware's
    item index maps back to the uploaded numbering for MISSION_CURRENT. ``limits``: the plausibility
    limits (default :data:`~firmware_py.vehicle.mission.DEFAULT_LIMITS`; the vehicle passes its live ones).

    Raises
    ------
    ItemError
    """
    lim = DEFAULT_LIMITS if limits is None else limits
    prev = None
    kind = None
    wps, seqs = [], []
    start = None
    for it in items:
        k = check_item(it, prev, kind)
        if k == -1:
            continue
        kind = k
        prev = it
        seqs.append(it.seq)
        if k == KIND_WAYPOINTS:
            x, y = home.int_to_ft(it.x, it.y)
            z = _depth(it, home, lim)
            wps.append(Waypoint(it.param1, x, y, z))
        else:
            if start is None:
                x, y = home.int_to_ft(it.x, it.y)
                start = (x, y, _depth(it, home, lim), 0.0)
            wps.append(ScheduleRow(it.param1, it.param2, it.param3, it.param4))
    if kind is None:
        raise ItemError(INVALID, "the mission holds no waypoint or schedule row")
    if len(wps) > MAX_ITEMS:
        raise ItemError(NO_SPACE, f"{len(wps)} items; the mission store holds {MAX_ITEMS}")
    try:
        if kind == KIND_WAYPOINTS:
            store = MissionStore.waypoints(wps, lim)
        else:
            store = MissionStore.schedule(wps, start, lim)
    except MissionError as exc:
        result = _FIELD_RESULT.get(exc.field, INVALID)
        if exc.index is not None and 0 <= exc.index < len(seqs):
            raise ItemError(result, f"item {seqs[exc.index]}: {exc}") from None
        raise ItemError(result, str(exc)) from None
    return store, tuple(seqs)


def _depth(it, home, lim=DEFAULT_LIMITS):
    z = item_depth_ft(it, home)
    if not lim.depth_min_ft <= z <= lim.depth_max_ft:
        raise ItemError(INVALID_PARAM7, f"item {it.seq}: depth {z:g} ft outside [{lim.depth_min_ft:g}, "
                                        f"{lim.depth_max_ft:g}] ft (SNS_DEPTH_MIN/MAX)")
    return z


def store_to_items(store: MissionStore, home: Home) -> tuple:
    """A mission store as items (what a download returns when nothing was uploaded); float32-rounded."""
    out = []
    if store.kind == KIND_WAYPOINTS:
        for i, w in enumerate(store.items):
            lat, lon = home.ft_to_int(w.x_ft, w.y_ft)
            out.append(MissionItem(i, FRAME_GLOBAL_RELATIVE_ALT_INT, CMD_WAYPOINT, 1 if i == 0 else 0, 1,
                                   f32(w.t_s), 0.0, 0.0, 0.0, lat, lon, f32(-w.z_ft * FT)))
    else:
        x0, y0, z0, _ = store.start
        lat, lon = home.ft_to_int(x0, y0)
        for i, r in enumerate(store.items):
            out.append(MissionItem(i, FRAME_MISSION, CMD_SCHEDULE_ROW, 1 if i == 0 else 0, 1, f32(r.t_s),
                                   f32(r.course_rate_rps), f32(r.depth_rate_fps), f32(r.speed_fps),
                                   lat if i == 0 else 0, lon if i == 0 else 0, f32(-z0 * FT) if i == 0 else 0.0))
    return tuple(out)
