"""The node endpoints' base: the plant's and the firmware's end of a link, with the lockstep/deadline protocol once.

A node process (plant or firmware) talks to the other node through one endpoint. What the two ends do per
tick is the same on every link, and is written here:

- the firmware announces itself (:meth:`FirmwareEndpoint.wait_start`: status every 50 ms until the plant's
  first message); the plant waits for that announcement (:meth:`PlantEndpoint.wait_firmware`);
- the firmware waits for the sensors of tick k with a deadline (:meth:`FirmwareEndpoint.wait_sensors`:
  ``tick_timeout_s`` after its previous step, shortened to ``sensor_wait_s`` after the plant's marker of
  tick k; a message of a later tick ends the wait at once) and says whether the plant was silent;
- the plant waits for the actuators of tick k until a deadline, and past it still reads a bounded number
  of queued messages (:meth:`PlantEndpoint.wait_actuators`, :data:`LATE_FRAMES_MAX`);
- both read what is left at the end (:meth:`NodeEndpoint.drain`), log every message sent and received
  at the end of the tick (:meth:`NodeEndpoint.flush_log`) and count their traffic.

:class:`EndpointLink` puts both ends in one process behind the runner's Link protocol.

A link implements only send, receive and classify (the hooks named in each class); the CAN endpoints are in
:mod:`hil_bridge.links.can_link`, the MAVLink HIL ones in :mod:`hil_bridge.links.mavlink_link`. A bus or
socket failure raises :class:`BusLost`.
"""
from __future__ import annotations

import time

from hil_bridge.log_errors import LogErrors

__all__ = ["BusLost", "LATE_FRAMES_MAX", "every_ticks", "NodeEndpoint", "PlantEndpoint", "FirmwareEndpoint",
           "EndpointLink", "FRESH", "MARK", "NEAR", "AHEAD"]

#: messages a plant's actuator wait still reads after its deadline (what queued while the plant itself was late)
LATE_FRAMES_MAX = 256

#: what one message means to :meth:`FirmwareEndpoint.wait_sensors` (None: nothing for this tick)
FRESH = 1   # the sensors of the tick are complete
MARK = 2    # the plant's marker of the tick: the deadline becomes ``t_sync + sensor_wait_s``
NEAR = 3    # something from the plant that is no use for the tick: the deadline becomes now + ``sensor_wait_s``
AHEAD = 4   # the plant moved on to a later tick: this tick's sensors will not come


def every_ticks(period_ms: float, ts_s: float) -> int:
    """Ticks of ``ts_s`` between two transmissions with a period of ``period_ms``, at least 1."""
    return max(1, int(round(period_ms / (1000.0 * float(ts_s)))))


class BusLost(Exception):
    """The bus failed (send or receive raised): the message is the one-line reason."""


class NodeEndpoint:
    """What both ends share: the deferred log, its write errors, ``drain`` and ``close``.

    A link implements ``_recv(timeout)`` (the next message or None, counted in ``traffic``, logged),
    ``_feed(msg)`` (classify it: the counters of ``rx``), ``_log_entry(log, entry)`` and ``_close_transport()``.

    Parameters
    ----------
    log : object, optional
        Log of every message sent and received (candump, tlog); written by :meth:`flush_log`.

    Attributes
    ----------
    feed_s : float
        Time spent verifying/decoding messages since the node last cleared it.
    log_errors : hil_bridge.log_errors.LogErrors
        Failed log writes (the run goes on; the node reports them).
    """

    #: the log's name in the write-error warning
    log_name = "the link log"

    def __init__(self, log=None):
        self.log = log
        self._pending = []      # messages are logged at flush_log (end of tick), outside the latency path
        self.feed_s = 0.0
        self.log_errors = LogErrors(self.log_name)

    def flush_log(self):
        """Write the messages of this tick to the log and push it to the OS (once per tick).

        A failing write (disk full ...) loses this tick's entries, is counted in ``log_errors`` (one stderr
        line for the first) and never stops the node.
        """
        log = self.log
        if log is None:
            return
        try:
            for entry in self._pending:
                self._log_entry(log, entry)
            log.flush()
        except (OSError, ValueError) as exc:
            self.log_errors.add(exc)
        self._pending.clear()

    def drain(self, timeout: float = 0.0, max_frames: int = 100000, quiet_s: float = 0.0,
              max_s: float = 1.0) -> int:
        """Feed every message waiting: the first wait up to ``timeout``, then until the link has been quiet for
        ``quiet_s`` (0: only what is already there), at most ``max_frames`` and ``max_s`` in all; returns the
        number fed."""
        n = 0
        t_end = time.perf_counter() + max_s
        msg = self._recv(timeout)
        while msg is not None:
            self._feed(msg)
            n += 1
            if n >= max_frames or time.perf_counter() >= t_end:
                break
            msg = self._recv(quiet_s)
        return n

    def close(self):
        """Flush and close the log (a failure is counted in ``log_errors``), then the bus or socket."""
        try:
            self.flush_log()
        finally:
            log, self.log = self.log, None
            if log is not None:
                try:
                    log.close()
                except (OSError, ValueError) as exc:
                    self.log_errors.add(exc)
            self._close_transport()


class PlantEndpoint(NodeEndpoint):
    """The plant's end: sends the sensors of each tick, waits for the firmware's actuators.

    A link implements ``send_tick(tick, sensors, reset=False, run=True, send_sensors=True, mutate=None)``
    (the plant's marker and the sensors of ``tick``; ``send_sensors`` False: the marker only, fault injection;
    ``mutate(tick, messages)`` may change the messages' ``.data`` first), ``send_stop(tick)`` (the end of the
    run), ``result_extra()`` (its entries of ``plant_result.json``), ``_firmware_seen()`` (the firmware's
    announcement was accepted), ``_actuators_ready(tick)`` and optionally ``_expect_actuators(tick)``; its
    ``_feed(msg, tick=None)`` gets the tick waited for.

    Attributes
    ----------
    actuators : numpy.ndarray
        (5,) actuator vector to apply (the last accepted).
    t_sensors_sent : float
        ``perf_counter`` time the last sensor message was handed to the link.
    t_actuators_done : float
        ``perf_counter`` time the actuators of the waited tick became complete.
    """

    def __init__(self, log=None):
        super().__init__(log)
        self.t_sensors_sent = 0.0
        self.t_actuators_done = 0.0

    def actuator_conflict(self):
        """None, or what shows a second sender on the actuator messages (the plant ends the run)."""
        return None

    def _expect_actuators(self, tick: int):
        pass

    def wait_firmware(self, timeout_s: float) -> bool:
        """Wait (bounded) until the firmware's announcement was accepted; True when it was."""
        t_end = time.perf_counter() + timeout_s
        while not self._firmware_seen():
            rem = t_end - time.perf_counter()
            if rem <= 0:
                return False
            msg = self._recv(min(rem, 0.1))
            if msg is not None:
                self._feed(msg)
        return True

    def wait_actuators(self, tick: int, deadline: float) -> bool:
        """Feed messages until the actuators of ``tick`` are complete or ``perf_counter() >= deadline``.

        Returns
        -------
        bool
            True when the actuators of ``tick`` are complete (``t_actuators_done`` set).
        """
        self._expect_actuators(tick)
        late = 0
        while not self._actuators_ready(tick):
            rem = deadline - time.perf_counter()
            # past the deadline, still take what already waits (without blocking): a plant that was itself
            # late (descheduled, stopped) must read the firmware's messages, not call a present firmware silent;
            # at most LATE_FRAMES_MAX of them, so a sender that keeps the queue full cannot hold the wait open
            if rem <= 0:
                late += 1
                if late > LATE_FRAMES_MAX:
                    return False
            msg = self._recv(min(rem, 0.1) if rem > 0 else 0.0)
            if msg is not None:
                self._feed(msg, tick)
            elif rem <= 0:
                return False
        self.t_actuators_done = time.perf_counter()
        return True


class FirmwareEndpoint(NodeEndpoint):
    """The firmware's end: waits for the sensors of each tick, sends actuators, status and theta.

    A link implements ``send_status(tick, mode, fault_bits, overflow)`` (also the announcement before tick 0),
    ``send_theta(tick, theta)``, ``send_actuators(tick, act)`` and, for
    :meth:`wait_sensors`, ``_next_event(tick, timeout)`` (receive and classify one message: None or one of
    :data:`FRESH`, :data:`MARK`, :data:`NEAR`, :data:`AHEAD`) and ``_silent(tick, fresh)``; optionally
    ``_begin_wait``, ``_held_event``, ``_sensors_ready`` and ``_feed_start``.

    Attributes
    ----------
    sensors : numpy.ndarray
        (14,) sensor vector of the last accepted messages.
    sync_tick : int
        Tick of the plant's last accepted marker (-1 before the first).
    t_sync : float
        ``perf_counter`` time that marker arrived.
    started, stopped : bool
        The plant started the run; the plant said the run is over.
    last_wait_silent : bool
        The last :meth:`wait_sensors` heard nothing from the plant (a late firmware skipping ticks the plant
        already left is not silence).
    """

    #: a stop before the planned end counts only once the plant stays silent after it (a link whose stop can
    #: be forged by another sender on the wire)
    stop_needs_silence = False
    #: ticks between status / theta transmissions (:meth:`telemetry_due`)
    status_every = theta_every = 1

    def __init__(self, log=None):
        super().__init__(log)
        self.sync_tick = -1
        self.t_sync = 0.0
        self.stopped = False
        self.started = False
        self.last_wait_silent = False

    def telemetry_due(self, tick: int) -> tuple:
        """(status, theta): what tick ``tick`` sends after its step (a theta tick sends the status too)."""
        theta = tick % self.theta_every == 0
        return theta or tick % self.status_every == 0, theta

    def send_telemetry(self, tick: int, mode: int, fault_bits: int, overflow: int, theta=None):
        """The status and (``theta`` given) the theta messages of ``tick``."""
        self.send_status(tick, mode, fault_bits, overflow)
        if theta is not None:
            self.send_theta(tick, theta)

    def link_conflicts(self) -> int:
        """Messages that show a second sender (never decreases); 0 on a link that cannot tell."""
        return 0

    def stop_conflicts(self) -> int:
        """Conflicts on the plant's marker (a forged stop is followed by one); see :attr:`stop_needs_silence`."""
        return 0

    def describe_conflict(self) -> str:
        """One line on the last conflict (which ID, which tick)."""
        return ""

    def conflict_state(self):
        """The link's entries of ``link_conflicts`` in ``firmware_result.json``, None on a link without them."""
        return None

    def _feed_start(self, msg):
        self._feed(msg)

    def _begin_wait(self, tick: int, deadline: float, sensor_wait_s: float) -> float:
        return deadline

    def _held_event(self, tick: int):
        return None

    def _sensors_ready(self, tick: int) -> bool:
        return False

    def wait_start(self, timeout_s: float, hello_period_s: float = 0.05) -> bool:
        """Announce (status, mode BOOT) every ``hello_period_s`` until the plant's first message arrives."""
        t_end = time.perf_counter() + timeout_s
        next_hello = 0.0
        while not self.started:
            now = time.perf_counter()
            if now >= t_end:
                return False
            if now >= next_hello:
                self.send_status(0, 0, 0, 0)
                next_hello = now + hello_period_s
            msg = self._recv(min(t_end, next_hello) - now)
            if msg is not None:
                self._feed_start(msg)
        return True

    def wait_sensors(self, tick: int, t_prev_step: float, sensor_wait_s: float, tick_timeout_s: float) -> bool:
        """Feed messages until the sensors of ``tick`` are accepted (True) or the deadline (False).

        Parameters
        ----------
        tick : int
            Firmware tick about to run.
        t_prev_step : float
            ``perf_counter`` time of the previous step (start of this wait if none).
        sensor_wait_s : float
            Deadline after the plant's marker of ``tick`` arrived.
        tick_timeout_s : float
            Deadline after ``t_prev_step`` when no marker of ``tick`` arrived.

        Returns
        -------
        bool
            Fresh: the sensors of ``tick`` accepted. Also returns False at once after a stop.
        """
        deadline = self._begin_wait(tick, t_prev_step + tick_timeout_s, sensor_wait_s)
        fresh = False
        while True:
            ev = self._held_event(tick)
            if ev is None:
                if self._sensors_ready(tick):
                    fresh = True
                    break
                if self.stopped:
                    break
                rem = deadline - time.perf_counter()
                if rem <= 0:
                    break
                ev = self._next_event(tick, min(rem, 0.1))
            if ev == FRESH:
                fresh = True
                break
            if ev == AHEAD:
                fresh = self._sensors_ready(tick)
                break
            if ev == MARK:
                deadline = min(deadline, self.t_sync + sensor_wait_s)
            elif ev == NEAR:
                deadline = min(deadline, time.perf_counter() + sensor_wait_s)
        self.last_wait_silent = self._silent(tick, fresh)
        return fresh


class EndpointLink:
    """Both ends of a node link in one process, behind the runner's :class:`~hil_bridge.runner.Link`.

    ``run_lockstep(plant, sensors, fw, link)`` then runs through the real wire (a CAN bus, UDP loopback) with
    the nodes' own waits: each receive waits at most ``wait_s``.

    Parameters
    ----------
    plant : PlantEndpoint
    firmware : FirmwareEndpoint
    wait_s : float
        Bound on each wait (sensors: then not fresh; actuators: see ``strict``).
    strict : bool
        Actuators missing after ``wait_s`` raise ``TimeoutError`` (else the plant applies the last ones).
    """

    name = "endpoints"

    def __init__(self, plant, firmware, wait_s: float, strict: bool = False):
        self.plant = plant
        self.firmware = firmware
        self.wait_s = float(wait_s)
        self.strict = strict
        self.sensor_frames = self.actuator_frames = self.sensor_late = self.actuator_late = 0

    def send_sensors(self, tick, sensors):
        self.plant.send_tick(tick, sensors, reset=tick == 0)

    def recv_sensors(self, tick):
        fresh = self.firmware.wait_sensors(tick, time.perf_counter(), self.wait_s, self.wait_s)
        if fresh:
            self.sensor_frames += 1
        else:
            self.sensor_late += 1
        return fresh, self.firmware.sensors

    def send_actuators(self, tick, act):
        self.firmware.send_actuators(tick, act)

    def recv_actuators(self, tick):
        if self.plant.wait_actuators(tick, time.perf_counter() + self.wait_s):
            self.actuator_frames += 1
        elif self.strict:
            raise TimeoutError(f"no complete actuator frames for tick {tick} within {self.wait_s} s")
        else:
            self.actuator_late += 1
        return self.plant.actuators

    def stats(self) -> dict:
        """Sensor/actuator ticks received in time and late."""
        return {"sensor_frames": self.sensor_frames, "actuator_frames": self.actuator_frames,
                "sensor_late": self.sensor_late, "actuator_late": self.actuator_late}
