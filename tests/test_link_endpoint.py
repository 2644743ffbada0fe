"""The node-endpoint base (:mod:`hil_bridge.links.endpoint`) on a scripted link: the deadlines of the firmware's
sensor wait, the plant's bounded late reads, drain; and the node loops ask nothing of the link but its endpoint."""
import inspect
import time

import numpy as np

from hil_bridge.links.endpoint import (AHEAD, FRESH, LATE_FRAMES_MAX, MARK, FirmwareEndpoint, PlantEndpoint)


class _Script:
    """Messages ``(kind, tick)`` handed out one per receive; an empty script waits out the timeout."""

    def __init__(self, msgs=()):
        self.q = list(msgs)
        self.received = 0

    def _recv(self, timeout):
        if self.q:
            self.received += 1
            return self.q.pop(0)
        if timeout > 0:
            time.sleep(timeout)
        return None

    def _log_entry(self, log, entry):
        pass

    def _close_transport(self):
        pass


class _Firmware(_Script, FirmwareEndpoint):
    def __init__(self, msgs=()):
        _Script.__init__(self, msgs)
        FirmwareEndpoint.__init__(self)
        self.sensors = np.zeros(14)
        self.hellos = 0

    def send_status(self, tick, mode, fault_bits, overflow):
        self.hellos += 1

    def _feed(self, msg):
        kind, k = msg
        self.started = True
        if kind == "sync" and k > self.sync_tick:
            self.sync_tick, self.t_sync = k, time.perf_counter()
        return kind, k

    def _next_event(self, tick, timeout):
        msg = self._recv(timeout)
        if msg is None:
            return None
        kind, k = self._feed(msg)
        if k > tick:
            return AHEAD
        if k == tick:
            return MARK if kind == "sync" else FRESH
        return None

    def _silent(self, tick, fresh):
        return not fresh and self.sync_tick < tick


class _Plant(_Script, PlantEndpoint):
    def __init__(self, msgs=()):
        _Script.__init__(self, msgs)
        PlantEndpoint.__init__(self)
        self.done = -1
        self.fed = 0

    def _feed(self, msg, tick=None):
        self.fed += 1
        if tick is not None and msg == ("act", tick):
            self.done = tick

    def _firmware_seen(self):
        return self.fed > 0

    def _actuators_ready(self, tick):
        return self.done == tick


def test_firmware_sensors_of_the_tick_are_fresh_at_once():
    ep = _Firmware([("sync", 3), ("sens", 3)])
    t0 = time.perf_counter()
    assert ep.wait_sensors(3, t0, 0.5, 2.0)
    assert time.perf_counter() - t0 < 0.3 and not ep.last_wait_silent


def test_firmware_wait_ends_at_tick_timeout_when_the_plant_is_silent():
    ep = _Firmware()
    t0 = time.perf_counter()
    assert not ep.wait_sensors(0, t0, 0.05, 0.2)
    assert 0.19 <= time.perf_counter() - t0 < 0.5 and ep.last_wait_silent


def test_firmware_marker_shortens_the_wait_to_sensor_wait():
    ep = _Firmware([("sync", 1)])
    t0 = time.perf_counter()
    assert not ep.wait_sensors(1, t0, 0.05, 2.0)
    assert time.perf_counter() - t0 < 0.5 and not ep.last_wait_silent


def test_firmware_a_later_tick_ends_the_wait_at_once():
    ep = _Firmware([("sync", 5)])
    t0 = time.perf_counter()
    assert not ep.wait_sensors(2, t0, 1.0, 2.0)
    assert time.perf_counter() - t0 < 0.3 and not ep.last_wait_silent


def test_firmware_announces_itself_until_the_plant_starts():
    ep = _Firmware()
    assert not ep.wait_start(0.12, hello_period_s=0.05) and ep.hellos >= 2
    ep = _Firmware([("sync", 0)])
    assert ep.wait_start(1.0) and ep.hellos == 1


def test_plant_reads_a_bounded_number_of_frames_past_its_deadline():
    ep = _Plant([("junk", 0)] * (LATE_FRAMES_MAX + 50))
    assert not ep.wait_actuators(0, time.perf_counter() - 1.0)
    assert ep.received == LATE_FRAMES_MAX
    ep = _Plant([("junk", 0), ("act", 4)])
    assert ep.wait_actuators(4, time.perf_counter() + 1.0) and ep.t_actuators_done > 0


def test_plant_waits_for_the_firmware_and_drains():
    ep = _Plant()
    assert not ep.wait_firmware(0.05)
    ep = _Plant([("status", 0)] + [("x", 1)] * 10)
    assert ep.wait_firmware(1.0)
    assert ep.drain() == 10 and ep.drain(timeout=0.01) == 0


def test_node_loops_have_no_per_link_branch():
    """The node loops talk to their endpoint only; which link it is, is decided once when it is opened."""
    from hil_bridge.nodes.firmware_node import run_firmware_node
    from hil_bridge.nodes.plant_node import run_plant_node

    for fn in (run_firmware_node, run_plant_node):
        src = inspect.getsource(fn)
        assert "cfg.link ==" not in src and "cfg.link !=" not in src and '"can"' not in src, fn.__name__


def test_telemetry_cadence_is_the_dbc_cycle_time_on_both_links():
    import can

    from hil_bridge.links.can_link import FirmwareCanEndpoint, cycle_ticks
    from hil_bridge.links.mavlink_link import FirmwareMavlinkEndpoint, free_udp_port

    for ts in (0.1, 0.02, 0.013, 0.0025):
        want = (cycle_ticks("status", ts), cycle_ticks("theta", ts))
        ends = [FirmwareCanEndpoint(can.Bus(interface="virtual", channel=f"cad-{time.monotonic_ns()}"), frames="fd",
                                    ts_s=ts), FirmwareMavlinkEndpoint(free_udp_port(), ts)]
        try:
            for ep in ends:
                assert (ep.status_every, ep.theta_every) == want, (type(ep).__name__, ts)
                due = [ep.telemetry_due(k) for k in range(2 * want[1] + 1)]
                assert due == [(k % want[0] == 0 or k % want[1] == 0, k % want[1] == 0) for k in range(len(due))]
        finally:
            for ep in ends:
                ep.close()
