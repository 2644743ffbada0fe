"""Local frame (ft; x north, y east, z down) <-> WGS-84 latitude/longitude/altitude about a home point.

The mapping is the local tangent-plane (equirectangular) approximation about ``home``: north and east
distances become arcs of a sphere of radius :data:`EARTH_RADIUS_M` (WGS-84 equatorial radius),

    lat = lat0 + deg(x_m / R),    lon = lon0 + deg(y_m / (R cos lat0)),    alt = alt0 - z_m,

and the inverse is exact in float64 (a round trip through the float mapping is at the 1e-9 ft level).
MAVLink carries lat/lon as int32 degE7 (1e-7 deg = 1.11 cm = 0.0365 ft north, less east at 36.6 deg
latitude): :func:`ft_to_int` rounds to nearest, so an integer round trip moves a point by at most
0.019 ft. Depth (z down, ft) is ``-relative altitude``: GLOBAL_POSITION_INT ``relative_alt`` (mm) =
-depth, mission items' ``z`` (m, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) = -depth.

Default home: Monterey Bay near the Naval Postgraduate School, 36.6 N 121.9 W, sea level.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["FT", "EARTH_RADIUS_M", "Home", "DEFAULT_HOME", "parse_home"]

FT = 0.3048                  # m per ft (exact)
EARTH_RADIUS_M = 6378137.0   # WGS-84 equatorial radius


@dataclass(frozen=True)
class Home:
    """Home point: latitude and longitude (deg), altitude of the surface (m above MSL)."""

    lat_deg: float = 36.6
    lon_deg: float = -121.9
    alt_m: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.lat_deg) and -85.0 <= self.lat_deg <= 85.0):
            raise ValueError(f"home latitude must be in [-85, 85] deg, got {self.lat_deg}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"home longitude must be in [-180, 180] deg, got {self.lon_deg}")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"home altitude must be finite, got {self.alt_m}")

    def to_latlon(self, x_ft: float, y_ft: float) -> tuple:
        """(lat_deg, lon_deg) of the local point (x north, y east) in ft."""
        lat0 = math.radians(self.lat_deg)
        lat = self.lat_deg + math.degrees(x_ft * FT / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(y_ft * FT / (EARTH_RADIUS_M * math.cos(lat0)))
        return lat, lon

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple:
        """(x_ft, y_ft) of (lat, lon) in deg: the inverse of :meth:`to_latlon`."""
        lat0 = math.radians(self.lat_deg)
        x_m = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        y_m = math.radians(lon_deg - self.lon_deg) * EARTH_RADIUS_M * math.cos(lat0)
        return x_m / FT, y_m / FT

    def ft_to_int(self, x_ft: float, y_ft: float) -> tuple:
        """(lat_e7, lon_e7) int32 degE7, rounded to nearest."""
        lat, lon = self.to_latlon(x_ft, y_ft)
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    def int_to_ft(self, lat_e7: int, lon_e7: int) -> tuple:
        """(x_ft, y_ft) of degE7 integers."""
        return self.to_local(lat_e7 * 1e-7, lon_e7 * 1e-7)

    def depth_to_alt_m(self, z_ft: float) -> float:
        """Altitude above MSL (m) of a depth z (ft, down)."""
        return self.alt_m - z_ft * FT


DEFAULT_HOME = Home()


def parse_home(text: str) -> Home:
    """``"LAT,LON[,ALT]"`` (deg, deg, m) -> :class:`Home`; ValueError naming the problem."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (2, 3):
        raise ValueError(f"--home must be LAT,LON[,ALT], got {text!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--home must be numbers LAT,LON[,ALT], got {text!r}") from None
    return Home(*vals)
