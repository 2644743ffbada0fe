"""The plant <-> firmware exchange over MAVLink HIL messages, as PX4's simulator link uses them.

Plant -> firmware: **HIL_STATE_QUATERNION** (one per tick); firmware -> plant: **HIL_ACTUATOR_CONTROLS**.
Both carry ``time_usec = round(tick Ts 1e6)``, so the receiver knows the tick (``round(time_usec / (Ts 1e6))``).
This is its own UDP port on 127.0.0.1 (the plant end listens with ``udpin``, the firmware end sends with
``udpout``), separate from the ground-station link. Sysid 1; plant component 200, firmware component 1.

Sensor mapping (firmware frame x north, y east, z down in ft; the 14 sensor values in
:data:`firmware_py.vehicle.SENSOR_FIELDS` order) and its resolution on the wire:

====================  ===========================================  ==========================================
field                 carries                                      resolution
====================  ===========================================  ==========================================
attitude_quaternion   phi, theta, psi (ZYX Euler -> quaternion)     float32 (~1e-7 rad)
rollspeed..yawspeed   p, q, r (rad/s)                               float32
lat, lon              x, y about the home point (:mod:`.geo`)       degE7 int (0.0365 ft north, 0.029 east)
alt                   home alt - z (mm)                             1 mm
vx, vy, vz            body (u, v, w) rotated to NED (cm/s)          1 cm/s (0.033 ft/s)
true_airspeed         |u| (cm/s) (informational)                    1 cm/s
====================  ===========================================  ==========================================

The firmware end rebuilds u, v, w (NED velocity rotated back to body), z_dot = the NED down velocity
(eq. 4-10) and psi_dot = (q sin phi + r cos phi) / cos theta (the Euler-rate relation the sensor model uses).

Actuators: ``controls[0..3]`` = stern rudder, bow rudder, stern planes, bow planes in units of
:data:`SURFACE_NORM_RAD` (0.6 rad = 1.0), ``controls[4]`` = shaft RPM / :data:`SHAFT_NORM_RPM` (1500);
float32. ``mode`` = 0, ``flags`` = 0.

So the MAVLink link quantizes the exchange. :class:`QuantizedMavlinkLink` is the in-process twin: it runs
every frame through the same encoder, pymavlink's pack and parse, and the same decoder without a socket,
so a lockstep run over :class:`hil_bridge.links.mavlink_link.MavlinkHilLink` must reproduce it bit for bit (the
test checks that); the difference to the unquantized in-process run is the wire's resolution, measured in the test.

The sockets, the waits and the lockstep/realtime sync are the nodes' endpoints' (:mod:`hil_bridge.links.mavlink_link`).
"""
from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

from hil_bridge.runner import InProcessLink  # noqa: E402

from .geo import DEFAULT_HOME, FT, Home  # noqa: E402

__all__ = ["SURFACE_NORM_RAD", "SHAFT_NORM_RPM", "PLANT_COMPID", "FIRMWARE_COMPID", "SensorCodec",
           "QuantizedMavlinkLink"]

SURFACE_NORM_RAD = 0.6
SHAFT_NORM_RPM = 1500.0
PLANT_COMPID = 200
FIRMWARE_COMPID = 1


def _euler_to_quat(phi, th, psi):
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(th / 2), math.sin(th / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def _quat_to_euler(q):
    w, x, y, z = (float(v) for v in q)
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    th = math.asin(s)
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, th, psi


def _rot(phi, th, psi):
    cph, sph, cth, sth, cps, sps = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    return ((cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph),
            (sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph),
            (-sth, cth * sph, cth * cph))


def _i16(v):
    return int(max(-32768, min(32767, round(v))))


class SensorCodec:
    """Encode/decode the HIL messages for a step ``ts_s`` about ``home`` (pure functions, no socket)."""

    def __init__(self, ts_s: float, home: Home = DEFAULT_HOME):
        from pymavlink.dialects.v20 import common
        self.ts = float(ts_s)
        self.home = home
        self.common = common

    def time_usec(self, tick: int) -> int:
        return int(round(tick * self.ts * 1e6))

    def tick_of(self, time_usec: int) -> int:
        return int(round(time_usec / (self.ts * 1e6)))

    def sensors_msg(self, mav, tick: int, s):
        u, v, w, p, q, r, x, y, z, phi, th, psi = (float(s[i]) for i in range(12))
        R = _rot(phi, th, psi)
        vn = R[0][0] * u + R[0][1] * v + R[0][2] * w
        ve = R[1][0] * u + R[1][1] * v + R[1][2] * w
        vd = R[2][0] * u + R[2][1] * v + R[2][2] * w
        lat, lon = self.home.ft_to_int(x, y)
        alt = int(round(self.home.depth_to_alt_m(z) * 1000.0))
        spd = min(65535, int(round(abs(u) * FT * 100)))
        return mav.hil_state_quaternion_encode(self.time_usec(tick), _euler_to_quat(phi, th, psi), p, q, r, lat, lon,
                                               alt, _i16(vn * FT * 100), _i16(ve * FT * 100), _i16(vd * FT * 100),
                                               spd, spd, 0, 0, 0)

    def decode_sensors(self, m, out) -> int:
        """HIL_STATE_QUATERNION -> the 14 sensor values in ``out``; returns the tick."""
        phi, th, psi = _quat_to_euler(m.attitude_quaternion)
        x, y = self.home.int_to_ft(m.lat, m.lon)
        z = (self.home.alt_m - m.alt / 1000.0) / FT
        vn, ve, vd = m.vx / 100.0 / FT, m.vy / 100.0 / FT, m.vz / 100.0 / FT
        R = _rot(phi, th, psi)
        u = R[0][0] * vn + R[1][0] * ve + R[2][0] * vd
        v = R[0][1] * vn + R[1][1] * ve + R[2][1] * vd
        w = R[0][2] * vn + R[1][2] * ve + R[2][2] * vd
        p, q, r = float(m.rollspeed), float(m.pitchspeed), float(m.yawspeed)
        out[0], out[1], out[2], out[3], out[4], out[5] = u, v, w, p, q, r
        out[6], out[7], out[8], out[9], out[10], out[11] = x, y, z, phi, th, psi
        out[12] = vd
        out[13] = (math.sin(phi) * q + math.cos(phi) * r) / math.cos(th)
        return self.tick_of(m.time_usec)

    def actuators_msg(self, mav, tick: int, a):
        c = [0.0] * 16
        for i in range(4):
            c[i] = float(a[i]) / SURFACE_NORM_RAD
        c[4] = float(a[4]) / SHAFT_NORM_RPM
        return mav.hil_actuator_controls_encode(self.time_usec(tick), c, 0, 0)

    def decode_actuators(self, m, out) -> int:
        c = m.controls
        for i in range(4):
            out[i] = float(c[i]) * SURFACE_NORM_RAD
        out[4] = float(c[4]) * SHAFT_NORM_RPM
        return self.tick_of(m.time_usec)


class QuantizedMavlinkLink(InProcessLink):
    """In-process link with the MAVLink HIL wire's quantization: encode, pack, parse, decode, no socket."""

    name = "inproc-mavlink-quantized"

    def __init__(self, ts_s, home: Home = DEFAULT_HOME):
        from pymavlink.dialects.v20 import common
        super().__init__()
        self.codec = SensorCodec(ts_s, home)
        self._tx_p = common.MAVLink(None, srcSystem=1, srcComponent=PLANT_COMPID)
        self._tx_f = common.MAVLink(None, srcSystem=1, srcComponent=FIRMWARE_COMPID)
        self._rx = common.MAVLink(None)

    def _roundtrip(self, mav, msg):
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return self._rx.decode(bytearray(buf))

    def send_sensors(self, tick, sensors):
        m = self._roundtrip(self._tx_p, self.codec.sensors_msg(self._tx_p, tick, sensors))
        self._s_tick = self.codec.decode_sensors(m, self._s)
        self.sensor_frames += 1

    def send_actuators(self, tick, act):
        m = self._roundtrip(self._tx_f, self.codec.actuators_msg(self._tx_f, tick, act))
        self._a_tick = self.codec.decode_actuators(m, self._a)
        self.actuator_frames += 1
