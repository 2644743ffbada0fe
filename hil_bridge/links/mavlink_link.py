"""The nodes' MAVLink HIL endpoints (``--link mavlink``): :mod:`hil_bridge.links.endpoint` over UDP.

The wire is :mod:`hil_bridge.mavlink.hil_link` (HIL_STATE_QUATERNION plant -> firmware, HIL_ACTUATOR_CONTROLS
firmware -> plant, both stamped ``time_usec = tick Ts``, :class:`~hil_bridge.mavlink.hil_link.SensorCodec`
about :data:`~hil_bridge.mavlink.geo.DEFAULT_HOME`), on its own UDP port of 127.0.0.1 (the plant listens with
``udpin``, the firmware sends with ``udpout``), separate from the ground-station link. Around it the nodes
need what HIL_SYNC does on CAN; that is done with HEARTBEATs on the same port:

==========================  ========  =============================================================
message                     sender    meaning
==========================  ========  =============================================================
HEARTBEAT (compid 1)        firmware  before tick 0 every 50 ms (hello: the plant learns the address),
                                      then every 100 ms: ``custom_mode`` = firmware mode
HIL_STATE_QUATERNION        plant     the sensors of tick k
HEARTBEAT (compid 200),     plant     instead of the sensors when they are stopped on purpose
``system_status`` ACTIVE              (``stop-sensors``): ``custom_mode`` = tick, as HIL_SYNC without data
HIL_ACTUATOR_CONTROLS       firmware  the actuators of tick k, as soon as step k is done
HEARTBEAT (compid 200),     plant     after the last tick (3 times): the run is over,
``system_status`` POWEROFF            ``custom_mode`` = number of ticks
==========================  ========  =============================================================

Lockstep and realtime as on CAN (:mod:`hil_bridge.links.can_link`): the firmware steps tick k when the
sensors of tick k arrived (fresh), else at its deadline (``tick_timeout_s`` after its previous step, or
``sensor_wait_s`` after the plant's marker of tick k); a message of a later tick ends the wait at once.
Messages of an older tick are discarded and counted (``stale_tick``), MAVLink CRC failures are counted as
``bad_data``; either starts the ``sensor_wait_s`` deadline of the tick as the marker does. The plant writes every message it sent and received to a ``.tlog`` (8-byte big-endian
microseconds + the MAVLink packet, the format ``mavlogdump.py`` and MAVExplorer read), deferred to the end
of the tick like the candump log.
"""
from __future__ import annotations

import select
import struct
import time

import numpy as np

from hil_bridge.links.endpoint import (AHEAD, FRESH, MARK, NEAR, BusLost, EndpointLink, FirmwareEndpoint, PlantEndpoint,
                                      every_ticks)
from hil_bridge.mavlink.geo import DEFAULT_HOME, Home
from hil_bridge.mavlink.hil_link import FIRMWARE_COMPID, PLANT_COMPID, SensorCodec
from hil_bridge.mavlink.loopback import pin_to_loopback

__all__ = ["PlantMavlinkEndpoint", "FirmwareMavlinkEndpoint", "MavlinkHilLink", "free_udp_port", "hil_urls"]

MAV_TYPE_SUBMARINE = 12
MAV_STATE_ACTIVE = 4
MAV_STATE_POWEROFF = 7
_FW_STATUS = {0: 1, 1: 3, 2: 4, 3: 5}     # firmware mode -> MAV_STATE (as the ground-station endpoint)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free right now."""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


def hil_urls(port: int) -> tuple:
    """(plant url, firmware url) of the HIL port."""
    return f"udpin:127.0.0.1:{int(port)}", f"udpout:127.0.0.1:{int(port)}"


class _Counts:
    """Received messages by outcome (the CAN receivers' ``counts_dict``/``rejected``/``accepted``)."""

    KEYS = ("accepted", "stale_tick", "future_tick", "bad_data", "other")

    def __init__(self):
        self.c = dict.fromkeys(self.KEYS, 0)

    @property
    def accepted(self):
        return self.c["accepted"]

    @property
    def rejected(self):
        return self.c["stale_tick"] + self.c["bad_data"]

    def counts_dict(self):
        return dict(self.c)


class _Traffic:
    def __init__(self):
        self.sent = 0
        self.received = 0
        self.bytes = 0
        self.by_type = {}

    def add(self, typ, nbytes, sent):
        if sent:
            self.sent += 1
        else:
            self.received += 1
        self.bytes += nbytes
        self.by_type[typ] = self.by_type.get(typ, 0) + 1

    def to_dict(self):
        return {"messages": self.sent + self.received, "sent": self.sent, "received": self.received,
                "bytes": self.bytes, "by_type": dict(self.by_type)}


def _connect(url, compid):
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(url, source_system=1, source_component=compid, dialect="common")
    pin_to_loopback(conn)           # udpout: receive from 127.0.0.1 only, never the wildcard address
    return conn


class _MavlinkEndpoint:
    """The UDP transport of an endpoint (a mixin before the endpoint base): one datagram per message, the
    counters, the tlog entries."""

    log_name = "the HIL tlog"

    def __init__(self, conn, ts_s, home, tlog_path=None):
        self.conn = conn
        self.mav = conn.mav
        self.codec = SensorCodec(ts_s, home)
        super().__init__(open(tlog_path, "wb", buffering=1 << 16) if tlog_path else None)
        self.rx = _Counts()
        self.traffic = _Traffic()

    def _write(self, msg, typ):
        """Pack, send (one datagram) and count ``msg``; returns the packet bytes."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self._raw(buf, typ)
        return buf

    def _raw(self, buf, typ):
        try:
            self.conn.port.sendto(buf, self._dest())
        except ConnectionRefusedError:
            pass          # ICMP port unreachable from an earlier datagram (peer not up yet): UDP, no loss here
        except OSError as exc:
            raise BusLost(f"HIL UDP send failed: {type(exc).__name__}: {exc}") from None
        self.traffic.add(typ, len(buf), True)
        if self.log is not None:
            self._pending.append((time.time(), bytes(buf)))

    def _recv(self, timeout):
        """Next message (None after ``timeout`` s without one; a CRC failure is counted and is None too)."""
        conn = self.conn
        try:
            m = conn.recv_msg()
            if m is None and timeout > 0:
                select.select([conn.port], [], [], timeout)
                m = conn.recv_msg()
        except OSError as exc:
            raise BusLost(f"HIL UDP receive failed: {type(exc).__name__}: {exc}") from None
        if m is None:
            return None
        typ = m.get_type()
        if typ == "BAD_DATA":
            self.rx.c["bad_data"] += 1
            self.traffic.add(typ, len(m.data) if hasattr(m, "data") else 0, False)
            return None
        buf = m.get_msgbuf()
        self.traffic.add(typ, len(buf), False)
        if self.log is not None:
            self._pending.append((time.time(), bytes(buf)))
        return m

    def _log_entry(self, log, entry):
        log.write(struct.pack(">Q", int(entry[0] * 1e6)) + entry[1])    # one write per entry: no half entry

    def _close_transport(self):
        self.conn.close()


class PlantMavlinkEndpoint(_MavlinkEndpoint, PlantEndpoint):
    """Plant end: listens on UDP 127.0.0.1 ``port``, sends HIL_STATE_QUATERNION, receives HIL_ACTUATOR_CONTROLS.

    Parameters
    ----------
    port : int
        HIL port.
    ts_s : float
        Tick (s): the messages' ``time_usec`` is the tick's time.
    tlog_path : str, optional
        The ``.tlog`` of every message sent and received.
    home : hil_bridge.mavlink.geo.Home, optional
        Origin of the position encoding.
    """

    def __init__(self, port: int, ts_s: float, tlog_path=None, home: Home = DEFAULT_HOME):
        try:
            conn = _connect(hil_urls(port)[0], PLANT_COMPID)
        except OSError as exc:
            raise ValueError(f"cannot listen on HIL port 127.0.0.1:{port}: {exc.strerror or exc}") from None
        super().__init__(conn, ts_s, home, tlog_path)
        self.actuators = np.zeros(5)
        self.status = np.full(5, np.nan)       # mode, fault bits, -, rejected, tick (as on CAN)
        self._addr = None
        self._act_tick = -1                    # tick of the last decoded actuators
        self.sensor_sent = 0
        self.marker_sent = 0

    def _dest(self):
        return self._addr

    def _firmware_seen(self):
        return self._addr is not None

    def _actuators_ready(self, tick):
        return self._act_tick == tick

    def _feed(self, m, tick=None):
        """Handle one message; the actuator message of ``tick`` is decoded."""
        typ = m.get_type()
        if typ == "HIL_ACTUATOR_CONTROLS":
            k = self.codec.tick_of(m.time_usec)
            if tick is not None and k == tick:
                t = time.perf_counter()
                self.codec.decode_actuators(m, self.actuators)
                self.feed_s += time.perf_counter() - t
                self.rx.c["accepted"] += 1
                self._act_tick = tick
                return
            self.rx.c["stale_tick" if tick is None or k < tick else "future_tick"] += 1
        elif typ == "HEARTBEAT" and m.get_srcComponent() == FIRMWARE_COMPID:
            if self._addr is None:
                self._addr = next(iter(self.conn.clients))    # udpin learns the sender's address from recvfrom
            self.rx.c["accepted"] += 1
            self.status[0] = m.custom_mode
        else:
            self.rx.c["other"] += 1

    def send_tick(self, tick: int, sensors, reset: bool = False, run: bool = True, send_sensors: bool = True,
                  mutate=None):
        """HIL_STATE_QUATERNION of ``tick`` (or the plant's tick marker when the sensors are stopped)."""
        if send_sensors:
            buf = self.codec.sensors_msg(self.mav, tick, sensors).pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            if mutate is not None:
                box = _Frame(buf)
                mutate(tick, [box])
                buf = bytes(box.data)
            self._raw(buf, "HIL_STATE_QUATERNION")
            self.sensor_sent += 1
        else:
            self._write(self.mav.heartbeat_encode(MAV_TYPE_SUBMARINE, 8, 0, tick, MAV_STATE_ACTIVE), "HEARTBEAT")
            self.marker_sent += 1
        self.t_sensors_sent = time.perf_counter()

    def send_stop(self, tick: int):
        """The end of the run: POWEROFF HEARTBEAT (3 times; UDP)."""
        for _ in range(3):
            self._write(self.mav.heartbeat_encode(MAV_TYPE_SUBMARINE, 8, 0, tick, MAV_STATE_POWEROFF), "HEARTBEAT")

    def result_extra(self) -> dict:
        return {"sent": {"sensor": self.sensor_sent, "tick_marker": self.marker_sent},
                "last_status": {"mode": None if self.status[0] != self.status[0] else float(self.status[0])}}


class _Frame:
    """A packet as the CAN fault injector sees a frame (``.data``, mutable)."""

    def __init__(self, buf):
        self.data = bytearray(buf)


class FirmwareMavlinkEndpoint(_MavlinkEndpoint, FirmwareEndpoint):
    """Firmware end: sends to UDP 127.0.0.1 ``port``, receives HIL_STATE_QUATERNION and the plant's HEARTBEATs.

    A message of this tick that is no use (CRC failure, an older tick's replay) or the plant's marker of this
    tick starts the ``sensor_wait_s`` deadline, as HIL_SYNC does on CAN; ``last_wait_silent`` is True only
    when nothing at all came from the plant.
    """

    def __init__(self, port: int, ts_s: float, home: Home = DEFAULT_HOME):
        super().__init__(_connect(hil_urls(port)[1], FIRMWARE_COMPID), ts_s, home)
        # the status HEARTBEAT every 100 ms; at the CAN theta ticks (1000 ms) too, where theta itself is not sent
        self.status_every, self.theta_every = every_ticks(100.0, ts_s), every_ticks(1000.0, ts_s)
        self._addr_t = self.conn.destination_addr
        self.sensors = np.zeros(14)
        self._held = None          # a message of a later tick, kept for the tick it belongs to
        self._heard = False

    def _dest(self):
        return self._addr_t

    def _feed(self, m):
        """(kind, tick) of a plant message: ("sensor", k), ("marker", k), ("stop", n) or (None, None)."""
        typ = m.get_type()
        if typ == "HIL_STATE_QUATERNION":
            k = self.codec.tick_of(m.time_usec)
        elif typ == "HEARTBEAT" and m.get_srcComponent() == PLANT_COMPID:
            k = int(m.custom_mode)
            if m.system_status == MAV_STATE_POWEROFF:
                self.stopped = True
                self.sync_tick = k
                self.rx.c["accepted"] += 1
                return "stop", k
            typ = "marker"
        else:
            self.rx.c["other"] += 1
            return None, None
        self.started = True
        if k > self.sync_tick:
            self.sync_tick = k
            self.t_sync = time.perf_counter()
        return ("sensor" if typ == "HIL_STATE_QUATERNION" else "marker"), k

    def _feed_start(self, m):
        kind, k = self._feed(m)
        if kind in ("sensor", "marker"):
            self._held = (m, kind, k)

    def send_status(self, tick: int, mode: int, fault_bits: int, overflow: int):
        """HEARTBEAT with the firmware mode (every 100 ms, and as the hello before tick 0)."""
        self._write(self.mav.heartbeat_encode(MAV_TYPE_SUBMARINE, 8, 0, int(mode), _FW_STATUS.get(int(mode), 0)),
                    "HEARTBEAT")

    def send_theta(self, tick: int, theta):
        """Nothing on this link (theta reaches the ground station as NAMED_VALUE_FLOAT)."""

    def send_actuators(self, tick: int, act):
        self._write(self.codec.actuators_msg(self.mav, tick, act), "HIL_ACTUATOR_CONTROLS")

    def _begin_wait(self, tick, deadline, sensor_wait_s):
        self._heard = False
        return deadline

    def _held_event(self, tick):
        held, self._held = self._held, None
        if held is None:
            return None
        self._heard = True
        return self._event(tick, *held)

    def _next_event(self, tick, timeout):
        n0 = self.traffic.received
        m = self._recv(timeout)
        if m is None:
            # BAD_DATA: something unusable (not proof of a plant: it shortens the wait only)
            return NEAR if self.traffic.received != n0 else None
        self._heard = True
        return self._event(tick, m, *self._feed(m))

    def _event(self, tick, m, kind, k):
        if kind is None or kind == "stop":
            return None
        if k < tick:
            self.rx.c["stale_tick"] += 1
            return NEAR
        if k > tick:
            self._held = (m, kind, k)                    # the plant moved on: this tick's sensors will not come
            self.rx.c["future_tick"] += 1
            return AHEAD
        self.rx.c["accepted"] += 1
        if kind == "marker":
            return MARK
        t = time.perf_counter()
        self.codec.decode_sensors(m, self.sensors)
        self.feed_s += time.perf_counter() - t
        return FRESH

    def _silent(self, tick, fresh):
        return not self._heard


class MavlinkHilLink(EndpointLink):
    """The runner's :class:`~hil_bridge.runner.Link` over MAVLink UDP loopback (both ends in this process).

    The nodes' endpoints (:class:`PlantMavlinkEndpoint`, :class:`FirmwareMavlinkEndpoint`) on one port; a
    lockstep run reproduces :class:`~hil_bridge.mavlink.hil_link.QuantizedMavlinkLink` bit for bit.

    Parameters
    ----------
    ts_s : float
        Firmware step (tick <-> time_usec).
    port : int, optional
        UDP port on 127.0.0.1 (default: a free one).
    sync : {"lockstep", "realtime"}
    timeout_s : float
        Lockstep: longest wait for a message (then it counts as missing).
    budget_s : float
        Realtime: longest wait for a message (default Ts / 2).
    home : hil_bridge.mavlink.geo.Home, optional
    """

    name = "mavlink"

    def __init__(self, ts_s, port=None, sync="lockstep", timeout_s=2.0, budget_s=None, home: Home = DEFAULT_HOME):
        if sync not in ("lockstep", "realtime"):
            raise ValueError(f"sync must be lockstep or realtime, not {sync!r}")
        self.port = free_udp_port() if port is None else int(port)
        self.sync = sync
        plant = PlantMavlinkEndpoint(self.port, ts_s, home=home)
        fw = FirmwareMavlinkEndpoint(self.port, ts_s, home=home)
        super().__init__(plant, fw, timeout_s if sync == "lockstep" else (budget_s if budget_s is not None
                                                                            else 0.5 * ts_s))
        self.fw = fw
        fw.send_status(0, 0, 0, 0)         # the hello: the plant end learns the firmware's address
        if not plant.wait_firmware(2.0):
            self.close()
            raise OSError(f"MAVLink HIL link on 127.0.0.1:{self.port}: firmware end not heard")

    def close(self):
        self.plant.close()
        self.fw.close()
