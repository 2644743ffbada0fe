"""The vehicle's MAVLink endpoint: telemetry streams, parameters, missions, commands and signing.

Hosted by the firmware node or the in-process runner, between firmware ticks::

    ep = VehicleEndpoint(url, params, fw_state, mission_store, home=..., signing_key=..., param_file=...)
    ...each tick:  ep.poll(now_s)            # before firmware step: handle what arrived
                   vehicle.step(...)
                   ep.publish(now_s, tick)   # after the step: send what is due from fw_state.telemetry
    ep.close()

``now_s`` is the host's monotonic wall clock (stream rates and heartbeat are wall-clock rates, what a
ground station expects); message timestamps (``time_boot_ms``, ``time_usec``) are the firmware's time
``tick * Ts``, so every field can be matched to the tick it came from. ``url`` ``"none"`` gives an endpoint
whose poll/publish do nothing.

MAVLink 2 via pymavlink, sysid 1 compid 1, ``udpout:127.0.0.1:14550`` by default: the vehicle sends to the
ground station's port and answers on the same socket.

**Streams** (default rate; MAV_CMD_SET_MESSAGE_INTERVAL changes it: us, -1 off, 0 default):
HEARTBEAT 1 Hz, SYS_STATUS 1, ATTITUDE 10, LOCAL_POSITION_NED 4, GLOBAL_POSITION_INT 4, VFR_HUD 4,
SERVO_OUTPUT_RAW 2, NAV_CONTROLLER_OUTPUT 2, MISSION_CURRENT 1, NAMED_VALUE_FLOAT 1 (the whole table of
:data:`NAMED_VALUES` each period), HOME_POSITION off (on request). AUTOPILOT_VERSION and HOME_POSITION answer
MAV_CMD_REQUEST_MESSAGE (and REQUEST_AUTOPILOT_CAPABILITIES / GET_HOME_POSITION); any stream message can be
requested once the same way. STATUSTEXT: mode changes, newly latched faults, refused commands and parameters.

Field mapping (firmware frame: x north, y east, z down, ft; body u, v, w ft/s; angles rad):

- HEARTBEAT: type MAV_TYPE_SUBMARINE, autopilot MAV_AUTOPILOT_PX4, ``custom_mode`` = the firmware
  :class:`~firmware_py.vehicle.Mode` in PX4's layout (:mod:`.modes`: STANDBY AUTO/LOITER, MISSION
  AUTO/MISSION, FAILSAFE AUTO/LAND, BOOT 0), ``base_mode`` = CUSTOM_MODE_ENABLED | SAFETY_ARMED if armed |
  AUTO_ENABLED + GUIDED_ENABLED in MISSION, ``system_status`` BOOT / STANDBY / ACTIVE / CRITICAL.
- ATTITUDE: roll, pitch, yaw (wrapped to +-pi) and p, q, r of the firmware's last usable sensor frame.
- LOCAL_POSITION_NED: x, y, z in m; velocity = body (u, v, w) rotated to NED, m/s.
- GLOBAL_POSITION_INT: lat/lon about the home point (:mod:`.geo`), ``relative_alt`` = -depth (mm), ``alt`` =
  home alt - depth (mm), NED velocity cm/s, ``hdg`` = psi in cdeg [0, 36000).
- VFR_HUD: airspeed = u (water speed), groundspeed = horizontal speed (m/s), heading deg, throttle = shaft
  RPM in % of ACT_RPM_MAX, alt = home alt - depth (m), climb = -z_dot (m/s).
- SERVO_OUTPUT_RAW (PWM-style, port 0): servo1 stern rudder, servo2 bow rudder, servo3 stern planes,
  servo4 bow planes = 1500 + round(1000 delta_rad) (1 us per mrad: +-0.4 rad -> 1100..1900); servo5 shaft
  = 1000 + round(rpm / 1.5) (0..1500 RPM -> 1000..2000); see :func:`surface_pwm`, :func:`shaft_pwm`.
- NAV_CONTROLLER_OUTPUT: nav_bearing = reference heading (deg), target_bearing = bearing vehicle ->
  reference point (deg), wp_dist = range to the reference point (m), alt_error = z - z_ref (m),
  aspd_error = u_ref - u (m/s), xtrack_error = cross-track error y_e (m).
- MISSION_CURRENT: seq of the uploaded item the firmware flies toward, total, mission_state, mission_mode.
- SYS_STATUS: sensors present/enabled/health (gyro, mag, pressure (depth), position, AHRS, motor outputs;
  health bits cleared while SENSOR_LOSS resp. CHANNEL is active; PREARM_CHECK healthy when ``arm`` would be
  accepted; GEOFENCE healthy, not present: :func:`.modes.sys_status_bits`); errors_comm = bad packets
  (signing rejects included: pymavlink hands them on as BAD_DATA); errors_count1..4 = input_rejects, stale_ticks, watchdog_trips, gp_bound_hits.
- NAMED_VALUE_FLOAT: see :data:`NAMED_VALUES`.

**Parameters**: the :class:`~firmware_py.params.ParamTable` in table order as MAV_PARAM_TYPE_REAL32
(PARAM_REQUEST_LIST, PARAM_REQUEST_READ by name or index, PARAM_SET). A received float32 is read as the
shortest decimal that rounds to it (so 0.63 sets 0.63, not 0.6299999952), and a value that rounds to the same
float32 as a range limit is that limit. Refused (unknown, out of range, not whole for ticks/bool/enum):
value unchanged, PARAM_VALUE with the current value echoed (known name) and STATUSTEXT WARNING with the
table's reason; unknown name / index past the end on a read: STATUSTEXT only. Accepted sets are applied by
:func:`firmware_py.design.rebuild.apply_params` at the end of the same :meth:`VehicleEndpoint.poll`, i.e. before
the next tick (a channel whose image constants changed is rebuilt; a design error reverts the value), except
that channel rebuilds happen at most once per :data:`REBUILD_MIN_INTERVAL_S` (see Robustness).
MAV_CMD_PREFLIGHT_STORAGE param1 = 1 writes ``param_file`` (JSON, :meth:`ParamTable.save`), 0 reads it,
2 resets to defaults.

**Missions**: the INT protocol (MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK for
upload, MISSION_REQUEST_LIST for download, MISSION_CLEAR_ALL, MISSION_SET_CURRENT and
MAV_CMD_DO_SET_MISSION_CURRENT); the items' meaning and the error results are in :mod:`.items` (NAV_WAYPOINT
param1 = arrival time). Uploads are refused (MAV_MISSION_DENIED) in MISSION mode. A download echoes the
uploaded items unchanged (all fields), or the store's items before any upload. After MISSION_CLEAR_ALL the
vehicle has no mission and refuses MISSION mode. The non-INT MISSION_ITEM / MISSION_REQUEST are answered too.

**Commands** (COMMAND_LONG and COMMAND_INT; every one gets a COMMAND_ACK, unknown ->
MAV_RESULT_UNSUPPORTED, refused by the firmware -> MAV_RESULT_DENIED with a STATUSTEXT): COMPONENT_ARM_DISARM
(400; param1 1 arm, 0 disarm, anything else denied; the force value in param2 forces nothing: the firmware's
checks hold), DO_SET_MODE (176; param1 base mode with CUSTOM_MODE_ENABLED, param2 PX4 main mode, param3
sub mode: AUTO/LOITER = STANDBY, AUTO/MISSION = MISSION, AUTO/LAND = failsafe test, see :mod:`.modes`; the
SET_MODE message with the same ``custom_mode`` does the same and is answered by a COMMAND_ACK for 176),
MISSION_START (300; mode MISSION from the mission's start: first/last item params are not used),
DO_FLIGHTTERMINATION (185; param1 1: the **failsafe test**, active fault TEST -> FAILSAFE until reset),
PREFLIGHT_REBOOT_SHUTDOWN (246; param1 1: firmware reset), DO_SET_MISSION_CURRENT (224), SET_MESSAGE_INTERVAL (511), GET_MESSAGE_INTERVAL (510), REQUEST_MESSAGE (512),
REQUEST_AUTOPILOT_CAPABILITIES (520), GET_HOME_POSITION (410), PREFLIGHT_STORAGE (245).

**Robustness** (nothing from the link is trusted): every field the endpoint uses is validated first
(finite, in range, whole where an integer is meant) and a refusal is answered (COMMAND_ACK with
MAV_RESULT_DENIED / FAILED / TEMPORARILY_REJECTED, MISSION_ACK with the error, or PARAM_VALUE echoing the
current value) plus a STATUSTEXT naming the reason. ARM_DISARM param1 must be exactly 0 or 1; while in
MISSION, disarm needs param2 = 21196 (force), PREFLIGHT_REBOOT_SHUTDOWN needs param6 = 20190226
(REBOOT_SHUTDOWN_CONDITIONS_FORCE), and PREFLIGHT_STORAGE reset/load is refused (MAVLink defines no force for
it). PARAM_SET needs param_type REAL32. Message intervals: -1, 0 or whole microseconds in
[:data:`INTERVAL_MIN_US`, :data:`INTERVAL_MAX_US`]; HEARTBEAT can be neither disabled nor slowed below 1 Hz.
Each datagram is parsed by its own parser (:meth:`VehicleEndpoint._parse_datagram`), so a truncated or garbage
datagram cannot swallow the next one. Work per :meth:`~VehicleEndpoint.poll` is bounded: at most
:data:`POLL_MAX_MSGS` messages, a PARAM_REQUEST_LIST is streamed :data:`PARAM_STREAM_PER_POLL` values per poll
(requests arriving meanwhile coalesce into at most one more pass, and passes start at most every
:data:`PARAM_LIST_MIN_INTERVAL_S`), a change that rebuilds a channel image (``rebuild=True`` parameters,
storage reset/load) happens at most once per :data:`REBUILD_MIN_INTERVAL_S` (a PARAM_SET meanwhile is accepted
and echoed, and its rebuild waits for the interval, telemetry ``rebuild_pending`` showing it; a storage reset
or load meanwhile is answered MAV_RESULT_TEMPORARILY_REJECTED). A last-resort guard in
``poll`` counts ``internal_errors`` and answers STATUSTEXT (and COMMAND_ACK FAILED for a command) should a
handler still raise; the validation is meant to make it unreachable.

**Signing** (``signing_key``, 32 bytes): outgoing messages are signed; incoming unsigned or wrong-key
messages are rejected and counted (``stats()["signing_rejects"]``), except HEARTBEAT and RADIO_STATUS, which
are accepted unsigned (link liveness and radio statistics from peers that do not sign). The check is
:meth:`.signing.Signing.check`: signature first, then the future bound and the per-stream timestamp rule
(``stats()["signing_bad_signature"]``, ``..._future_timestamp``, ``..._replayed``, ``..._stale_stream``);
``signing_state`` (the hosts use ``KEYFILE.timestamps``) persists the timestamps across restarts.
"""
from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from firmware_py import vehicle  # noqa: E402
from firmware_py.design import rebuild  # noqa: E402
from firmware_py.vehicle import TELEMETRY_INDEX as TI  # noqa: E402
from firmware_py.vehicle.mission import KIND_SCHEDULE, KIND_WAYPOINTS, MAX_ITEMS, MissionLimits  # noqa: E402

from . import items as mi  # noqa: E402
from . import modes as md  # noqa: E402
from .signing import Signing  # noqa: E402
from .geo import DEFAULT_HOME, FT, Home  # noqa: E402
from .loopback import pin_to_loopback  # noqa: E402

__all__ = ["VehicleEndpoint", "NAMED_VALUES", "STREAMS", "DEFAULT_URL", "surface_pwm", "shaft_pwm",
           "pwm_to_surface", "pwm_to_shaft", "load_signing_key", "param_from_wire", "ALLOWED_UNSIGNED"]

DEFAULT_URL = "udpout:127.0.0.1:14550"

#: NAMED_VALUE_FLOAT name (<= 10 chars) -> telemetry field; C_ course rate, D_ depth rate, S_ surge channel.
#: H1, K1, GP are the channel's theta = [h1, k1, g_p]; TRK its tracking error y - y_model.
NAMED_VALUES = (
    ("C_H1", "crs_h1"), ("C_K1", "crs_k1"), ("C_GP", "crs_gp"), ("C_TRK", "crs_track_err"),
    ("D_H1", "dep_h1"), ("D_K1", "dep_k1"), ("D_GP", "dep_gp"), ("D_TRK", "dep_track_err"),
    ("S_H1", "spd_h1"), ("S_K1", "spd_k1"), ("S_GP", "spd_gp"), ("S_TRK", "spd_track_err"),
    ("RANGE_FT", "range_ft"), ("MIS_T", "mission_t_s"), ("PARAM_VER", "param_version"),
    ("RBLD_PEND", "rebuild_pending"), ("ADAPTING", "adapting"),
)

#: stream name -> (message id, default rate Hz; 0 = only on request)
STREAMS = {
    "HEARTBEAT": (0, 1.0), "SYS_STATUS": (1, 1.0), "ATTITUDE": (30, 10.0), "LOCAL_POSITION_NED": (32, 4.0),
    "GLOBAL_POSITION_INT": (33, 4.0), "VFR_HUD": (74, 4.0), "SERVO_OUTPUT_RAW": (36, 2.0),
    "NAV_CONTROLLER_OUTPUT": (62, 2.0), "MISSION_CURRENT": (42, 1.0), "NAMED_VALUE_FLOAT": (251, 1.0),
    "HOME_POSITION": (242, 0.0),
}
_ID_TO_STREAM = {mid: name for name, (mid, _) in STREAMS.items()}
_AUTOPILOT_VERSION = 148

#: message ids accepted unsigned when signing is on: HEARTBEAT, RADIO_STATUS
ALLOWED_UNSIGNED = frozenset((0, 109))

# MAVLink constants (common.xml), spelled out so this module reads without the dialect
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 0, 2, 3, 4
SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 3, 4, 5, 6
_REAL32 = 9
_CAPS = 4 | 2 | 8 | 8192        # MISSION_INT, PARAM_FLOAT, COMMAND_INT, MAVLINK2
MAV_RESULT_TEMPORARILY_REJECTED = 1
_FORCE_DISARM = 21196           # MAV_CMD_COMPONENT_ARM_DISARM param2: force (e.g. disarm in flight)
_FORCE_REBOOT = 20190226        # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN param6: REBOOT_SHUTDOWN_CONDITIONS_FORCE

# Budgets of ground-station work per poll (the poll runs between firmware ticks: a flood must cost bounded
# time, never an actuator deadline)
#: MAVLink messages handled per poll; the rest wait in the socket buffer (the kernel drops what overflows)
POLL_MAX_MSGS = 32
#: PARAM_VALUE messages of a PARAM_REQUEST_LIST sent per poll (the 43-parameter table takes 3 polls)
PARAM_STREAM_PER_POLL = 16
#: a new pass over the parameter list starts at most this often (s); requests meanwhile coalesce into one pass
PARAM_LIST_MIN_INTERVAL_S = 1.0
#: at most one channel-image rebuild (a ``rebuild=True`` parameter, storage reset/load) per this time (s)
REBUILD_MIN_INTERVAL_S = 1.0
#: accepted SET_MESSAGE_INTERVAL range (us): 1 kHz .. one per minute; HEARTBEAT at most 1 s
INTERVAL_MIN_US, INTERVAL_MAX_US, HEARTBEAT_INTERVAL_MAX_US = 1_000, 60_000_000, 1_000_000
_MSG_ID_MAX = 0xFFFFFF          # MAVLink 2 message ids are 24 bits


def surface_pwm(delta_rad: float) -> int:
    """Rudder/plane deflection (rad) -> PWM-style value: 1500 + 1000 delta (1 us per mrad)."""
    return int(min(65535, max(0, 1500 + round(1000.0 * delta_rad))))


def shaft_pwm(rpm: float) -> int:
    """Shaft speed (RPM) -> PWM-style value: 1000 + rpm / 1.5 (0..1500 RPM -> 1000..2000)."""
    return int(min(65535, max(0, 1000 + round(rpm / 1.5))))


def pwm_to_surface(pwm: int) -> float:
    """Inverse of :func:`surface_pwm` (rad, to 1 mrad)."""
    return (pwm - 1500) / 1000.0


def pwm_to_shaft(pwm: int) -> float:
    """Inverse of :func:`shaft_pwm` (RPM, to 1.5 RPM)."""
    return (pwm - 1000) * 1.5


def load_signing_key(path) -> bytes:
    """A 32-byte signing key from ``path``: 32 raw bytes, or 64 hex digits (whitespace ignored)."""
    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) == 32:
        return data
    text = data.decode("ascii", "replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise ValueError(f"signing key {path}: expected 32 bytes (or 64 hex digits), got {len(data)} bytes")


def param_from_wire(value: float, pdef) -> float:
    """A float32 from PARAM_SET as the value to try: shortest decimal of the float32, snapped to a range
    limit that rounds to the same float32."""
    v32 = np.float32(value)
    if not np.isfinite(v32):
        return float(v32)
    v = float(str(v32))
    for lim in (pdef.min, pdef.max):
        if np.float32(lim) == v32:
            return float(lim)
    return v


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _deg360(a_rad: float) -> float:
    return math.degrees(a_rad) % 360.0


def _i16(v) -> int:
    return int(max(-32768, min(32767, round(v))))


def _u16(v) -> int:
    return int(max(0, min(65535, round(v))))


def _name(s) -> str:
    if isinstance(s, bytes):
        s = s.decode("ascii", "replace")
    return str(s).split("\x00", 1)[0]


def _whole(v, lo: float, hi: float):
    """``v`` as an int when it is a finite whole number in [lo, hi], else None (a command param is a float)."""
    try:
        f = float(v)
    except (TypeError, ValueError, OverflowError):
        return None
    if not (math.isfinite(f) and f == math.floor(f) and lo <= f <= hi):
        return None
    return int(f)


def _e7(deg) -> int:
    """Degrees (float field of MISSION_ITEM) -> degE7; not finite or beyond int32 -> a value outside +-180 deg,
    so the item check refuses it with the coordinate's own result."""
    try:
        f = float(deg) * 1e7
    except (TypeError, ValueError, OverflowError):
        return 2 ** 31
    if not math.isfinite(f) or abs(f) >= 2 ** 31:
        return 2 ** 31
    return int(round(f))


class VehicleEndpoint:
    """The vehicle side of the ground-station link (see the module docstring).

    Parameters
    ----------
    url : str
        pymavlink connection string (default ``udpout:127.0.0.1:14550``); ``"none"`` disables the endpoint.
    params : firmware_py.params.ParamTable
        The live table the firmware watches (``fw_state.params``).
    fw_state : firmware_py.vehicle.VehicleState
    mission : firmware_py.vehicle.MissionStore
        The vehicle's mission store (updated in place by uploads).
    home : Home, optional
    signing_key : bytes, optional
        32 bytes: sign outgoing, reject unsigned/wrong-key incoming (HEARTBEAT, RADIO_STATUS excepted).
    signing_state : str, optional
        The signing timestamps file (:class:`.signing.Signing`), restored here, written while running and at
        :meth:`close`.
    param_file : str, optional
        Where MAV_CMD_PREFLIGHT_STORAGE writes/reads the parameter table.
    rates : dict, optional
        {stream name: Hz} overriding :data:`STREAMS` defaults (0 off).
    sysid, compid : int
    """

    def __init__(self, url, params, fw_state, mission, home: Home = DEFAULT_HOME, signing_key=None,
                 param_file=None, rates=None, sysid: int = 1, compid: int = 1, signing_state=None):
        self.url = url or DEFAULT_URL
        self.params = params
        self.fw = fw_state
        self.mission = mission
        self.home = home
        self.param_file = param_file
        self.sysid, self.compid = int(sysid), int(compid)
        self.enabled = str(self.url).lower() != "none"
        self.default_interval = {}
        for name, (_, hz) in STREAMS.items():
            hz = float((rates or {}).get(name, hz))
            if not (math.isfinite(hz) and hz >= 0):
                raise ValueError(f"stream rate for {name} must be >= 0 Hz, got {hz}")
            self.default_interval[name] = 1.0 / hz if hz > 0 else -1.0
        unknown = set(rates or {}) - set(STREAMS)
        if unknown:
            raise ValueError(f"unknown stream(s) {sorted(unknown)}; known: {', '.join(STREAMS)}")
        self.interval = dict(self.default_interval)
        self._next = {name: None for name in STREAMS}
        self.items = mi.store_to_items(mission, home)
        self.wp_seqs = tuple(range(len(self.items)))
        self.has_mission = True
        self._up = None
        self._last_mode = None
        self._last_latched = 0
        self._last_armed = None
        self._st_id = 0
        self.counts = {"rx": 0, "tx": 0, "bad_packets": 0, "param_sets": 0, "param_refused": 0, "commands": 0,
                       "commands_unsupported": 0, "commands_denied": 0, "missions_uploaded": 0,
                       "mission_errors": 0, "gcs_heartbeats": 0, "internal_errors": 0, "rx_over_budget": 0,
                       "param_lists": 0, "rebuilds": 0}
        self._plist_next = None          # next index of the parameter list being streamed (None: idle)
        self._plist_again = False        # a request arrived while streaming (or too soon): one more pass
        self._plist_started_s = -math.inf
        self._rebuild_ok_s = -math.inf   # earliest time of the next channel rebuild
        self._requested = {}             # messages asked for by REQUEST_MESSAGE & co. this poll (ordered set)
        self._now_s = 0.0
        self._rx_backlog = []            # messages of a datagram beyond the last poll's budget
        self._pending_old = {}           # {name: value before} of sets not yet applied (revert on a design error)
        self.last_gcs_heartbeat_s = None
        self.conn = None
        self._signing = None
        if not self.enabled:
            return
        from pymavlink import mavutil
        self._mavutil = mavutil
        self.conn = mavutil.mavlink_connection(self.url, source_system=self.sysid, source_component=self.compid,
                                               dialect="common", autoreconnect=True)
        pin_to_loopback(self.conn)           # udpout: receive from 127.0.0.1 only, never the wildcard address
        self.mav = self.conn.mav
        if signing_key is not None:
            try:
                self._signing = Signing(signing_key, signing_state, allow_unsigned=ALLOWED_UNSIGNED)
            except ValueError:
                self.conn.close()
                raise
            self._signing.install(self.mav)
        self.signing = signing_key is not None

    # ------------------------------------------------------------------ host API
    def poll(self, now_s: float, max_msgs: int = POLL_MAX_MSGS) -> int:
        """Handle what arrived (non-blocking, at most ``max_msgs`` messages); returns how many were handled.

        Then the per-poll work: upload timeout, the next :data:`PARAM_STREAM_PER_POLL` values of a
        parameter list, and parameter sets applied to the firmware (``apply_params``). Never raises: a
        handler that raises is counted in ``internal_errors`` and answered (see :meth:`_internal_error`).
        """
        if not self.enabled:
            return 0
        self._now_s = float(now_s)
        try:
            if self._signing is not None:
                self._signing.service()      # persist the signing timestamps when due (a writer thread)
        except Exception as exc:
            self._internal_error(exc, None)
        n = 0
        for m in self._receive(max_msgs):
            n += 1
            try:
                self._handle(m, now_s)
            except Exception as exc:             # last resort: validation should make this unreachable
                self._internal_error(exc, m)
        try:
            if self._up is not None:
                self._upload_timeout(now_s)
            self._send_requested()
            self._stream_params(now_s)
            self._apply_due(now_s)
        except Exception as exc:
            self._internal_error(exc, None)
        return n

    def _receive(self, max_msgs: int):
        """The messages of the waiting datagrams, at most ``max_msgs`` (a list; never raises)."""
        # messages of a datagram that did not fit the last poll's budget come first (nothing is dropped)
        out, self._rx_backlog = self._rx_backlog[:max_msgs], self._rx_backlog[max_msgs:]
        udp = isinstance(self.conn, self._mavutil.mavudp)
        while len(out) < max_msgs and not self._rx_backlog:
            if udp:
                try:
                    data = self.conn.recv()      # one datagram; b"" when none waits (mavudp tracks the peer)
                except OSError:
                    break
                if not data:
                    break
                msgs = self._parse_datagram(data)
            else:                                # a stream transport (tcp, serial): one parser, pymavlink's
                try:
                    m = self.conn.recv_msg()
                except Exception:
                    self.counts["bad_packets"] += 1
                    break
                if m is None:
                    break
                msgs = [m]
            room = max_msgs - len(out)
            if len(msgs) > room:                 # the rest waits for the next poll
                self.counts["rx_over_budget"] += len(msgs) - room
                self._rx_backlog = msgs[room:]
                msgs = msgs[:room]
            out.extend(msgs)
        return out

    def _parse_datagram(self, data: bytes) -> list:
        """The one place a received datagram becomes messages: a fresh parser per datagram, so a truncated or
        garbage datagram ends with it (a single stream parser would wait for the rest of a packet that never
        comes and eat the next datagram). The parser shares the connection's signing state (key, timestamps,
        reject counter). Never raises: what does not parse is counted in ``bad_packets``."""
        parser = type(self.mav)(None, self.sysid, self.compid)
        parser.robust_parsing = True
        parser.signing = self.mav.signing
        if self._signing is not None:            # signature first, then the timestamp rules (signing.py)
            parser.check_signature = self._signing.check
        try:
            msgs = parser.parse_buffer(bytes(data)) or []
        except Exception:
            self.counts["bad_packets"] += 1
            return []
        if parser.buf_len() > 0:                 # a packet cut short at the end of the datagram
            self.counts["bad_packets"] += 1
        return msgs

    def _internal_error(self, exc, m) -> None:
        """Count a handler exception and answer it (STATUSTEXT; COMMAND_ACK FAILED for a command)."""
        self.counts["internal_errors"] += 1
        try:
            typ = m.get_type() if m is not None else "host call"
            self.statustext(SEV_ERROR, f"internal error on {typ}: {type(exc).__name__} (ignored)")
            if typ in ("COMMAND_LONG", "COMMAND_INT"):
                self._after_ack = None
                self.mav.command_ack_send(int(m.command), MAV_RESULT_FAILED, 0, 0, m.get_srcSystem(),
                                          m.get_srcComponent())
                self.counts["tx"] += 1
        except Exception:
            pass

    def publish(self, now_s: float, tick: int | None = None) -> int:
        """Send the streams that are due at ``now_s`` and status texts for mode/fault changes; never raises
        (as :meth:`poll`: a failure is counted in ``internal_errors`` and answered with a STATUSTEXT)."""
        if not self.enabled:
            return 0
        try:
            return self._publish(now_s)
        except Exception as exc:                 # last resort, as in poll
            self._internal_error(exc, None)
            return 0

    def _publish(self, now_s: float) -> int:
        sent = self._status_changes()
        for name in STREAMS:
            iv = self.interval[name]
            if iv <= 0:
                continue
            due = self._next[name]
            if due is None or now_s >= due:
                sent += self._send_stream(name)
                nxt = (now_s if due is None else due) + iv
                self._next[name] = nxt if nxt > now_s else now_s + iv
        return sent

    def stats(self) -> dict:
        """Counters: rx, tx, bad_packets, signing_rejects, param_sets, param_refused, commands, ..."""
        d = dict(self.counts)
        d["signing_rejects"] = int(self.mav.signing.reject_count) if self.enabled else 0
        sg = self._signing.counts if self._signing is not None else {}
        for reason in ("bad_signature", "future_timestamp", "replayed", "stale_stream", "malformed"):
            d["signing_" + reason] = int(sg.get(reason, 0))
        return d

    def close(self) -> None:
        if self._signing is not None:
            try:
                self._signing.close()
            except OSError:
                pass               # the timestamps file could not be written: the lease on disk still holds
            self._signing = None
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
            self.conn = None
            self.enabled = False

    # ------------------------------------------------------------------ helpers
    def _t_ms(self) -> int:
        return int(round(float(self.fw.telemetry[TI["t_s"]]) * 1000.0)) & 0xFFFFFFFF

    def _t_us(self) -> int:
        return int(round(float(self.fw.telemetry[TI["t_s"]]) * 1e6))

    def statustext(self, severity: int, text: str) -> int:
        """Send a STATUSTEXT (chunked by 50 characters with a common id when longer)."""
        if not self.enabled:
            return 0
        data = text.encode("ascii", "replace")
        if len(data) <= 50:
            self.mav.statustext_send(severity, data)
            self.counts["tx"] += 1
            return 1
        self._st_id = (self._st_id % 65535) + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        for k, c in enumerate(chunks):
            self.mav.statustext_send(severity, c, id=self._st_id, chunk_seq=k)
        self.counts["tx"] += len(chunks)
        return len(chunks)

    def _status_changes(self) -> int:
        t = self.fw.telemetry
        mode = vehicle.Mode(int(t[TI["mode"]]))
        latched = int(t[TI["faults_latched"]])
        armed = bool(t[TI["armed"]])
        sent = 0
        if mode != self._last_mode:
            fa = int(t[TI["faults_active"]])
            extra = f" (faults {vehicle.Fault(fa).name or fa})" if fa else ""
            sent += self.statustext(SEV_CRITICAL if mode == vehicle.Mode.FAILSAFE else SEV_NOTICE,
                                    f"mode {mode.name}{extra}")
            self._last_mode = mode
        if armed != self._last_armed and self._last_armed is not None:
            sent += self.statustext(SEV_NOTICE, "armed" if armed else "disarmed")
        self._last_armed = armed
        new = latched & ~self._last_latched
        if new:
            names = [f.name for f in vehicle.Fault if f.value and new & f.value]
            sev = SEV_INFO if new == vehicle.Fault.SENSOR_STALE else SEV_WARNING
            sent += self.statustext(sev, "fault " + " ".join(names))
        self._last_latched = latched
        return sent

    def _ned_velocity(self):
        s = self.fw.sens
        u, v, w = float(s[0]), float(s[1]), float(s[2])
        ph, th, ps = float(s[9]), float(s[10]), float(s[11])
        cph, sph, cth, sth, cps, sps = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
        vn = cps * cth * u + (cps * sth * sph - sps * cph) * v + (cps * sth * cph + sps * sph) * w
        ve = sps * cth * u + (sps * sth * sph + cps * cph) * v + (sps * sth * cph - cps * sph) * w
        vd = -sth * u + cth * sph * v + cth * cph * w
        return vn, ve, vd

    def _send_stream(self, name: str) -> int:
        t = self.fw.telemetry
        s = self.fw.sens
        mav = self.mav
        ms = self._t_ms()
        if name == "HEARTBEAT":
            mav.heartbeat_send(*md.heartbeat_mode(int(t[TI["mode"]]), t[TI["armed"]] > 0.5))
        elif name == "SYS_STATUS":
            present, enabled, health = md.sys_status_bits(int(t[TI["mode"]]), t[TI["armed"]] > 0.5,
                                                          int(t[TI["faults_active"]]))
            errs = self.counts["bad_packets"]        # a signing reject arrives as a bad packet: counted once
            mav.sys_status_send(present, enabled, health, 0, 65535, -1, -1, 0, _u16(errs),
                                _u16(t[TI["input_rejects"]]), _u16(t[TI["stale_ticks"]]),
                                _u16(t[TI["watchdog_trips"]]), _u16(t[TI["gp_bound_hits"]]))
        elif name == "ATTITUDE":
            mav.attitude_send(ms, float(s[9]), float(s[10]), _wrap_pi(float(s[11])), float(s[3]), float(s[4]),
                              float(s[5]))
        elif name == "LOCAL_POSITION_NED":
            vn, ve, vd = self._ned_velocity()
            mav.local_position_ned_send(ms, float(s[6]) * FT, float(s[7]) * FT, float(s[8]) * FT, vn * FT, ve * FT,
                                        vd * FT)
        elif name == "GLOBAL_POSITION_INT":
            vn, ve, vd = self._ned_velocity()
            lat, lon = self.home.ft_to_int(float(s[6]), float(s[7]))
            z = float(s[8])
            hdg = int(round(_deg360(float(s[11])) * 100.0)) % 36000
            mav.global_position_int_send(ms, lat, lon, int(round(self.home.depth_to_alt_m(z) * 1000.0)),
                                         int(round(-z * FT * 1000.0)), _i16(vn * FT * 100), _i16(ve * FT * 100),
                                         _i16(vd * FT * 100), hdg)
        elif name == "VFR_HUD":
            vn, ve, vd = self._ned_velocity()
            rpm = float(t[TI["act_shaft_rpm"]])
            rpm_max = self.params.get("ACT_RPM_MAX")
            mav.vfr_hud_send(float(s[0]) * FT, math.hypot(vn, ve) * FT, int(round(_deg360(float(s[11])))) % 360,
                             _u16(100.0 * rpm / rpm_max), self.home.depth_to_alt_m(float(s[8])), -float(s[12]) * FT)
        elif name == "SERVO_OUTPUT_RAW":
            a = [float(t[TI["act_" + f]]) for f in vehicle.ACTUATOR_FIELDS]
            mav.servo_output_raw_send(self._t_us() & 0xFFFFFFFF, 0, surface_pwm(a[0]), surface_pwm(a[1]),
                                      surface_pwm(a[2]), surface_pwm(a[3]), shaft_pwm(a[4]), 0, 0, 0)
        elif name == "NAV_CONTROLLER_OUTPUT":
            x, y, z = float(s[6]), float(s[7]), float(s[8])
            rx, ry, rz = float(t[TI["ref_x_ft"]]), float(t[TI["ref_y_ft"]]), float(t[TI["ref_z_ft"]])
            bearing = _deg360(math.atan2(ry - y, rx - x))
            mav.nav_controller_output_send(0.0, 0.0, _i16(_deg360(float(t[TI["ref_psi_rad"]]))),
                                           _i16(bearing), _u16(float(t[TI["range_ft"]]) * FT), (z - rz) * FT,
                                           (float(t[TI["ref_u_fps"]]) - float(s[0])) * FT,
                                           float(t[TI["err_y_ft"]]) * FT)
        elif name == "MISSION_CURRENT":
            seq, total, state, mmode = self._mission_current()
            mav.mission_current_send(seq, total, state, mmode)
        elif name == "NAMED_VALUE_FLOAT":
            for label, field in NAMED_VALUES:
                mav.named_value_float_send(ms, label.encode(), float(t[TI[field]]))
            self.counts["tx"] += len(NAMED_VALUES)
            return len(NAMED_VALUES)
        elif name == "HOME_POSITION":
            self._send_home()
        else:  # pragma: no cover - STREAMS and this switch list the same names
            return 0
        self.counts["tx"] += 1
        return 1

    def _mission_current(self):
        t = self.fw.telemetry
        mode = int(t[TI["mode"]])
        if not self.has_mission or not self.items:
            return 0, 0, 1, 0
        idx = int(t[TI["mission_index"]])
        idx = min(max(idx, 0), len(self.wp_seqs) - 1)
        seq = self.wp_seqs[idx]
        if mode == vehicle.Mode.MISSION:
            last_t = float(self.mission.end_time_s())
            done = self.mission.kind == KIND_WAYPOINTS and float(t[TI["mission_t_s"]]) >= last_t
            return seq, len(self.items), 5 if done else 3, 1
        return seq, len(self.items), 2, 0

    def _send_home(self):
        lat, lon = self.home.ft_to_int(0.0, 0.0)
        self.mav.home_position_send(lat, lon, int(round(self.home.alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, self._t_us())

    def _send_version(self):
        self.mav.autopilot_version_send(_CAPS, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)

    # ------------------------------------------------------------------ dispatch
    def _for_me(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _handle(self, m, now_s):
        typ = m.get_type()
        if typ == "BAD_DATA":
            self.counts["bad_packets"] += 1
            return
        if m.get_srcSystem() == self.sysid and m.get_srcComponent() == self.compid:
            return  # our own echo (should not happen on udpout)
        self.counts["rx"] += 1
        h = getattr(self, "_on_" + typ, None)
        if h is None:
            return
        if typ != "HEARTBEAT" and not self._for_me(m):
            return
        h(m, now_s)

    def _on_HEARTBEAT(self, m, now_s):
        self.counts["gcs_heartbeats"] += 1
        self.last_gcs_heartbeat_s = now_s

    # ---------------------------------------------------------------- parameters
    def _send_param(self, i: int):
        p = self.params.defs[i]
        self.mav.param_value_send(p.name.encode(), float(self.params.values[i]), _REAL32, len(self.params.defs), i)
        self.counts["tx"] += 1

    def _on_PARAM_REQUEST_LIST(self, m, now_s):
        # coalesced: streamed by _stream_params; a request while a pass runs (or too soon after one started)
        # asks for one more pass, however many arrive
        self._plist_again = True

    def _stream_params(self, now_s):
        """Per poll: start a pass over the list when one is asked for and allowed, send the next values."""
        if self._plist_next is None:
            if not self._plist_again or now_s < self._plist_started_s + PARAM_LIST_MIN_INTERVAL_S:
                return
            self._plist_again = False
            self._plist_next = 0
            self._plist_started_s = now_s
            self.counts["param_lists"] += 1
        n = len(self.params.defs)
        end = min(n, self._plist_next + PARAM_STREAM_PER_POLL)
        for i in range(self._plist_next, end):
            self._send_param(i)
        self._plist_next = end if end < n else None

    def _on_PARAM_REQUEST_READ(self, m, now_s):
        idx = _whole(m.param_index, -32768, 32767)
        name = _name(m.param_id)
        n = len(self.params.defs)
        if idx is None:
            self.statustext(SEV_WARNING, "PARAM_REQUEST_READ: param_index is not an int16")
            return
        if idx >= 0:
            if idx >= n:
                self.statustext(SEV_WARNING, f"param index {idx} past the end (0..{n - 1})")
                return
            self._send_param(idx)
            return
        try:
            self._send_param(self.params.index(name))
        except KeyError:
            self.statustext(SEV_WARNING, f"unknown parameter {name!r}")

    def _on_PARAM_SET(self, m, now_s):
        name = _name(m.param_id)
        try:
            i = self.params.index(name)
        except KeyError:
            self.counts["param_refused"] += 1
            self.statustext(SEV_WARNING, f"unknown parameter {name!r}")
            return
        pdef = self.params.defs[i]
        if getattr(m, "param_type", None) != _REAL32:
            # the table is REAL32 only: another type's bytes read as a float would be a different value
            self.counts["param_refused"] += 1
            self.statustext(SEV_WARNING, f"{name}: param_type {getattr(m, 'param_type', None)} refused "
                                         "(REAL32 = 9 only)")
            return self._send_param(i)
        try:
            v = param_from_wire(m.param_value, pdef)
        except (TypeError, ValueError, OverflowError):
            v = math.nan
        old = float(self.params.values[i])
        ok, why = self.params.set(name, v)
        if ok:
            self.counts["param_sets"] += 1
            if v != old:
                self._pending_old.setdefault(name, old)
                if pdef.rebuild and now_s < self._rebuild_ok_s:
                    self.statustext(SEV_INFO, f"{name}: rebuild in {self._rebuild_ok_s - now_s:.1f} s (rate limit)")
        else:
            self.counts["param_refused"] += 1
            self.statustext(SEV_WARNING, why)
        self._send_param(i)

    def _apply_due(self, now_s):
        """Apply changed parameters, but rebuild channel images at most once per REBUILD_MIN_INTERVAL_S: a
        changed ``rebuild=True`` parameter waits (telemetry ``rebuild_pending``) and every change made
        meanwhile goes into that one rebuild. Other parameters reach the step code through the table's version
        the next tick anyway."""
        if not self._pending_old:
            return
        if now_s < self._rebuild_ok_s and any(self.params.definition(n).rebuild for n in self._pending_old):
            return
        self._apply_params()

    def _apply_params(self):
        ok, why = rebuild.apply_params(self.fw, self.params)
        olds = self._pending_old
        self._pending_old = {}
        if why.startswith("rebuilt") or not ok:
            self.counts["rebuilds"] += 1
            self._rebuild_ok_s = self._now_s + REBUILD_MIN_INTERVAL_S
        if not ok:
            for name, old in olds.items():
                self.params.set(name, old)
                self._send_param(self.params.index(name))
            rebuild.apply_params(self.fw, self.params)
            self.statustext(SEV_ERROR, f"param change reverted: {why}")
        elif why:
            self.statustext(SEV_INFO, f"params applied: {why}")
        else:
            self.statustext(SEV_INFO, "params applied")

    # ------------------------------------------------------------------ missions
    def _on_MISSION_REQUEST_LIST(self, m, now_s):
        mt = int(getattr(m, "mission_type", 0))
        n = len(self.items) if mt == 0 and self.has_mission else 0
        self.mav.mission_count_send(m.get_srcSystem(), m.get_srcComponent(), n, mt)
        self.counts["tx"] += 1

    def _send_item(self, m, seq, as_int=True):
        mt = int(getattr(m, "mission_type", 0))
        if mt != 0 or not self.has_mission or not 0 <= seq < len(self.items):
            self.mav.mission_ack_send(m.get_srcSystem(), m.get_srcComponent(), mi.INVALID_SEQUENCE, mt)
            self.counts["tx"] += 1
            return
        it = self.items[seq]
        args = (m.get_srcSystem(), m.get_srcComponent(), it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4)
        if as_int:
            self.mav.mission_item_int_send(*args, it.x, it.y, it.z, 0)
        else:
            self.mav.mission_item_send(*args, it.x * 1e-7, it.y * 1e-7, it.z, 0)
        self.counts["tx"] += 1

    def _on_MISSION_REQUEST_INT(self, m, now_s):
        if self._up is None:
            self._send_item(m, int(m.seq), True)

    def _on_MISSION_REQUEST(self, m, now_s):
        if self._up is None:
            self._send_item(m, int(m.seq), False)

    def _ack(self, peer, result, mt=0):
        self.mav.mission_ack_send(peer[0], peer[1], result, mt)
        self.counts["tx"] += 1

    def _on_MISSION_COUNT(self, m, now_s):
        peer = (m.get_srcSystem(), m.get_srcComponent())
        mt = int(getattr(m, "mission_type", 0))
        count = int(m.count)
        self._up = None
        if mt != 0:
            self.counts["mission_errors"] += 1
            return self._ack(peer, mi.UNSUPPORTED, mt)
        if int(self.fw.telemetry[TI["mode"]]) == vehicle.Mode.MISSION or self.fw.mode == vehicle.Mode.MISSION:
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, "mission upload refused in MISSION (command STANDBY first)")
            return self._ack(peer, mi.DENIED)
        if count > 2 * MAX_ITEMS:
            self.counts["mission_errors"] += 1
            return self._ack(peer, mi.NO_SPACE)
        if count == 0:
            self._clear()
            return self._ack(peer, mi.ACCEPTED)
        self._up = {"peer": peer, "count": count, "items": [], "deadline": now_s + 1.0, "retries": 0}
        self._request_next()

    def _request_next(self):
        up = self._up
        self.mav.mission_request_int_send(up["peer"][0], up["peer"][1], len(up["items"]), 0)
        self.counts["tx"] += 1

    def _upload_timeout(self, now_s):
        up = self._up
        if now_s < up["deadline"]:
            return
        up["retries"] += 1
        if up["retries"] > 5:
            self._up = None
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, "mission upload timed out")
            return
        up["deadline"] = now_s + 1.0
        self._request_next()

    def _on_MISSION_ITEM_INT(self, m, now_s):
        self._item_in(m, mi.MissionItem.from_msg(m), now_s)

    def _on_MISSION_ITEM(self, m, now_s):
        frame = {0: mi.FRAME_GLOBAL_INT, 3: mi.FRAME_GLOBAL_RELATIVE_ALT_INT}.get(int(m.frame), int(m.frame))
        it = mi.MissionItem(int(m.seq), frame, int(m.command), int(m.current), int(m.autocontinue), float(m.param1),
                            float(m.param2), float(m.param3), float(m.param4), _e7(m.x), _e7(m.y), float(m.z),
                            int(getattr(m, "mission_type", 0)))
        self._item_in(m, it, now_s)

    def _item_in(self, m, it, now_s):
        up = self._up
        if up is None:
            # no upload in progress: refused and counted (not stored, nothing else changes)
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, f"mission item {it.seq} refused: no upload in progress")
            return self._ack((m.get_srcSystem(), m.get_srcComponent()), mi.ERROR, it.mission_type & 0xFF)
        expected = len(up["items"])
        if it.seq < expected:
            return self._request_next()                 # duplicate: ask again for the one we need
        if it.seq != expected:
            self._up = None
            self.counts["mission_errors"] += 1
            return self._ack(up["peer"], mi.INVALID_SEQUENCE)
        prev = next((p for p in reversed(up["items"]) if p.command != mi.CMD_CHANGE_SPEED), None)
        kind = None
        for p in up["items"]:
            if p.command != mi.CMD_CHANGE_SPEED:
                kind = KIND_WAYPOINTS if p.command == mi.CMD_WAYPOINT else KIND_SCHEDULE
                break
        try:
            mi.check_item(it, prev, kind)
        except mi.ItemError as exc:
            self._up = None
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, str(exc))
            return self._ack(up["peer"], exc.result)
        up["items"].append(it)
        up["deadline"] = now_s + 1.0
        up["retries"] = 0
        if len(up["items"]) < up["count"]:
            return self._request_next()
        self._up = None
        try:
            store, seqs = mi.items_to_store(up["items"], self.home, self._mission_limits())
        except mi.ItemError as exc:
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, str(exc))
            return self._ack(up["peer"], exc.result)
        ok, why = vehicle.apply_mission(self.fw, store)
        if not ok:
            self.counts["mission_errors"] += 1
            self.statustext(SEV_WARNING, why)
            return self._ack(up["peer"], mi.DENIED)
        ms = self.mission
        ms.kind, ms.items, ms.start, ms.current = store.kind, store.items, store.start, 0
        self.items = tuple(up["items"])
        self.wp_seqs = seqs
        self.has_mission = True
        self.counts["missions_uploaded"] += 1
        self._ack(up["peer"], mi.ACCEPTED)
        self.statustext(SEV_INFO, f"mission accepted: {len(store)} {store.kind_name}")

    def _mission_limits(self):
        return MissionLimits.from_params(self.params, float(self.fw.ts))

    def _clear(self):
        self.items = ()
        self.wp_seqs = ()
        self.has_mission = False

    def _on_MISSION_CLEAR_ALL(self, m, now_s):
        peer = (m.get_srcSystem(), m.get_srcComponent())
        mt = int(getattr(m, "mission_type", 0))
        if mt not in (0, 255):
            return self._ack(peer, mi.ACCEPTED, mt)      # no fence or rally points to clear
        if self.fw.mode == vehicle.Mode.MISSION:
            self.statustext(SEV_WARNING, "mission clear refused in MISSION")
            return self._ack(peer, mi.DENIED, mt)
        self._clear()
        self._ack(peer, mi.ACCEPTED, mt)

    def _set_current(self, seq) -> tuple:
        if not self.has_mission or seq not in self.wp_seqs:
            return False, f"mission item {seq} is not a waypoint or schedule row"
        idx = self.wp_seqs.index(seq)
        ok, why = vehicle.command(self.fw, "mission_current", idx)
        if ok:
            self.mission.set_current(idx)
        return ok, why

    def _on_MISSION_SET_CURRENT(self, m, now_s):
        ok, why = self._set_current(int(m.seq))
        if not ok:
            self.statustext(SEV_WARNING, why)
        seq, total, state, mmode = self._mission_current()
        if ok:
            seq = int(m.seq)
        self.mav.mission_current_send(seq, total, state, mmode)
        self.counts["tx"] += 1

    # ------------------------------------------------------------------ commands
    def _on_COMMAND_LONG(self, m, now_s):
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self._command(m, int(m.command), p)

    def _on_COMMAND_INT(self, m, now_s):
        p = (m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)
        self._command(m, int(m.command), p)

    def _on_SET_MODE(self, m, now_s):
        # the message form of DO_SET_MODE (full custom_mode); answered like it, as ArduPilot and PX4 do
        main, sub = md.split_custom_mode(int(m.custom_mode))
        self._command(m, 176, (float(m.base_mode), float(main), float(sub), 0.0, 0.0, 0.0, 0.0))

    def _fw_command(self, name, value=None):
        ok, why = vehicle.command(self.fw, name, value)
        if not ok:
            self.statustext(SEV_WARNING, why)
        return MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED

    def _mode_mission(self):
        if not self.has_mission:
            self.statustext(SEV_WARNING, "MISSION refused: no mission (upload one)")
            return MAV_RESULT_DENIED
        return self._fw_command("mode", "MISSION")

    def _refuse(self, result: int, why: str) -> int:
        """A refused command: STATUSTEXT naming the reason; returns the MAV_RESULT for the ACK."""
        self.statustext(SEV_WARNING, why)
        return result

    def _in_mission(self) -> bool:
        return self.fw.mode == vehicle.Mode.MISSION or int(self.fw.telemetry[TI["mode"]]) == vehicle.Mode.MISSION

    def _command(self, m, cmd, p):
        self.counts["commands"] += 1
        self._after_ack = None
        result = self._run_command(cmd, p)
        if result == MAV_RESULT_UNSUPPORTED:
            self.counts["commands_unsupported"] += 1
        elif result != MAV_RESULT_ACCEPTED:
            self.counts["commands_denied"] += 1
        self.mav.command_ack_send(cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        self.counts["tx"] += 1
        if result == MAV_RESULT_ACCEPTED and self._after_ack is not None:
            self._after_ack()
        self._after_ack = None

    _after_ack = None

    def _run_command(self, cmd, p):
        if cmd == 400:                                   # COMPONENT_ARM_DISARM: param1 exactly 1 or 0
            arm = _whole(p[0], 0, 1)
            if arm is None:
                return self._refuse(MAV_RESULT_DENIED, f"ARM_DISARM param1 must be 1 (arm) or 0 (disarm), got {p[0]!r}")
            if arm == 0 and self._in_mission() and p[1] != _FORCE_DISARM:
                return self._refuse(MAV_RESULT_DENIED, "disarm refused in MISSION (STANDBY first, or force: "
                                                       f"param2 = {_FORCE_DISARM})")
            return self._fw_command("arm" if arm else "disarm")
        if cmd == 176:                                   # DO_SET_MODE: base mode, PX4 main, sub mode
            req, why = md.requested_mode(p[0], p[1], p[2])
            if req is None:
                return self._refuse(MAV_RESULT_DENIED, why)
            if req == ("mode", "MISSION"):
                return self._mode_mission()
            return self._fw_command(*req)
        if cmd == 300:                                   # MISSION_START
            return self._mode_mission()
        if cmd == 185:                                   # DO_FLIGHTTERMINATION: failsafe test
            if not math.isfinite(p[0]):
                return self._refuse(MAV_RESULT_DENIED, f"DO_FLIGHTTERMINATION param1 {p[0]!r} is not finite")
            return self._fw_command("failsafe_test") if p[0] >= 0.5 else MAV_RESULT_ACCEPTED
        if cmd == 246:                                   # PREFLIGHT_REBOOT_SHUTDOWN
            action = _whole(p[0], 0, 3)
            if action is None:
                return self._refuse(MAV_RESULT_DENIED, f"PREFLIGHT_REBOOT_SHUTDOWN param1 {p[0]!r} is not 0..3")
            if action != 1:
                return MAV_RESULT_UNSUPPORTED
            if self._in_mission() and p[5] != _FORCE_REBOOT:
                return self._refuse(MAV_RESULT_DENIED, "reboot refused in MISSION (STANDBY first, or force: "
                                                       f"param6 = {_FORCE_REBOOT})")
            return self._fw_command("reset")
        if cmd == 224:                                   # DO_SET_MISSION_CURRENT
            seq = _whole(p[0], 0, 65535)
            if seq is None:
                return self._refuse(MAV_RESULT_DENIED, f"DO_SET_MISSION_CURRENT: item {p[0]!r} is not a seq")
            ok, why = self._set_current(seq)
            if not ok:
                self.statustext(SEV_WARNING, why)
            return MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED
        if cmd in (510, 511, 512):                       # GET/SET_MESSAGE_INTERVAL, REQUEST_MESSAGE: param1 id
            msg_id = _whole(p[0], 0, _MSG_ID_MAX)
            if msg_id is None:
                return self._refuse(MAV_RESULT_DENIED, f"command {cmd}: message id {p[0]!r} is not 0..{_MSG_ID_MAX}")
        if cmd == 511:                                   # SET_MESSAGE_INTERVAL
            return self._set_interval(msg_id, p[1])
        if cmd == 510:                                   # GET_MESSAGE_INTERVAL
            name = _ID_TO_STREAM.get(msg_id)
            if name is None:
                return self._refuse(MAV_RESULT_DENIED, f"message {msg_id} is not streamed by this vehicle")
            iv = self.interval[name]
            self._after_ack = lambda: self.mav.message_interval_send(msg_id, int(round(iv * 1e6)) if iv > 0 else -1)
            return MAV_RESULT_ACCEPTED
        if cmd == 512:                                   # REQUEST_MESSAGE
            return self._request_message(msg_id)
        if cmd == 520:                                   # REQUEST_AUTOPILOT_CAPABILITIES
            self._requested["AUTOPILOT_VERSION"] = True
            return MAV_RESULT_ACCEPTED
        if cmd == 410:                                   # GET_HOME_POSITION
            self._requested["HOME_POSITION"] = True
            return MAV_RESULT_ACCEPTED
        if cmd == 245:                                   # PREFLIGHT_STORAGE
            action = _whole(p[0], 0, 255)
            if action is None:
                return self._refuse(MAV_RESULT_DENIED, f"PREFLIGHT_STORAGE param1 {p[0]!r} is not a whole number")
            return self._storage(action)
        return MAV_RESULT_UNSUPPORTED

    def _set_interval(self, msg_id, interval_us):
        name = _ID_TO_STREAM.get(msg_id)
        if name is None:
            self.statustext(SEV_WARNING, f"message {msg_id} is not streamed by this vehicle")
            return MAV_RESULT_DENIED
        us = _whole(interval_us, -1, INTERVAL_MAX_US)
        if us is None or 0 < us < INTERVAL_MIN_US:
            return self._refuse(MAV_RESULT_DENIED, f"interval {interval_us!r} us: -1, 0 or a whole "
                                                   f"{INTERVAL_MIN_US}..{INTERVAL_MAX_US}")
        if name == "HEARTBEAT" and (us < 0 or us > HEARTBEAT_INTERVAL_MAX_US):
            return self._refuse(MAV_RESULT_DENIED, "HEARTBEAT cannot be disabled nor slowed below 1 Hz")
        interval_us = us
        if interval_us == 0:
            self.interval[name] = self.default_interval[name]
        elif interval_us < 0:
            self.interval[name] = -1.0
        else:
            self.interval[name] = max(interval_us * 1e-6, 0.001)
        self._next[name] = None
        return MAV_RESULT_ACCEPTED

    def _request_message(self, msg_id):
        name = "AUTOPILOT_VERSION" if msg_id == _AUTOPILOT_VERSION else _ID_TO_STREAM.get(msg_id)
        if name is None:
            return self._refuse(MAV_RESULT_DENIED, f"message {msg_id} cannot be requested")
        self._requested[name] = True                 # sent once at the end of the poll, however often asked
        return MAV_RESULT_ACCEPTED

    def _send_requested(self) -> None:
        """Per poll: each requested message once (after its ACKs), so a request flood cannot multiply replies."""
        for name in self._requested:
            if name == "AUTOPILOT_VERSION":
                self._send_version()
                self.counts["tx"] += 1
            else:
                self._send_stream(name)
        self._requested.clear()

    def _storage(self, action):
        if action not in (0, 1, 2):
            return MAV_RESULT_UNSUPPORTED
        if action in (0, 2):
            # reset and load change every parameter (and rebuild the channels): not while flying a mission,
            # and at most one rebuild per REBUILD_MIN_INTERVAL_S
            if self._in_mission():
                return self._refuse(MAV_RESULT_DENIED, "parameter reset/load refused in MISSION (STANDBY first)")
            if self._now_s < self._rebuild_ok_s:
                return self._refuse(MAV_RESULT_TEMPORARILY_REJECTED, "parameter reset/load: a channel was rebuilt "
                                    f"less than {REBUILD_MIN_INTERVAL_S:g} s ago; retry in "
                                    f"{self._rebuild_ok_s - self._now_s:.1f} s")
        if action == 2:
            self._pending_old = {}
            self.params.reset_defaults()
            self._apply_params()
            return MAV_RESULT_ACCEPTED
        if not self.param_file:
            self.statustext(SEV_WARNING, "no parameter file configured")
            return MAV_RESULT_FAILED
        try:
            if action == 1:
                self.params.save(self.param_file)
                self.statustext(SEV_INFO, f"params saved to {os.path.basename(self.param_file)}")
            else:
                self._pending_old = {}
                self.params.load(self.param_file)
                self._apply_params()
        except (OSError, ValueError) as exc:
            self.statustext(SEV_ERROR, f"param storage: {exc}")
            return MAV_RESULT_FAILED
        return MAV_RESULT_ACCEPTED
