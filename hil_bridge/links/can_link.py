"""The CAN link: plant and firmware endpoints and the lockstep/realtime frame protocol over HIL_SYNC.

Frames (all from ``hil_bridge/can/auv_hil.dbc``, E2E-protected, see :mod:`hil_bridge.can.codec`):

========  ===============  =================================================================
tick k    sender           frames, in this order
========  ===============  =================================================================
1         plant            HIL_SYNC (tick k; reset = 1 at the first tick; run = 1), 8 SENS_*
2         firmware         3 ACT_* (tick k) as soon as its step k is done
3         firmware         every :func:`status_every` ticks: FW_STATUS, FW_COUNTERS, 3 THETA_* (FD)
end       plant            HIL_SYNC (tick n, run = 0): the run is over, the firmware exits
========  ===============  =================================================================

That is the ``classic`` frame set; with ``frames="fd"`` (both ends) SENS_MOTION + SENS_POSE, ACT_ALL and
FW_STATE (CAN FD, the same signals and scaling) replace the 8 SENS_*, the 3 ACT_* and FW_STATUS + FW_COUNTERS.

Before tick 0 the firmware announces itself with FW_STATUS + FW_COUNTERS (mode BOOT, tick 0) every
50 ms; the plant starts tick 0 only after it accepted them (bounded wait), so no frame of tick 0 is lost
to a node that has not connected yet.

Lockstep: the plant sends tick k and advances only when every ACT_* frame of tick k was accepted
(:meth:`PlantCanEndpoint.wait_actuators`, bounded). The firmware steps tick k as soon as all 8 sensor
frames of tick k were accepted (fresh); otherwise at its deadline, not fresh: ``sensor_wait_s`` after the
HIL_SYNC of tick k, or ``tick_timeout_s`` after its previous step when no HIL_SYNC of tick k came (the
plant is silent: the firmware's own watchdog clock keeps ticking, so it reaches FAILSAFE after
``WD_STALE_TICKS`` such ticks). A HIL_SYNC of a later tick ends the wait for tick k at once.

Realtime uses the same frames; the plant sends on its wall-clock timer (period Ts / time scale) and
applies whatever actuator frames of tick k arrived before the next period starts.

Sessions: the plant draws a random session id at start (``os.urandom``) and carries it in every HIL_SYNC;
the firmware binds to the session of the first accepted start (reset = 1) and rejects HIL_SYNC of any other
session (reason ``session``); it counts as started, and honours a stop, only once bound.

Conflicts: a second sender on one frame ID (:class:`~hil_bridge.can.codec.Receiver`, reason ``conflict``:
a different frame with the same alive counter, or a different frame of one tick on a once-per-tick ID) and a
HIL_SYNC of another session are what :meth:`FirmwareCanEndpoint.link_conflicts` counts; the firmware node turns
them into the vehicle's LINK_CONFLICT fault (FAILSAFE), the plant node ends the run on an actuator conflict.

Authentication (``auth_key``, ``--can-auth``): both ends use the ``secoc`` frame set (the fd frames with a
freshness counter and a truncated HMAC-SHA256, :mod:`hil_bridge.can.secoc`); a frame without a valid MAC or
with an old freshness counter is rejected as ``auth`` before anything else looks at it.

Bus errors (hub gone, socket closed) raise :class:`BusLost` with a one-line reason.
"""
from __future__ import annotations

import time

import numpy as np

from hil_bridge.can.codec import AUTH_FRAMES, Reason, Transmitter, firmware_receiver, group_layouts, plant_receiver
from hil_bridge.links.endpoint import AHEAD, MARK, BusLost, EndpointLink, FirmwareEndpoint, PlantEndpoint, every_ticks

__all__ = ["BusLost", "PlantCanEndpoint", "FirmwareCanEndpoint", "CanLink", "frame_bits_worst", "bus_load",
           "status_every", "cycle_ticks", "CLASSIC_FRAMES_PER_S", "REALTIME_MAX_COUNTER_STEP"]

#: 1 Mbit/s classic CAN, 8-byte standard frames, worst-case bit stuffing (135 bits each)
CLASSIC_FRAMES_PER_S = 1e6 / 135.0

#: E2E alive-counter step a realtime receiver accepts (lockstep: 1). In realtime a frame that comes late is
#: rejected as a stale tick; with a step of 1 the next on-time frame of that ID was rejected too (skipped
#: counter), so one late tick cost two. Stale, repeated and out-of-order frames are still rejected by the tick.
REALTIME_MAX_COUNTER_STEP = 3


def cycle_ticks(group: str, ts_s: float, frames: str = "classic") -> int:
    """Ticks between two transmissions of a frame group: its DBC ``GenMsgCycleTime`` / Ts, at least 1.

    Parameters
    ----------
    group : str
        Vector group (``"status"``, ``"theta"``, ...); the longest cycle time of its frames counts.
    ts_s : float
        Tick (s).
    frames : {"classic", "fd"}, optional
        Frame set.

    Returns
    -------
    int
    """
    return every_ticks(max(lay.cycle_time_ms or 0 for lay in group_layouts(group, frames=frames)), ts_s)


def status_every(ts_s: float, frames: str = "classic") -> int:
    """Ticks between status transmissions: :func:`cycle_ticks` of the status frames."""
    return cycle_ticks("status", ts_s, frames)


def frame_bits_worst(length: int, is_fd: bool = False) -> int:
    """Bits on the wire of one standard-ID data frame with worst-case stuffing, interframe space included.

    Classic CAN: ``8 n + 44 + floor((34 + 8 n - 1) / 4) + 3`` (135 bits for 8 bytes, so 1 Mbit/s carries
    7 407 such frames/s). CAN FD without bit-rate switch (the whole frame at the nominal 1 Mbit/s):
    22 arbitration/control bits (SOF, 11-bit ID, RRS, IDE, FDF, res, BRS, ESI, DLC) and 8 n data bits
    with dynamic stuffing ``floor((22 + 8 n - 1) / 4)``; stuff count 4 bits; CRC-17 (n <= 16) or CRC-21;
    fixed stuff bits ``ceil((4 + crc) / 4)``; CRC delimiter, ACK slot and delimiter, 7 EOF, 3 IFS. A
    20-byte theta frame: 272 bits, 2.0 classic 8-byte frames.

    Parameters
    ----------
    length : int
        Data bytes.
    is_fd : bool
        CAN FD frame.

    Returns
    -------
    int
    """
    n = int(length)
    if not is_fd:
        return 8 * n + 44 + (34 + 8 * n - 1) // 4 + 3
    head = 22 + 8 * n
    crc = 17 if n <= 16 else 21
    return head + (head - 1) // 4 + 4 + crc + -(-(4 + crc) // 4) + 13


class _Traffic:
    """Frame and worst-case bit counts of everything an endpoint sent and received."""

    def __init__(self):
        self.frames = 0
        self.classic = 0
        self.fd = 0
        self.bits = 0
        self._bits = {}

    def add(self, msg):
        key = (msg.dlc, msg.is_fd)
        b = self._bits.get(key)
        if b is None:
            b = self._bits[key] = frame_bits_worst(len(msg.data), msg.is_fd)
        self.frames += 1
        if msg.is_fd:
            self.fd += 1
        else:
            self.classic += 1
        self.bits += b

    def to_dict(self):
        return {"frames": self.frames, "classic_frames": self.classic, "fd_frames": self.fd,
                "bits_worst": self.bits}


def bus_load(traffic: dict, seconds: float) -> dict:
    """Bus load of ``traffic`` (a ``_Traffic.to_dict()``) over ``seconds`` of bus time at 1 Mbit/s.

    Returns frames/s, worst-case bits/s, the fraction of a 1 Mbit/s bus, and the classic-frame equivalent
    (bits / 135) to set against :data:`CLASSIC_FRAMES_PER_S` (7 407 frames/s).
    """
    s = float(seconds) if seconds > 0 else float("nan")
    bits_s = traffic["bits_worst"] / s
    return {"frames_per_s": traffic["frames"] / s, "classic_frames_per_s": traffic["classic_frames"] / s,
            "fd_frames_per_s": traffic["fd_frames"] / s, "bits_per_s_worst": bits_s,
            "load_fraction_1mbit": bits_s / 1e6, "classic_equiv_frames_per_s": bits_s / 135.0,
            "classic_limit_frames_per_s": CLASSIC_FRAMES_PER_S,
            "fd_counting": "CAN FD frames at the 1 Mbit/s nominal rate without bit-rate switch, worst-case "
                           "stuffing (20-byte theta frame = 272 bits = 2.0 classic 8-byte frames)"}


def _auth(auth_key, role, frames):
    """(frame set, SecOC context or None) of an endpoint: the secoc set when keyed (only on top of fd)."""
    if auth_key is None:
        return frames, None
    from hil_bridge.can.secoc import SecocContext
    if frames not in ("fd", AUTH_FRAMES):
        raise ValueError(f"CAN authentication uses the fd frames (secoc set), not {frames!r}")
    return AUTH_FRAMES, SecocContext(auth_key, role)


class _CanEndpoint:
    """The CAN transport of an endpoint (a mixin before :class:`~hil_bridge.links.endpoint.PlantEndpoint` or
    :class:`~hil_bridge.links.endpoint.FirmwareEndpoint`): frame set and SecOC context, send (one
    ``send_many`` write per frame group when the bus has it: :class:`hil_bridge.can.remote.FastRemoteBus`,
    frame by frame otherwise), receive, traffic, candump entries.

    Parameters
    ----------
    bus : can.BusABC
        Open bus (:meth:`close` shuts it down).
    log : hil_bridge.can.CandumpLog, optional
        Every frame sent and received is logged (``T``/``R``); :meth:`close` closes it.
    frames : {"classic", "fd"}, optional
        Frame set (:data:`hil_bridge.can.codec.FRAME_SETS`), the same on both ends.
    auth_key : bytes, optional
        SecOC key (:func:`hil_bridge.can.secoc.load_key`): the authenticated ``secoc`` frame set (``frames`` fd).
    realtime : bool, optional
        Realtime sync: the receiver accepts an alive-counter step of :data:`REALTIME_MAX_COUNTER_STEP`.
    """

    log_name = "the CAN log"
    role = ""

    def __init__(self, bus, log=None, frames: str = "classic", auth_key=None, realtime: bool = False,
                 real: str = "double"):
        import can

        super().__init__(log)
        self.real = real
        self.bus = bus
        self._send_many = getattr(bus, "send_many", None)
        self.clock = time.time
        self.traffic = _Traffic()
        self._scratch = can.Message(is_extended_id=False, check=False)
        self.frames, self.auth = _auth(auth_key, self.role, frames)
        self.rx = (plant_receiver if self.role == "plant" else firmware_receiver)(frames=self.frames, auth=self.auth,
                                                                                  real=real)
        if realtime:
            self.rx.max_counter_step = REALTIME_MAX_COUNTER_STEP   # a late frame costs one tick, not two

    def _tx(self, group):
        return Transmitter(group, frames=self.frames, auth=self.auth, real=self.real)

    def _sent(self, m):
        self.traffic.add(m)
        if self.log is not None:
            self._pending.append((self.clock(), False, m.arbitration_id, bytes(m.data), m.is_fd))

    def _send(self, msgs):
        """Send one group of frames (one write when the bus can), counted and logged."""
        try:
            if self._send_many is not None:
                self._send_many(msgs)
                for m in msgs:
                    self._sent(m)
            else:
                for m in msgs:
                    self.bus.send(m, timeout=0.5)
                    self._sent(m)
        except Exception as exc:  # hub gone: BrokenPipeError, ConnectionError, WebsocketClosed ...
            raise BusLost(f"bus send failed: {type(exc).__name__}: {exc}".strip().rstrip(":")) from None

    def _recv(self, timeout):
        try:
            msg = self.bus.recv(timeout)
        except Exception as exc:
            raise BusLost(f"bus receive failed: {type(exc).__name__}: {exc}".strip().rstrip(":")) from None
        if msg is not None:
            self.traffic.add(msg)
            if self.log is not None:
                self._pending.append((self.clock(), True, msg))
        return msg

    def _log_entry(self, log, entry):
        if entry[1]:
            log.write(entry[2], timestamp=entry[0], is_rx=True)
        else:
            sc = self._scratch
            sc.arbitration_id, sc.data, sc.is_fd = entry[2], entry[3], entry[4]
            sc.dlc = len(entry[3])
            log.write(sc, timestamp=entry[0], is_rx=False)

    def _close_transport(self):
        self.bus.shutdown()


class PlantCanEndpoint(_CanEndpoint, PlantEndpoint):
    """Plant end: sends HIL_SYNC + sensor frames, receives actuator, status and theta frames.

    Parameters: bus, log, frames, auth_key, realtime as :class:`_CanEndpoint`.

    Attributes
    ----------
    rx : hil_bridge.can.codec.Receiver
        Plant receiver; ``rx.values["actuator"]`` is the actuator vector to apply (last accepted).
    session : int
        This plant's session id (random, carried in HIL_SYNC).
    """

    role = "plant"

    def __init__(self, bus, log=None, frames: str = "classic", auth_key=None, realtime: bool = False):
        super().__init__(bus, log, frames, auth_key, realtime)
        self.tx_sync = self._tx("sync")   # draws the session id
        self.session = self.tx_sync.session
        self.tx_sensor = self._tx("sensor")
        self.actuators = self.rx.values["actuator"]
        self.status = self.rx.values["status"]
        self._sync = np.zeros(3)

    def _feed(self, msg, tick=None):
        self.rx.feed(msg)

    def _firmware_seen(self):
        return self.rx.group_tick("status") >= 0

    def _expect_actuators(self, tick):
        self.rx.expect(tick, groups=("actuator",))

    def _actuators_ready(self, tick):
        return self.rx.complete("actuator", tick)

    def send_tick(self, tick: int, sensors, reset: bool = False, run: bool = True, send_sensors: bool = True,
                  mutate=None):
        """HIL_SYNC then the sensor frames of ``tick`` (8 classic, or SENS_MOTION and SENS_POSE), one group."""
        self._sync[1] = 1.0 if reset else 0.0
        self._sync[2] = 1.0 if run else 0.0
        msgs = list(self.tx_sync.encode(self._sync, tick))
        if send_sensors:
            sens = self.tx_sensor.encode(sensors, tick)
            if mutate is not None:
                mutate(tick, sens)
            msgs += sens
        self._send(msgs)
        self.t_sensors_sent = time.perf_counter()

    def send_stop(self, tick: int):
        """HIL_SYNC with run = 0: the run ends (the firmware exits)."""
        self._sync[1] = 0.0
        self._sync[2] = 0.0
        self._send(self.tx_sync.encode(self._sync, tick))

    def actuator_conflict(self):
        """``"ID 0x..., tick k"`` of a second sender on the actuator frames, or None."""
        if not self.rx.conflicts["actuator"]:
            return None
        fid, tick = self.rx.last_conflicts["actuator"]
        return f"ID 0x{fid:03X}, tick {tick}"

    def result_extra(self) -> dict:
        st = self.status
        return {"sent": {"sync": self.tx_sync.frames_sent, "sensor": self.tx_sensor.frames_sent,
                         "saturated": self.tx_sensor.saturated, "non_finite": self.tx_sensor.non_finite},
                "last_status": {"mode": _num(st[0]), "fault_bits": _num(st[1]), "rejected_count": _num(st[3]),
                                "tick": _num(st[4])},
                "conflicts": dict(self.rx.conflicts), "can_auth": self.auth is not None}


def _num(v):
    v = float(v)
    return None if v != v else v


class FirmwareCanEndpoint(_CanEndpoint, FirmwareEndpoint):
    """Firmware end: receives HIL_SYNC + sensor frames, sends actuator, status and theta frames.

    Parameters: bus, log, frames, auth_key, realtime as :class:`_CanEndpoint`; ``ts_s`` (tick, s), when given,
    sets the status and theta cadence to the DBC's cycle times (:func:`cycle_ticks`); ``real`` the firmware's
    conversion of the physical values (:func:`hil_bridge.can.codec.wire_real` of its target: ``single`` decodes the
    sensors and encodes the actuators in float32 operations, as the f32 C build).

    Attributes
    ----------
    rx : hil_bridge.can.codec.Receiver
        Firmware receiver (its counters are the firmware's rejected-frame counters by reason; ``rx.session`` is
        the bound plant session).
    sync_tick : int
        Tick of the last accepted HIL_SYNC (-1 before the first); ``stopped``: it said run = 0.
    """

    role = "firmware"
    stop_needs_silence = True       # a stop forged ahead of the plant is followed by the plant's own HIL_SYNC

    def __init__(self, bus, log=None, frames: str = "classic", auth_key=None, realtime: bool = False, ts_s=None,
                 real: str = "double"):
        super().__init__(bus, log, frames, auth_key, realtime, real)
        if ts_s is not None:
            self.status_every = cycle_ticks("status", ts_s, self.frames)   # GenMsgCycleTime in ticks (>= 1)
            self.theta_every = cycle_ticks("theta", ts_s, self.frames)
        self.sync_id = group_layouts("sync", frames=self.frames)[0].frame_id
        self.tx_act = self._tx("actuator")
        self.tx_status = self._tx("status")
        self.tx_theta = self._tx("theta")
        self.sensors = self.rx.values["sensor"]
        self._syncv = self.rx.values["sync"]
        self._status = np.zeros(5)
        self._acc0 = 0

    def _feed(self, msg):
        """Feed one frame; track HIL_SYNC (start, stop, tick, arrival time)."""
        t = time.perf_counter()
        r = self.rx.feed(msg)
        self.feed_s += time.perf_counter() - t
        if r == Reason.ACCEPTED and msg.arbitration_id == self.sync_id and not msg.is_extended_id \
                and self.rx.session is not None:      # only the bound session's HIL_SYNC start, steer or stop
            self.sync_tick = int(self._syncv[0])
            self.t_sync = time.perf_counter()
            self.started = True
            if self._syncv[2] < 0.5:
                self.stopped = True
        return r

    def link_conflicts(self) -> int:
        """Frames that show a second sender: ``conflict`` and ``session`` rejections (never decreases)."""
        c = self.rx.counts
        return int(c[Reason.CONFLICT] + c[Reason.SESSION])

    def stop_conflicts(self) -> int:
        return self.rx.conflicts["sync"]

    def describe_conflict(self) -> str:
        fid, tick = self.rx.last_conflict or (self.sync_id, None)
        return (f"ID 0x{fid:03X}{'' if tick is None else f', frame tick {tick}'}; "
                f"{self.rx.count('session')} HIL_SYNC of another session")

    def conflict_state(self):
        return {"by_group": dict(self.rx.conflicts), "session": self.rx.session, "can_auth": self.auth is not None}

    def _status_frames(self, tick: int, mode: int, fault_bits: int, overflow: int):
        """The encoded status frames of ``tick`` (FW_STATUS + FW_COUNTERS, or FW_STATE); rejected count from the rx."""
        v = self._status
        v[0] = mode
        v[1] = int(fault_bits) & 0xFFFF
        v[2] = overflow
        v[3] = self.rx.rejected
        v[4] = tick
        return self.tx_status.encode(v, tick)

    def send_status(self, tick: int, mode: int, fault_bits: int, overflow: int):
        """The status frames of ``tick`` (rejected count from the receiver, saturating on the wire)."""
        self._send(self._status_frames(tick, mode, fault_bits, overflow))

    def send_theta(self, tick: int, theta):
        """The three THETA_* CAN FD frames of ``tick`` (h1, k1, gp, tracking error per channel)."""
        self._send(self.tx_theta.encode(theta, tick))

    def send_telemetry(self, tick: int, mode: int, fault_bits: int, overflow: int, theta=None):
        """The status frames and (``theta`` given) the three THETA_* frames of ``tick``, one group."""
        msgs = list(self._status_frames(tick, mode, fault_bits, overflow))
        if theta is not None:
            msgs += self.tx_theta.encode(theta, tick)
        self._send(msgs)

    def send_actuators(self, tick: int, act):
        """The actuator frames of ``tick`` (3 ACT_* or one ACT_ALL)."""
        self._send(self.tx_act.encode(act, tick))

    def _begin_wait(self, tick, deadline, sensor_wait_s):
        self.rx.expect(tick, groups=("sensor",))
        self._acc0 = self.rx.accepted
        if self.sync_tick >= tick:
            deadline = min(deadline, self.t_sync + sensor_wait_s) if self.sync_tick == tick else 0.0
        return deadline

    def _sensors_ready(self, tick):
        return self.rx.complete("sensor", tick)

    def _next_event(self, tick, timeout):
        msg = self._recv(timeout)
        if msg is not None and self._feed(msg) == Reason.ACCEPTED and msg.arbitration_id == self.sync_id:
            if self.sync_tick == tick:
                return MARK
            if self.sync_tick > tick:
                return AHEAD
        return None

    def _silent(self, tick, fresh):
        # silent: nothing accepted and the plant is not ahead (a firmware running late skips ticks the plant
        # already left with a zero-length wait: that is lateness, counted as not fresh, not a lost plant)
        return self.rx.accepted == self._acc0 and not fresh and self.sync_tick < tick


class CanLink(EndpointLink):
    """Both ends of the CAN link in one process, behind the runner's :class:`~hil_bridge.runner.Link`.

    ``run_lockstep(plant, sensors, fw, CanLink(bus_a, bus_b))`` runs the lockstep protocol through real
    python-can buses (two ``virtual`` buses on one channel, or two clients of a hub).

    Parameters
    ----------
    plant_bus, firmware_bus : can.BusABC
        Two buses on one wire (each receives what the other sends).
    timeout_s : float
        Bound on every wait (missing actuators raise ``TimeoutError``).
    owns_buses : bool
        :meth:`close` shuts the buses down.
    frames : {"classic", "fd"}, optional
        Frame set of both ends.
    auth_key : bytes, optional
        SecOC key of both ends (the ``secoc`` frame set; ``frames`` fd).
    """

    name = "can"

    def __init__(self, plant_bus, firmware_bus, timeout_s: float = 2.0, owns_buses: bool = True,
                 frames: str = "classic", auth_key=None):
        super().__init__(PlantCanEndpoint(plant_bus, frames=frames, auth_key=auth_key),
                         FirmwareCanEndpoint(firmware_bus, frames=frames, auth_key=auth_key), timeout_s, strict=True)
        self.owns = owns_buses

    @classmethod
    def virtual(cls, channel=None, **kw):
        """Two python-can ``virtual`` buses on a fresh channel."""
        import uuid

        import can
        ch = channel or f"hil-{uuid.uuid4().hex[:8]}"
        return cls(can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch), **kw)

    def send_sensors(self, tick, sensors):
        if self.plant.auth is not None and self.plant.auth.nonce is None:
            # the nodes' start-up handshake: the firmware's hello tells the plant its boot nonce
            self.firmware.send_status(0, 0, 0, 0)
            if not self.plant.wait_firmware(self.wait_s):
                raise TimeoutError(f"no authentic firmware hello within {self.wait_s} s")
        super().send_sensors(tick, sensors)

    def close(self):
        if self.owns:
            for ep in (self.plant, self.firmware):
                try:
                    ep.close()
                except Exception:
                    pass
            self.owns = False
