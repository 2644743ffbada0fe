"""Mission store: timed waypoints or a rate schedule, validated before the firmware uses them.

Two kinds of mission (thesis ch. IV.D.4):

- **schedule** (Table 4-4): rows (t_s, course_rate_rps, depth_rate_fps, speed_fps); from row i's time on,
  the reference point turns, dives and moves at that row's rates. The reference point starts at
  ``start`` (x, y, z in ft, heading psi in rad).
- **waypoints** (Table 4-5): :class:`Waypoint` (t_s, x_ft, y_ft, z_ft); the reference point moves along the
  straight leg from waypoint i to i+1 at the constant speed that makes it arrive at i+1 at t_{i+1}. Before
  the first time it sits at the first waypoint; after the last it keeps the last leg's velocity
  (AUVPATH1.M also keeps its reference point moving after the last waypoint).

Validation raises :class:`MissionError` (a ``ValueError``) whose message names the bad item.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Waypoint", "ScheduleRow", "MissionError", "MissionStore", "validate_waypoints", "validate_schedule",
           "thesis_waypoints", "thesis_schedule", "THESIS_SCHEDULE_START", "MAX_ITEMS", "KIND_SCHEDULE",
           "KIND_WAYPOINTS"]

MAX_ITEMS = 64          # capacity of the firmware's preallocated mission table
KIND_SCHEDULE = 0
KIND_WAYPOINTS = 1


class Waypoint(NamedTuple):
    """Timed waypoint: arrival time (s from mission start) and earth-frame position (ft, z down)."""

    t_s: float
    x_ft: float
    y_ft: float
    z_ft: float


class ScheduleRow(NamedTuple):
    """From ``t_s`` on, the reference point moves with these rates."""

    t_s: float
    course_rate_rps: float
    depth_rate_fps: float
    speed_fps: float


class MissionError(ValueError):
    """A mission that the firmware must not fly; the message names the bad item."""


#: thesis start of the schedule mission's reference point (x, y, z ft; psi rad)
THESIS_SCHEDULE_START = (20.0, 20.0, 20.0, 0.0)


def thesis_schedule() -> tuple:
    """Table 4-4 as ScheduleRow tuples."""
    pi = math.pi
    rows = ((0, 0, 0, 2), (75, pi / 20, 0.5, 2), (85, 0, 0.5, 2), (95, pi / 20, 0, 2), (105, 0, -0.5, 3),
            (110, 0, 0, 3), (200, pi / 50, 0, 2), (250, 0, 0, 2))
    return tuple(ScheduleRow(*(float(v) for v in r)) for r in rows)


def thesis_waypoints() -> tuple:
    """Table 4-5 as Waypoint tuples."""
    rows = ((0, 20, 20, 20), (75, 160, 20, 25), (105, 160, 70, 20), (200, -60, 70, 20), (250, -60, -80, 20))
    return tuple(Waypoint(*(float(v) for v in r)) for r in rows)


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def validate_waypoints(waypoints) -> tuple:
    """Check a waypoint list; returns it as a tuple of :class:`Waypoint`.

    Rules: 2..MAX_ITEMS waypoints, 4 numbers each, all finite, first time >= 0, times strictly increasing.

    Raises
    ------
    MissionError
    """
    try:
        items = list(waypoints)
    except TypeError:
        raise MissionError("waypoints must be a sequence of (t_s, x_ft, y_ft, z_ft)") from None
    if len(items) < 2:
        raise MissionError(f"a waypoint mission needs at least 2 waypoints, got {len(items)}")
    if len(items) > MAX_ITEMS:
        raise MissionError(f"at most {MAX_ITEMS} waypoints fit the mission store, got {len(items)}")
    out = []
    for i, w in enumerate(items):
        try:
            vals = tuple(w)
        except TypeError:
            raise MissionError(f"waypoint {i}: expected (t_s, x_ft, y_ft, z_ft), got {w!r}") from None
        if len(vals) != 4:
            raise MissionError(f"waypoint {i}: expected 4 values (t_s, x_ft, y_ft, z_ft), got {len(vals)}")
        for name, v in zip(Waypoint._fields, vals):
            if not _finite(v):
                raise MissionError(f"waypoint {i}: {name} = {v!r} is not a finite number")
        wp = Waypoint(*(float(v) for v in vals))
        if i == 0 and wp.t_s < 0:
            raise MissionError(f"waypoint 0: t_s = {wp.t_s:g} s must be >= 0")
        if out and not wp.t_s > out[-1].t_s:
            raise MissionError(f"waypoint {i}: t_s = {wp.t_s:g} s is not after waypoint {i - 1} "
                               f"(t_s = {out[-1].t_s:g} s); times must increase strictly")
        out.append(wp)
    return tuple(out)


def validate_schedule(rows) -> tuple:
    """Check a schedule; returns it as a tuple of :class:`ScheduleRow`.

    Rules: 1..MAX_ITEMS rows, first time 0, times strictly increasing, all finite, speed in [0, 10] ft/s.

    Raises
    ------
    MissionError
    """
    try:
        items = list(rows)
    except TypeError:
        raise MissionError("a schedule must be a sequence of (t_s, course_rate, depth_rate, speed)") from None
    if not 1 <= len(items) <= MAX_ITEMS:
        raise MissionError(f"a schedule needs 1..{MAX_ITEMS} rows, got {len(items)}")
    out = []
    for i, r in enumerate(items):
        try:
            vals = tuple(r)
        except TypeError:
            raise MissionError(f"schedule row {i}: expected (t_s, course_rate_rps, depth_rate_fps, speed_fps)") from None
        if len(vals) != 4:
            raise MissionError(f"schedule row {i}: expected 4 values, got {len(vals)}")
        for name, v in zip(ScheduleRow._fields, vals):
            if not _finite(v):
                raise MissionError(f"schedule row {i}: {name} = {v!r} is not a finite number")
        row = ScheduleRow(*(float(v) for v in vals))
        if i == 0 and row.t_s != 0.0:
            raise MissionError(f"schedule row 0: t_s = {row.t_s:g} s must be 0")
        if out and not row.t_s > out[-1].t_s:
            raise MissionError(f"schedule row {i}: t_s = {row.t_s:g} s is not after row {i - 1} "
                               f"(t_s = {out[-1].t_s:g} s); times must increase strictly")
        if not 0.0 <= row.speed_fps <= 10.0:
            raise MissionError(f"schedule row {i}: speed_fps = {row.speed_fps:g} outside [0, 10] ft/s")
        out.append(row)
    return tuple(out)


@dataclass
class MissionStore:
    """The vehicle's mission: kind, validated items, schedule start posture and the current item.

    Build with :meth:`waypoints` or :meth:`schedule`; replace contents with :meth:`set_waypoints` /
    :meth:`set_schedule` (validated: on error nothing changes). ``current`` is the item index the
    firmware reports (MAVLink MISSION_CURRENT); :meth:`set_current` range-checks it.
    """

    kind: int
    items: tuple
    start: tuple = THESIS_SCHEDULE_START
    current: int = 0

    @classmethod
    def waypoints(cls, waypoints) -> "MissionStore":
        return cls(KIND_WAYPOINTS, validate_waypoints(waypoints))

    @classmethod
    def schedule(cls, rows, start=THESIS_SCHEDULE_START) -> "MissionStore":
        st = tuple(float(v) for v in start)
        if len(st) != 4 or not all(math.isfinite(v) for v in st):
            raise MissionError(f"schedule start must be 4 finite numbers (x_ft, y_ft, z_ft, psi_rad), got {start!r}")
        return cls(KIND_SCHEDULE, validate_schedule(rows), st)

    @property
    def kind_name(self) -> str:
        return "waypoints" if self.kind == KIND_WAYPOINTS else "schedule"

    def __len__(self) -> int:
        return len(self.items)

    def set_waypoints(self, waypoints) -> None:
        self.items = validate_waypoints(waypoints)
        self.kind = KIND_WAYPOINTS
        self.current = 0

    def set_schedule(self, rows, start=None) -> None:
        self.items = validate_schedule(rows)
        if start is not None:
            self.start = MissionStore.schedule(self.items, start).start
        self.kind = KIND_SCHEDULE
        self.current = 0

    def set_current(self, index) -> tuple:
        """Select item ``index``; returns (ok, reason)."""
        try:
            i = int(index)
        except (TypeError, ValueError):
            return False, f"mission item index {index!r} is not an integer"
        if i != index or not 0 <= i < len(self.items):
            return False, f"mission item {index!r} outside 0..{len(self.items) - 1}"
        self.current = i
        return True, ""

    def table(self) -> np.ndarray:
        """Items as a float64 (n, 4) array (the firmware's mission table)."""
        return np.array(self.items, dtype=np.float64).reshape(-1, 4)

    def end_time_s(self) -> float:
        """Time of the last item."""
        return float(self.items[-1][0])
