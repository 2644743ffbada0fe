"""QGC WPL 110 mission files (the text format MAVProxy and QGroundControl read and write).

Layout: the first line ``QGC WPL 110``, then one item per line, tab-separated::

    seq  current  frame  command  param1  param2  param3  param4  lat_deg  lon_deg  z  autocontinue

x/y are written in degrees with 7 decimals (degE7 integers exactly), params and z as the shortest text that
reads back to the same float32. So ``read_wpl(write_wpl(items))`` returns the items unchanged. For this
vehicle's meaning of the items (param1 = arrival time of a NAV_WAYPOINT) see :mod:`.items`.

:func:`parse_wpl` checks what MISSION_ITEM_INT can carry (seq, command uint16; frame uint8; current and
autocontinue 0/1; latitude +-90 and longitude +-180 deg; params and z within float32 range; ``nan``/``inf``
as :func:`format_wpl` writes them pass, the vehicle answers for them) and names the line and field of the
first value that cannot be sent; whether the vehicle accepts the mission is the vehicle's answer.
"""
from __future__ import annotations

import math

import numpy as np

from .items import MissionItem

__all__ = ["read_wpl", "write_wpl", "format_wpl", "parse_wpl", "HEADER"]

HEADER = "QGC WPL 110"

_F32_MAX = float(np.finfo(np.float32).max)
#: (field, lo, hi) of the integer columns, as MISSION_ITEM_INT carries them
_INT_FIELDS = (("seq", 0, 65535), ("current", 0, 1), ("frame", 0, 255), ("command", 0, 65535),
               ("autocontinue", 0, 1))


def _ftext(v: float) -> str:
    if not math.isfinite(v):
        return repr(float(v))
    s = str(np.float32(v))
    return s[:-2] if s.endswith(".0") else s


def format_wpl(items) -> str:
    """Items -> QGC WPL 110 text."""
    lines = [HEADER]
    for it in items:
        lines.append("\t".join([str(it.seq), str(it.current), str(it.frame), str(it.command),
                                _ftext(it.param1), _ftext(it.param2), _ftext(it.param3), _ftext(it.param4),
                                f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}", _ftext(it.z), str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def parse_wpl(text: str, source: str = "mission") -> tuple:
    """QGC WPL 110 text -> items; ValueError naming the line for anything malformed."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise ValueError(f"{source}: not a QGC WPL file (first line must be '{HEADER}')")
    ver = lines[0].split()
    if len(ver) < 3 or ver[2] != "110":
        raise ValueError(f"{source}: only QGC WPL version 110 is supported, got {lines[0].strip()!r}")
    items = []
    for n, ln in enumerate(lines[1:], start=2):
        f = ln.split()
        if len(f) != 12:
            raise ValueError(f"{source}: line {n}: expected 12 fields, got {len(f)}")
        try:
            seq, cur, frame, cmd = (int(v) for v in f[:4])
            raw = [float(v) for v in f[4:8]] + [float(f[10])]
            lat, lon = float(f[8]), float(f[9])
            auto = int(f[11])
        except ValueError:
            raise ValueError(f"{source}: line {n}: a field is not a number") from None
        for (name, lo, hi), v in zip(_INT_FIELDS, (seq, cur, frame, cmd, auto)):
            if not lo <= v <= hi:
                raise ValueError(f"{source}: line {n}: {name} must be {lo}..{hi}, got {v}")
        for name, v, t in zip(("param1", "param2", "param3", "param4", "z"), raw, f[4:8] + [f[10]]):
            written_inf = t.lower().lstrip("+-") in ("inf", "infinity")
            if not math.isnan(v) and abs(v) > _F32_MAX and not written_inf:    # would become inf on the wire
                raise ValueError(f"{source}: line {n}: {name} {v:g} is outside the float32 range")
        p, z = [float(np.float32(v)) for v in raw[:4]], float(np.float32(raw[4]))
        if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
            raise ValueError(f"{source}: line {n}: latitude must be in [-90, 90] deg, got {f[8]}")
        if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise ValueError(f"{source}: line {n}: longitude must be in [-180, 180] deg, got {f[9]}")
        if seq != len(items):
            raise ValueError(f"{source}: line {n}: item index {seq}, expected {len(items)}")
        items.append(MissionItem(seq, frame, cmd, cur, auto, *p, int(round(lat * 1e7)), int(round(lon * 1e7)), z))
    return tuple(items)


def read_wpl(path) -> tuple:
    """Read a QGC WPL 110 file."""
    with open(path, encoding="utf-8") as fh:
        return parse_wpl(fh.read(), str(path))


def write_wpl(path, items) -> None:
    """Write items as a QGC WPL 110 file."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(format_wpl(items))
