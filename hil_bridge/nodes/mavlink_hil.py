"""The node side of the HIL exchange over MAVLink (``--link mavlink``): the CAN endpoints' interface on UDP.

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

from hil_bridge.links.can_link import LATE_FRAMES_MAX, BusLost
from hil_bridge.log_errors import LogErrors

__all__ = ["PlantMavlinkNode", "FirmwareMavlinkNode", "free_udp_port", "hil_urls"]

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


class _Node:
    def __init__(self, ep, tlog_path=None):
        self.ep = ep
        self.conn = ep.conn
        self.mav = ep.conn.mav
        self.codec = ep.codec
        self.rx = _Counts()
        self.traffic = _Traffic()
        self.feed_s = 0.0
        self._log = open(tlog_path, "wb", buffering=1 << 16) if tlog_path else None
        self._pending = []
        self.log_errors = LogErrors("the HIL tlog")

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
        if self._log is not None:
            self._pending.append((time.time(), bytes(buf)))

    def _recv(self, timeout):
        """Next message (None after ``timeout`` s without one)."""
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
        if self._log is not None:
            self._pending.append((time.time(), bytes(buf)))
        return m

    def flush_log(self):
        """Write this tick's messages to the tlog (once per tick, outside the latency path).

        A failing write (disk full ...) loses this tick's entries, is counted in ``log_errors`` (one stderr
        line for the first) and never stops the node.
        """
        if self._log is None:
            return
        w = self._log.write
        try:
            for t, buf in self._pending:
                w(struct.pack(">Q", int(t * 1e6)) + buf)      # one write per entry: no half entry in the tlog
            self._log.flush()
        except (OSError, ValueError) as exc:
            self.log_errors.add(exc)
        self._pending.clear()

    def close(self):
        try:
            self.flush_log()
        finally:
            if self._log is not None:
                try:
                    self._log.close()
                except OSError as exc:
                    self.log_errors.add(exc)
                self._log = None
            self.ep.close()


class PlantMavlinkNode(_Node):
    """Plant end (the :class:`~hil_bridge.links.can_link.PlantCanEndpoint` interface the plant node uses)."""

    def __init__(self, port: int, ts_s: float, tlog_path=None):
        from hil_bridge.mavlink.hil_link import PlantHilEndpoint
        try:
            ep = PlantHilEndpoint(hil_urls(port)[0], ts_s)
        except OSError as exc:
            raise ValueError(f"cannot listen on HIL port 127.0.0.1:{port}: {exc.strerror or exc}") from None
        super().__init__(ep, tlog_path)
        self.actuators = np.zeros(5)
        self.status = np.full(5, np.nan)       # mode, fault bits, -, rejected, tick (as on CAN)
        self._addr = None
        self.t_sensors_sent = 0.0
        self.t_actuators_done = 0.0
        self.sensor_sent = 0
        self.marker_sent = 0

    def _dest(self):
        return self._addr

    def _feed(self, m, tick=None):
        """Handle one message; True when it is the actuator message of ``tick`` (decoded)."""
        typ = m.get_type()
        if typ == "HIL_ACTUATOR_CONTROLS":
            k = self.codec.tick_of(m.time_usec)
            if tick is not None and k == tick:
                t = time.perf_counter()
                self.codec.decode_actuators(m, self.actuators)
                self.feed_s += time.perf_counter() - t
                self.rx.c["accepted"] += 1
                return True
            self.rx.c["stale_tick" if tick is None or k < tick else "future_tick"] += 1
        elif typ == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.rx.c["accepted"] += 1
            self.status[0] = m.custom_mode
        else:
            self.rx.c["other"] += 1
        return False

    def wait_firmware(self, timeout_s: float) -> bool:
        """Wait (bounded) for the firmware's hello HEARTBEAT (its address); True when it came."""
        t_end = time.perf_counter() + timeout_s
        while self._addr is None:
            rem = t_end - time.perf_counter()
            if rem <= 0:
                return False
            m = self._recv(min(rem, 0.1))
            if m is not None:
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    # udpin learns the sender's address from recvfrom
                    self._addr = next(iter(self.conn.clients))
                self._feed(m)
        return True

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

    def wait_actuators(self, tick: int, deadline: float) -> bool:
        """Receive until the HIL_ACTUATOR_CONTROLS of ``tick`` was decoded, or ``perf_counter() >= deadline``."""
        late = 0
        while True:
            rem = deadline - time.perf_counter()
            if rem <= 0:                     # past the deadline: what already waits, a bounded number of them
                late += 1
                if late > LATE_FRAMES_MAX:
                    return False
            m = self._recv(min(max(rem, 0.0), 0.1))
            if m is not None:
                if self._feed(m, tick):
                    self.t_actuators_done = time.perf_counter()
                    return True
                continue
            if rem <= 0:
                return False

    def drain(self, timeout: float = 0.0, max_frames: int = 100000, quiet_s: float = 0.0, max_s: float = 1.0) -> int:
        """Feed what is waiting: first wait ``timeout``, then until quiet for ``quiet_s``, at most ``max_s``."""
        n = 0
        t_end = time.perf_counter() + max_s
        m = self._recv(timeout)
        while m is not None and n < max_frames and time.perf_counter() < t_end:
            self._feed(m)
            n += 1
            m = self._recv(quiet_s)
        return n

    def result_extra(self) -> dict:
        return {"sent": {"sensor": self.sensor_sent, "tick_marker": self.marker_sent},
                "last_status": {"mode": None if self.status[0] != self.status[0] else float(self.status[0])}}


class _Frame:
    """A packet as the CAN fault injector sees a frame (``.data``, mutable)."""

    def __init__(self, buf):
        self.data = bytearray(buf)


class FirmwareMavlinkNode(_Node):
    """Firmware end (the :class:`~hil_bridge.links.can_link.FirmwareCanEndpoint` interface the firmware node uses)."""

    def __init__(self, port: int, ts_s: float):
        from hil_bridge.mavlink.hil_link import FirmwareHilEndpoint
        super().__init__(FirmwareHilEndpoint(hil_urls(port)[1], ts_s))
        self._addr_t = self.conn.destination_addr
        self.sensors = np.zeros(14)
        self.sync_tick = -1
        self.t_sync = 0.0
        self.stopped = False
        self.started = False
        self.last_wait_silent = False
        self._held = None          # a message of a later tick, kept for the tick it belongs to

    def _dest(self):
        return self._addr_t

    def _classify(self, m):
        """(kind, tick) of a plant message: ("sensor", k), ("marker", k), ("stop", n) or (None, None)."""
        typ = m.get_type()
        if typ == "HIL_STATE_QUATERNION":
            k = self.codec.tick_of(m.time_usec)
        elif typ == "HEARTBEAT" and m.get_srcComponent() == 200:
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

    def send_status(self, tick: int, mode: int, fault_bits: int, overflow: int):
        """HEARTBEAT with the firmware mode (every 100 ms, and as the hello before tick 0)."""
        self._write(self.mav.heartbeat_encode(MAV_TYPE_SUBMARINE, 8, 0, int(mode), _FW_STATUS.get(int(mode), 0)),
                    "HEARTBEAT")

    def send_theta(self, tick: int, theta):
        """Nothing on this link (theta reaches the ground station as NAMED_VALUE_FLOAT)."""

    def send_actuators(self, tick: int, act):
        self._write(self.codec.actuators_msg(self.mav, tick, act), "HIL_ACTUATOR_CONTROLS")

    def wait_start(self, timeout_s: float, hello_period_s: float = 0.05) -> bool:
        """Hello every ``hello_period_s`` until the plant's first message of a tick arrived (kept)."""
        t_end = time.perf_counter() + timeout_s
        next_hello = 0.0
        while not self.started:
            now = time.perf_counter()
            if now >= t_end:
                return False
            if now >= next_hello:
                self.send_status(0, 0, 0, 0)
                next_hello = now + hello_period_s
            m = self._recv(min(t_end, next_hello) - now)
            if m is not None:
                kind, k = self._classify(m)
                if kind in ("sensor", "marker"):
                    self._held = (m, kind, k)
        return True

    def wait_sensors(self, tick: int, t_prev_step: float, sensor_wait_s: float, tick_timeout_s: float) -> bool:
        """Receive until the sensors of ``tick`` were decoded (True) or the deadline (False); see the module.

        A message of this tick that is no use (CRC failure, an older tick's replay) or the plant's marker
        of this tick starts the ``sensor_wait_s`` deadline, as HIL_SYNC does on CAN; ``last_wait_silent``
        is True only when nothing at all came from the plant.
        """
        deadline = t_prev_step + tick_timeout_s
        fresh = False
        heard = False
        while True:
            held, self._held = self._held, None
            if held is None:
                if self.stopped:
                    break
                rem = deadline - time.perf_counter()
                if rem <= 0:
                    break
                n0 = self.traffic.received
                m = self._recv(min(rem, 0.1))
                if m is None:
                    if self.traffic.received != n0:          # BAD_DATA: something unusable (not proof of a plant:
                        deadline = min(deadline, time.perf_counter() + sensor_wait_s)   # it ends the wait only)
                    continue
                kind, k = self._classify(m)
            else:
                m, kind, k = held
            heard = True
            if kind is None or kind == "stop":
                continue
            if k < tick:
                self.rx.c["stale_tick"] += 1
                deadline = min(deadline, time.perf_counter() + sensor_wait_s)
                continue
            if k > tick:
                self._held = (m, kind, k)                    # the plant moved on: this tick's sensors will not come
                self.rx.c["future_tick"] += 1
                break
            if kind == "marker":
                self.rx.c["accepted"] += 1
                deadline = min(deadline, self.t_sync + sensor_wait_s)
                continue
            t = time.perf_counter()
            self.codec.decode_sensors(m, self.sensors)
            self.feed_s += time.perf_counter() - t
            self.rx.c["accepted"] += 1
            fresh = True
            break
        self.last_wait_silent = not heard
        return fresh

    def drain(self, timeout: float = 0.0, max_frames: int = 1000000) -> int:
        n = 0
        m = self._recv(timeout)
        while m is not None and n < max_frames:
            self._classify(m)
            n += 1
            m = self._recv(0.0)
        return n
