"""Mission store: timed waypoints or a rate schedule, validated before the firmware uses them.

Two kinds of mission (thesis ch. IV.D.4):

- **schedule** (Table 4-4): rows (t_s, course_rate_rps, depth_rate_fps, speed_fps); from row i's time on,
  the reference point turns, dives and moves at that row's rates. The reference point starts at
  ``start`` (x, y, z in ft, heading psi in rad).
- **waypoints** (Table 4-5): :class:`Waypoint` (t_s, x_ft, y_ft, z_ft); the reference point moves along the
  straight leg from waypoint i to i+1 at the constant speed that makes it arrive at i+1 at t_{i+1}. Before
  the first time it sits at the first waypoint; after the last it keeps the last leg's velocity
  (AUVPATH1.M also keeps its reference point moving after the last waypoint).

Validation raises :class:`MissionError` (a ``ValueError``) whose message names the bad item (and whose
``index`` / ``field`` say which item and which quantity, so a ground-station link can answer with the
matching MAVLink result).

**Plausibility** (:class:`MissionLimits`, checked by every constructor and setter here, and again by
:func:`~firmware_py.vehicle.apply_mission` with the live parameters and tick): a mission asks only what
the vehicle can do. Times increase by at least ``min_interval_s`` (the tick Ts: the reference point
cannot resolve a shorter leg); a waypoint leg's speed (3-D distance / time) and a schedule row's speed
stay within ``speed_max_fps`` (``PF_U_MAX``: the path follower never commands more surge); schedule
course and depth rates within ``PF_R_MAX`` / ``PF_ZDOT_MAX``; every depth the reference point reaches up
to the last item's time within [``SNS_DEPTH_MIN``, ``SNS_DEPTH_MAX``] (a deeper reference would be
flown into sensor readings the firmware rejects as implausible), positions within ``SNS_POS_MAX``.
Both thesis missions (Tables 4-4, 4-5) pass the default limits with margin (largest leg speed 3 ft/s,
deepest 25 ft, shortest interval 5 s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..params import PARAMS, param_index

__all__ = ["Waypoint", "ScheduleRow", "MissionError", "MissionStore", "MissionLimits", "DEFAULT_LIMITS",
           "validate_waypoints", "validate_schedule", "thesis_waypoints", "thesis_schedule", "THESIS_SCHEDULE_START",
           "MAX_ITEMS", "KIND_SCHEDULE", "KIND_WAYPOINTS"]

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
    """A mission that the firmware must not fly; the message names the bad item.

    ``index`` is the item (waypoint or row) index, ``field`` the quantity that is wrong (a
    :class:`Waypoint` / :class:`ScheduleRow` field name, ``"leg_speed"``, ``"depth"``, ``"start"`` or
    ``"count"`` for more items than the store holds); either is None when it does not apply.
    """

    def __init__(self, message: str, index: int | None = None, field: str | None = None):
        super().__init__(message)
        self.index = index
        self.field = field


class MissionLimits(NamedTuple):
    """What the vehicle can fly (see the module docstring); build from the live table with :meth:`from_params`."""

    speed_max_fps: float
    course_rate_max_rps: float
    depth_rate_max_fps: float
    depth_min_ft: float
    depth_max_ft: float
    pos_max_ft: float
    min_interval_s: float

    @classmethod
    def from_params(cls, values, ts_s: float) -> "MissionLimits":
        """Limits from parameter values (a ``ParamTable``'s ``values`` or ``PARAMS`` order) and the tick Ts."""
        v = getattr(values, "values", values)

        def g(name):
            return float(v[param_index(name)])
        return cls(g("PF_U_MAX"), g("PF_R_MAX"), g("PF_ZDOT_MAX"), g("SNS_DEPTH_MIN"), g("SNS_DEPTH_MAX"),
                   g("SNS_POS_MAX"), float(ts_s))


#: the parameter table's defaults and the nodes' default tick (0.1 s)
DEFAULT_LIMITS = MissionLimits.from_params([p.default for p in PARAMS], 0.1)

# relative slack on speed and rate limits: a leg computed from float32 (MAVLink) times and positions may exceed an
# exact limit by rounding alone
_LIMIT_SLACK = 1e-6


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


def _check_depth(what, i, z_ft, lim, field="z_ft"):
    if not lim.depth_min_ft <= z_ft <= lim.depth_max_ft:
        raise MissionError(f"{what} {i}: depth {z_ft:g} ft outside [{lim.depth_min_ft:g}, {lim.depth_max_ft:g}] ft "
                           "(SNS_DEPTH_MIN/MAX)", i, field)


def _as_list(items, why):
    try:
        return list(items)
    except TypeError:
        raise MissionError(why) from None


def _item(cls, what, i, item, shape, count_shape=""):
    # one mission item as ``cls``: 4 finite numbers, else a MissionError naming the item and the field
    try:
        vals = tuple(item)
    except TypeError:
        raise MissionError(f"{what} {i}: expected {shape}", i) from None
    if len(vals) != 4:
        raise MissionError(f"{what} {i}: expected 4 values{count_shape}, got {len(vals)}", i)
    for name, v in zip(cls._fields, vals):
        if not _finite(v):
            raise MissionError(f"{what} {i}: {name} = {v!r} is not a finite number", i, name)
    return cls(*(float(v) for v in vals))


def _check_after(what, prev_what, i, t_s, out):
    if out and not t_s > out[-1].t_s:
        raise MissionError(f"{what} {i}: t_s = {t_s:g} s is not after {prev_what} {i - 1} "
                           f"(t_s = {out[-1].t_s:g} s); times must increase strictly", i, "t_s")


def item_index(value, n_items: int) -> tuple:
    """(index, "") when ``value`` is an integral item index in 0..n_items-1, else (None, reason)."""
    try:
        i = int(value)
    except (TypeError, ValueError):
        return None, f"mission item index {value!r} is not an integer"
    if i != value or not 0 <= i < n_items:
        return None, f"mission item {value!r} outside 0..{n_items - 1}"
    return i, ""


def _check_interval(what, i, dt_s, lim):
    if not dt_s >= lim.min_interval_s:
        raise MissionError(f"{what} {i}: {dt_s:g} s after {what} {i - 1}, less than the minimum interval "
                           f"{lim.min_interval_s:g} s (the tick)", i, "t_s")


def validate_waypoints(waypoints, limits: MissionLimits | None = None) -> tuple:
    """Check a waypoint list; returns it as a tuple of :class:`Waypoint`.

    Rules: 2..MAX_ITEMS waypoints, 4 numbers each, all finite, first time >= 0, times strictly increasing,
    and the plausibility of :class:`MissionLimits` (``limits``, default :data:`DEFAULT_LIMITS`).

    Raises
    ------
    MissionError
    """
    items = _as_list(waypoints, "waypoints must be a sequence of (t_s, x_ft, y_ft, z_ft)")
    if len(items) < 2:
        raise MissionError(f"a waypoint mission needs at least 2 waypoints, got {len(items)}")
    if len(items) > MAX_ITEMS:
        raise MissionError(f"at most {MAX_ITEMS} waypoints fit the mission store, got {len(items)}", None, "count")
    lim = DEFAULT_LIMITS if limits is None else limits
    out = []
    for i, w in enumerate(items):
        wp = _item(Waypoint, "waypoint", i, w, f"(t_s, x_ft, y_ft, z_ft), got {w!r}", " (t_s, x_ft, y_ft, z_ft)")
        if i == 0 and wp.t_s < 0:
            raise MissionError(f"waypoint 0: t_s = {wp.t_s:g} s must be >= 0", i, "t_s")
        _check_after("waypoint", "waypoint", i, wp.t_s, out)
        for name, v in (("x_ft", wp.x_ft), ("y_ft", wp.y_ft)):
            if not abs(v) <= lim.pos_max_ft:
                raise MissionError(f"waypoint {i}: {name} = {v:g} ft outside +-{lim.pos_max_ft:g} ft (SNS_POS_MAX)",
                                   i, name)
        _check_depth("waypoint", i, wp.z_ft, lim)
        if out:
            p = out[-1]
            dt = wp.t_s - p.t_s
            _check_interval("waypoint", i, dt, lim)
            speed = math.sqrt((wp.x_ft - p.x_ft) ** 2 + (wp.y_ft - p.y_ft) ** 2 + (wp.z_ft - p.z_ft) ** 2) / dt
            if not speed <= lim.speed_max_fps * (1.0 + _LIMIT_SLACK):
                raise MissionError(f"waypoint {i}: the leg from waypoint {i - 1} asks {speed:.4g} ft/s, more than "
                                   f"the vehicle's {lim.speed_max_fps:g} ft/s (PF_U_MAX)", i, "leg_speed")
        out.append(wp)
    return tuple(out)


def validate_schedule(rows, limits: MissionLimits | None = None, start=None) -> tuple:
    """Check a schedule; returns it as a tuple of :class:`ScheduleRow`.

    Rules: 1..MAX_ITEMS rows, first time 0, times strictly increasing, all finite, speed in
    [0, ``speed_max_fps``], |course rate| and |depth rate| within the limits, the minimum interval, and,
    given ``start`` (x, y, z ft, psi), the reference point's depth within the limits up to the last row's time.

    Raises
    ------
    MissionError
    """
    items = _as_list(rows, "a schedule must be a sequence of (t_s, course_rate, depth_rate, speed)")
    if not 1 <= len(items) <= MAX_ITEMS:
        raise MissionError(f"a schedule needs 1..{MAX_ITEMS} rows, got {len(items)}", None,
                           "count" if items else None)
    lim = DEFAULT_LIMITS if limits is None else limits
    out = []
    for i, r in enumerate(items):
        row = _item(ScheduleRow, "schedule row", i, r, "(t_s, course_rate_rps, depth_rate_fps, speed_fps)")
        if i == 0 and row.t_s != 0.0:
            raise MissionError(f"schedule row 0: t_s = {row.t_s:g} s must be 0", i, "t_s")
        _check_after("schedule row", "row", i, row.t_s, out)
        if out:
            _check_interval("schedule row", i, row.t_s - out[-1].t_s, lim)
        if not 0.0 <= row.speed_fps <= lim.speed_max_fps * (1.0 + _LIMIT_SLACK):
            raise MissionError(f"schedule row {i}: speed_fps = {row.speed_fps:g} outside [0, {lim.speed_max_fps:g}] "
                               "ft/s (PF_U_MAX)", i, "speed_fps")
        if not abs(row.course_rate_rps) <= lim.course_rate_max_rps * (1.0 + _LIMIT_SLACK):
            raise MissionError(f"schedule row {i}: course rate {row.course_rate_rps:g} rad/s outside "
                               f"+-{lim.course_rate_max_rps:g} (PF_R_MAX)", i, "course_rate_rps")
        if not abs(row.depth_rate_fps) <= lim.depth_rate_max_fps * (1.0 + _LIMIT_SLACK):
            raise MissionError(f"schedule row {i}: depth rate {row.depth_rate_fps:g} ft/s outside "
                               f"+-{lim.depth_rate_max_fps:g} (PF_ZDOT_MAX)", i, "depth_rate_fps")
        out.append(row)
    if start is not None:
        # the depth is piecewise linear in time, so its extremes up to the last row are at the row times
        z = float(start[2])
        _check_depth("schedule row", 0, z, lim, "depth")
        for i in range(1, len(out)):
            z += out[i - 1].depth_rate_fps * (out[i].t_s - out[i - 1].t_s)
            _check_depth("schedule row", i, z, lim, "depth")
    return tuple(out)


@dataclass
class MissionStore:
    """The vehicle's mission: kind, validated items, schedule start posture and the current item.

    Build with :meth:`waypoints` or :meth:`schedule`; replace waypoints with :meth:`set_waypoints`
    (validated: on error nothing changes). ``current`` is the item index the
    firmware reports (MAVLink MISSION_CURRENT); :meth:`set_current` range-checks it.
    """

    kind: int
    items: tuple
    start: tuple = THESIS_SCHEDULE_START
    current: int = 0

    @classmethod
    def waypoints(cls, waypoints, limits: MissionLimits | None = None) -> "MissionStore":
        return cls(KIND_WAYPOINTS, validate_waypoints(waypoints, limits))

    @classmethod
    def schedule(cls, rows, start=THESIS_SCHEDULE_START, limits: MissionLimits | None = None) -> "MissionStore":
        try:
            st = tuple(float(v) for v in start)
        except (TypeError, ValueError):
            st = ()
        if len(st) != 4 or not all(math.isfinite(v) for v in st):
            raise MissionError(f"schedule start must be 4 finite numbers (x_ft, y_ft, z_ft, psi_rad), got {start!r}",
                               0, "start")
        lim = DEFAULT_LIMITS if limits is None else limits
        for name, v in (("x_ft", st[0]), ("y_ft", st[1])):
            if not abs(v) <= lim.pos_max_ft:
                raise MissionError(f"schedule start: {name} = {v:g} ft outside +-{lim.pos_max_ft:g} ft (SNS_POS_MAX)",
                                   0, name)
        return cls(KIND_SCHEDULE, validate_schedule(rows, lim, st), st)

    @property
    def kind_name(self) -> str:
        return "waypoints" if self.kind == KIND_WAYPOINTS else "schedule"

    def __len__(self) -> int:
        return len(self.items)

    def set_waypoints(self, waypoints, limits: MissionLimits | None = None) -> None:
        self.items = validate_waypoints(waypoints, limits)
        self.kind = KIND_WAYPOINTS
        self.current = 0

    def check(self, limits: MissionLimits) -> tuple:
        """Plausibility of the stored mission against ``limits`` (e.g. the live parameters); (ok, reason)."""
        try:
            if self.kind == KIND_WAYPOINTS:
                validate_waypoints(self.items, limits)
            else:
                MissionStore.schedule(self.items, self.start, limits)
        except MissionError as exc:
            return False, str(exc)
        return True, ""

    def set_current(self, index) -> tuple:
        """Select item ``index``; returns (ok, reason)."""
        i, why = item_index(index, len(self.items))
        if i is not None:
            self.current = i
        return i is not None, why

    def table(self) -> np.ndarray:
        """Items as a float64 (n, 4) array (the firmware's mission table)."""
        return np.array(self.items, dtype=np.float64).reshape(-1, 4)

    def end_time_s(self) -> float:
        """Time of the last item."""
        return float(self.items[-1][0])
