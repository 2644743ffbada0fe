"""The vehicle's MAVLink endpoint against a hostile ground station (issue #12): it never raises, never trusts a
field, answers every refusal, and bounds its work per poll.

A real UDP endpoint on 127.0.0.1 and a pymavlink client (:class:`test_mavlink_helpers.Bench`, the test owns the
endpoint clock ``b.now``). Loopback delivers a datagram inside ``sendto``, so one ``poll`` right after a send
sees it, and the replies are waiting at the client when ``poll`` returns. Each test here failed on main
(before the fix): the poll raised (NaN/Inf command params, MISSION_ITEM with NaN), a 2-byte datagram swallowed
the next requests, wrong values were accepted, or a PARAM_REQUEST_LIST flood multiplied replies.
"""
import math
import struct
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py import vehicle
from firmware_py.design import rebuild
from firmware_py.params import PARAMS, ParamTable
from firmware_py.vehicle.mission import DEFAULT_LIMITS, MissionError, MissionLimits, MissionStore
from hil_bridge.mavlink import items as mi
from firmware_py.vehicle import TELEMETRY_INDEX as TI
from hil_bridge.mavlink.endpoint import (HEARTBEAT_INTERVAL_MAX_US, NAMED_VALUES, PARAM_LIST_MIN_INTERVAL_S,
                                         PARAM_STREAM_PER_POLL, POLL_MAX_MSGS, REBUILD_MIN_INTERVAL_S)
from hil_bridge.mavlink.geo import DEFAULT_HOME, FT

from test_mavlink_helpers import Bench, free_udp_port

NAN, INF = float("nan"), float("inf")
DENIED, UNSUPPORTED, ACCEPTED = 2, 3, 0
#: commands the endpoint handles, and some it does not
HANDLED = (400, 176, 300, 185, 246, 224, 511, 510, 512, 520, 410, 245)
UNHANDLED = (0, 16, 22, 179, 183, 241, 42424, 65535)


@pytest.fixture
def bench(tmp_path):
    b = Bench(param_file=str(tmp_path / "params.json"))
    b.step(1)                                       # BOOT -> STANDBY
    yield b
    b.close()


def exchange(b, send=None, want=None, polls=6):
    """``send()``, then poll the endpoint until ``want(msgs)`` (or ``polls`` polls); returns what the client got."""
    if send is not None:
        send()
    got = []
    for _ in range(polls):
        b.ep.poll(b.now)
        while True:
            m = b.gcs.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                got.append(m)
        if want is not None and want(got):
            break
        time.sleep(0.002)
    return got


def acks(msgs, cmd=None):
    return [m for m in msgs if m.get_type() == "COMMAND_ACK" and (cmd is None or m.command == cmd)]


def texts(msgs):
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def send_cmd(b, cmd, p, as_int=False):
    p = list(p) + [0.0] * (7 - len(p))
    if as_int:
        # COMMAND_INT: params 1-4 and z are float32, x/y (params 5/6) int32
        x, y = (int(v) if math.isfinite(v) and abs(v) < 2 ** 31 else 0 for v in p[4:6])
        return lambda: b.gcs.mav.command_int_send(1, 1, 0, cmd, 0, 0, *p[:4], x, y, p[6])
    return lambda: b.gcs.mav.command_long_send(1, 1, cmd, 0, *p)


def command(b, cmd, *p, as_int=False):
    """Send one command; returns (its COMMAND_ACK or None, every message the client got)."""
    got = exchange(b, send_cmd(b, cmd, p, as_int), want=lambda ms: acks(ms, cmd))
    a = acks(got, cmd)
    return (a[-1] if a else None), got


def to_mission(b):
    assert vehicle.command(b.fw, "arm")[0] and vehicle.command(b.fw, "mode", "MISSION")[0]
    b.step(2)
    assert b.fw.mode == vehicle.Mode.MISSION


# ---------------------------------------------------------------------------------------------- one packet kills
@pytest.mark.parametrize("as_int", [False, True], ids=["COMMAND_LONG", "COMMAND_INT"])
@pytest.mark.parametrize("bad", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("cmd", [176, 224, 245, 246, 510, 511, 512, 400, 185])
def test_non_finite_command_param_is_refused_not_fatal(bench, cmd, bad, as_int):
    b = bench
    mode, armed, values = b.fw.mode, b.fw.armed, b.params.values.copy()
    ack, got = command(b, cmd, bad, 1.0, as_int=as_int)       # on main: int(nan) raised out of poll
    assert ack is not None and ack.result == DENIED, (cmd, ack)
    assert texts(got), "a refusal names its reason"
    assert (b.fw.mode, b.fw.armed) == (mode, armed) and (b.params.values == values).all()
    assert b.ep.counts["internal_errors"] == 0


@pytest.mark.parametrize("typ", ["MISSION_ITEM_INT", "MISSION_ITEM"])
def test_mission_item_with_nan_outside_an_upload_is_refused(bench, typ):
    b = bench
    before = b.mission.items
    if typ == "MISSION_ITEM_INT":
        send = lambda: b.gcs.mav.mission_item_int_send(1, 1, 0, 6, 16, 0, 1, NAN, NAN, NAN, NAN, 0, 0, NAN, 0)
    else:
        send = lambda: b.gcs.mav.mission_item_send(1, 1, 0, 6, 16, 0, 1, NAN, NAN, NAN, NAN, NAN, NAN, NAN, 0)
    got = exchange(b, send, want=lambda ms: any(m.get_type() == "MISSION_ACK" for m in ms))
    assert [m.type for m in got if m.get_type() == "MISSION_ACK"] == [mi.ERROR]
    assert b.mission.items == before and b.ep.counts["internal_errors"] == 0
    # inside an upload, a NaN coordinate of a MISSION_ITEM (float degrees) is its coordinate's error
    b.gcs.mav.mission_count_send(1, 1, 2, 0)
    got = exchange(b, want=lambda ms: any(m.get_type() == "MISSION_REQUEST_INT" for m in ms))
    assert any(m.get_type() == "MISSION_REQUEST_INT" and m.seq == 0 for m in got)
    got = exchange(b, lambda: b.gcs.mav.mission_item_send(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, NAN, 0.0, -3.0, 0),
                   want=lambda ms: any(m.get_type() == "MISSION_ACK" for m in ms))
    assert [m.type for m in got if m.get_type() == "MISSION_ACK"] == [mi.INVALID_PARAM5_X]


def test_a_killer_packet_does_not_stop_the_hosted_endpoint():
    """The endpoint hosted in a running vehicle loop (SimVehicle, as the firmware node hosts it): after every
    packet that killed 3 of 3 firmware processes, the loop still runs and still heartbeats."""
    from pymavlink import mavutil

    from hil_bridge.mavlink.sim_vehicle import SimVehicle

    port = free_udp_port()
    sim = SimVehicle(f"udpout:127.0.0.1:{port}", mission="waypoints", duration=600.0, time_scale=10.0)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    th = threading.Thread(target=sim.run, daemon=True)
    th.start()
    try:
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
        for cmd in (176, 224, 245, 246, 510, 511, 512):
            gcs.mav.command_long_send(1, 1, cmd, 0, NAN, NAN, 0, 0, 0, 0, 0)
        gcs.mav.command_int_send(1, 1, 0, 176, 0, 0, INF, 0, 0, 0, 0, 0, 0)
        gcs.mav.mission_item_send(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, NAN, NAN, NAN, 0)
        n_acks, t_end = 0, time.monotonic() + 10.0
        while n_acks < 8 and time.monotonic() < t_end:
            m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            n_acks += m is not None
        assert n_acks == 8
        time.sleep(0.5)
        assert th.is_alive()
        gcs.recv_match(type="HEARTBEAT", blocking=False)
        hb = [gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3) for _ in range(2)]
        assert all(h is not None for h in hb) and th.is_alive()
        assert sim.endpoint.counts["internal_errors"] == 0
    finally:
        sim.stop.set()
        th.join(10.0)
        sim.close()
        gcs.close()
    assert not th.is_alive()


def test_last_resort_guard_counts_and_answers(bench, monkeypatch):
    """Should a handler still raise, poll does not: the error is counted, a STATUSTEXT and (for a command)
    COMMAND_ACK FAILED answer it, and the next message is handled normally."""
    b = bench

    def boom(*a):
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(b.ep, "_run_command", boom)
    ack, got = command(b, 520)
    assert ack is not None and ack.result == 4 and any("internal error" in t for t in texts(got))
    assert b.ep.counts["internal_errors"] == 1
    monkeypatch.undo()
    assert command(b, 520)[0].result == ACCEPTED


# -------------------------------------------------------------------------------------- one parser per datagram
def test_a_truncated_datagram_does_not_eat_the_next_ones(bench):
    b = bench
    b.gcs.write(b"\xfd\xff")                      # MAVLink 2 start + "255 bytes follow", then nothing
    answered = 0
    for k in range(10):
        idx = k % len(PARAMS)
        got = exchange(b, lambda: b.gcs.mav.param_request_read_send(1, 1, b"", idx),
                       want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms), polls=3)
        answered += any(m.get_type() == "PARAM_VALUE" and m.param_index == idx for m in got)
    assert answered == 10                         # main: 1 of 10 (the parser waited for 267 bytes)
    b.gcs.write(b"\xfd\xff")
    for _ in range(3):
        ack, _ = command(b, 185, 1.0)
        assert ack is not None and ack.result == ACCEPTED
    b.step(1)
    assert b.fw.mode == vehicle.Mode.FAILSAFE
    assert b.ep.counts["bad_packets"] >= 2


def test_garbage_and_packets_in_one_datagram(bench):
    b = bench
    # two good packets in one datagram are both handled; a good packet after garbage in one datagram too
    m1 = b.gcs.mav.param_request_read_encode(1, 1, b"PF_KY", -1).pack(b.gcs.mav)
    m2 = b.gcs.mav.param_request_read_encode(1, 1, b"PF_KZ", -1).pack(b.gcs.mav)
    got = exchange(b, lambda: b.gcs.write(m1 + m2), want=lambda ms: len(ms) >= 2)
    assert sorted(m.param_id for m in got if m.get_type() == "PARAM_VALUE") == ["PF_KY", "PF_KZ"]
    got = exchange(b, lambda: b.gcs.write(b"\x00\x01garbage" + m1),
                   want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms))
    assert [m.param_id for m in got if m.get_type() == "PARAM_VALUE"] == ["PF_KY"]


# -------------------------------------------------------------------------------------------- accepted but wrong
def test_param_set_needs_real32(bench):
    b = bench
    raw_int_one = struct.unpack("<f", struct.pack("<i", 1))[0]        # INT32 1 in the float field: 1.4e-45
    got = exchange(b, lambda: b.gcs.mav.param_set_send(1, 1, b"PF_KY", raw_int_one, 6),
                   want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms))
    pv = [m for m in got if m.get_type() == "PARAM_VALUE"]
    assert len(pv) == 1 and pv[0].param_value == pytest.approx(0.1) and pv[0].param_type == 9
    assert b.params.get("PF_KY") == 0.1                               # main: 1.4e-45
    assert any("param_type" in t for t in texts(got))
    for bad in (NAN, INF, -1.0, 1e30):                                # not finite / outside [0, 2]
        got = exchange(b, lambda: b.gcs.mav.param_set_send(1, 1, b"PF_KY", bad, 9),
                       want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms))
        assert [m.param_value for m in got if m.get_type() == "PARAM_VALUE"] == [pytest.approx(0.1)]
        assert b.params.get("PF_KY") == 0.1 and texts(got)


@pytest.mark.parametrize("p1", [NAN, INF, -1.0, 0.5, 2.0, 1e9])
def test_arm_disarm_param1_exactly_0_or_1(bench, p1):
    b = bench
    ack, got = command(b, 400, p1)                                        # STANDBY: main armed on 0.5, 2, 1e9
    assert ack.result == DENIED and texts(got) and not b.fw.armed
    to_mission(b)
    ack, got = command(b, 400, p1)
    assert ack.result == DENIED and texts(got)
    assert b.fw.mode == vehicle.Mode.MISSION and b.fw.armed               # main: NaN / -1 disarmed


def test_dangerous_commands_refused_in_mission_unless_forced(bench):
    b = bench
    assert b.params.set("PF_KY", 0.2)[0]
    assert command(b, 245, 1)[0].result == ACCEPTED                       # save (harmless) is allowed
    to_mission(b)
    for cmd, p in ((400, (0,)), (246, (1,)), (245, (2,)), (245, (0,))):
        ack, got = command(b, cmd, *p)
        assert ack.result == DENIED and texts(got), (cmd, p)
        assert b.fw.mode == vehicle.Mode.MISSION and b.fw.armed and b.params.get("PF_KY") == 0.2
    # forced as MAVLink defines it: reboot param6 = 20190226, disarm param2 = 21196
    assert command(b, 246, 1, 0, 0, 0, 0, 20190226)[0].result == ACCEPTED
    assert b.fw.mode == vehicle.Mode.BOOT and not b.fw.armed
    b.step(1)
    to_mission(b)
    assert command(b, 400, 0, 21196)[0].result == ACCEPTED
    assert b.fw.mode == vehicle.Mode.STANDBY and not b.fw.armed
    assert command(b, 246, 1.5)[0].result == DENIED                       # not a whole action


def _heartbeats_over(b, seconds):
    n0 = b.ep.counts["tx"]
    hb = 0
    for _ in range(int(round(seconds / 0.1))):
        b.now += 0.1
        b.ep.publish(b.now)
        while True:
            m = b.gcs.recv_match(blocking=False)
            if m is None:
                break
            hb += m.get_type() == "HEARTBEAT"
    return hb, b.ep.counts["tx"] - n0


@pytest.mark.parametrize("interval_us", [NAN, INF, -1.0, -2.0, 0.5, 2e6, 1e12, 999.0, 1500.5])
def test_heartbeat_interval_cannot_stop_or_slow_the_heartbeat(bench, interval_us):
    b = bench
    ack, got = command(b, 511, 0, interval_us)
    assert ack.result == DENIED and texts(got)
    assert 0 < b.ep.interval["HEARTBEAT"] <= HEARTBEAT_INTERVAL_MAX_US * 1e-6
    hb, _ = _heartbeats_over(b, 3.5)
    assert hb >= 3                                    # main: NaN stopped it (0 heartbeats)


def test_message_intervals_validated(bench):
    b = bench
    assert command(b, 511, 0, 500_000)[0].result == ACCEPTED              # HEARTBEAT faster: fine
    assert b.ep.interval["HEARTBEAT"] == 0.5
    assert command(b, 511, 0, 0)[0].result == ACCEPTED and b.ep.interval["HEARTBEAT"] == 1.0
    for p1, p2 in ((30, NAN), (30, 0.25), (30, 1e10), (30, -5), (NAN, 1000), (-1, 1000), (2 ** 25, 1000),
                   (30.5, 1000)):
        assert command(b, 511, p1, p2)[0].result == DENIED, (p1, p2)
    assert b.ep.interval["ATTITUDE"] == 0.1
    assert command(b, 511, 30, -1)[0].result == ACCEPTED and b.ep.interval["ATTITUDE"] == -1.0


# ------------------------------------------------------------------------------------------------- missions
def _wp_items(wps):
    return list(mi.store_to_items(MissionStore(vehicle.mission.KIND_WAYPOINTS, tuple(wps)), DEFAULT_HOME))


def _upload(b, items):
    """Upload protocol over the wire; returns (MISSION_ACK type or None, the STATUSTEXTs)."""
    b.gcs.mav.mission_count_send(1, 1, len(items), 0)
    sts = []
    for _ in range(200):
        got = exchange(b, polls=1)
        sts += texts(got)
        for m in got:
            if m.get_type() == "MISSION_ACK":
                return m.type, sts
            if m.get_type() == "MISSION_REQUEST_INT":
                it = items[m.seq]
                b.gcs.mav.mission_item_int_send(1, 1, *it[:12], it.mission_type)
    return None, sts


@pytest.mark.parametrize("wps, result, why", [
    # 100 000 ft/s: 20 000 ft in 0.2 s
    ([(0, 0, 0, 10), (0.2, 20000, 0, 10), (100, 20000, 100, 10)], mi.INVALID, "ft/s"),
    # 1e-40 s between two waypoints (a float32 denormal)
    ([(0, 0, 0, 10), (1e-40, 0, 0, 10), (100, 100, 0, 10)], mi.INVALID_PARAM1, "minimum interval"),
    # 6 000 m deep: inside the old 20 000 ft window, outside SNS_DEPTH_MAX = 1 000 ft
    ([(0, 0, 0, 10), (1e5, 100, 0, 6000 / FT)], mi.INVALID_PARAM7, "depth"),
])
def test_implausible_mission_upload_refused_naming_the_item(bench, wps, result, why):
    b = bench
    before = b.mission.items
    typ, sts = _upload(b, _wp_items([vehicle.Waypoint(*w) for w in wps]))
    assert typ == result, sts                               # main: ACCEPTED
    assert b.mission.items == before
    text = "".join(sts)                                     # long STATUSTEXTs come in 50-character chunks
    assert why in text and "item 1" in text, sts


def test_thesis_missions_pass_and_limits_follow_the_parameters():
    sched = MissionStore.schedule(vehicle.thesis_schedule())
    wps = MissionStore.waypoints(vehicle.thesis_waypoints())
    assert sched.check(DEFAULT_LIMITS) == (True, "") and wps.check(DEFAULT_LIMITS) == (True, "")
    params = ParamTable()
    assert MissionLimits.from_params(params, 0.1) == DEFAULT_LIMITS
    assert DEFAULT_LIMITS.depth_max_ft == params.get("SNS_DEPTH_MAX") == 1000.0
    # the thesis waypoints reach 25 ft and 3 ft/s; tighter live limits refuse them, naming the waypoint
    assert params.set("SNS_DEPTH_MAX", 22.0)[0]
    ok, why = wps.check(MissionLimits.from_params(params, 0.1))
    assert not ok and "waypoint 1" in why and "depth" in why
    params = ParamTable()
    assert params.set("PF_U_MAX", 2.5)[0]
    ok, why = wps.check(MissionLimits.from_params(params, 0.1))
    assert not ok and "waypoint 4" in why and "PF_U_MAX" in why
    # the schedule's own depth: start 20 ft, 0.5 ft/s from 75 to 95 s -> 30 ft at row 3, deeper than 25
    params = ParamTable()
    assert params.set("SNS_DEPTH_MAX", 25.0)[0]
    ok, why = sched.check(MissionLimits.from_params(params, 0.1))
    assert not ok and "schedule row 3" in why and "30 ft" in why
    with pytest.raises(MissionError, match="schedule row 1: .*minimum interval"):
        MissionStore.schedule([(0, 0, 0, 2), (0.05, 0, 0, 2)])
    with pytest.raises(MissionError, match="course rate"):
        MissionStore.schedule([(0, 5.0, 0, 2)])
    with pytest.raises(MissionError, match="speed_fps"):
        MissionStore.schedule([(0, 0, 0, 7.0)])


def test_apply_mission_checks_the_live_limits(bench):
    """Every path into the firmware's table is checked: apply_mission with the vehicle's live parameters."""
    b = bench
    assert b.params.set("SNS_DEPTH_MAX", 22.0)[0]
    ok, why = vehicle.apply_mission(b.fw, MissionStore.waypoints(vehicle.thesis_waypoints()))
    assert not ok and "depth" in why
    assert b.params.set("SNS_DEPTH_MAX", 1000.0)[0]
    assert vehicle.apply_mission(b.fw, MissionStore.waypoints(vehicle.thesis_waypoints())) == (True, "")


# ---------------------------------------------------------------------------------------------------- budgets
def test_param_request_list_flood_is_coalesced_and_bounded(bench):
    b = bench
    n_params = len(PARAMS)
    per_poll_tx, per_poll_rx, received = [], [], 0
    sent = 0
    while sent < 10_000:
        for _ in range(250):
            b.gcs.mav.param_request_list_send(1, 1)
        sent += 250
        b.now += 0.1                               # one poll per 0.1 s tick
        tx0 = b.ep.counts["tx"]
        per_poll_rx.append(b.ep.poll(b.now))
        per_poll_tx.append(b.ep.counts["tx"] - tx0)
        while b.gcs.recv_match(type="PARAM_VALUE", blocking=False) is not None:
            received += 1
    flood_s = b.now
    for _ in range(50):                            # 5 s of quiet: whatever was asked for is sent
        b.now += 0.1
        tx0 = b.ep.counts["tx"]
        per_poll_rx.append(b.ep.poll(b.now))
        per_poll_tx.append(b.ep.counts["tx"] - tx0)
        while b.gcs.recv_match(type="PARAM_VALUE", blocking=False) is not None:
            received += 1
    print(f"flood: {sent} requests over {flood_s:.1f} s, {received} PARAM_VALUE received, "
          f"max {max(per_poll_tx)} sent and {max(per_poll_rx)} handled per poll")
    assert max(per_poll_tx) <= PARAM_STREAM_PER_POLL and max(per_poll_rx) <= POLL_MAX_MSGS
    # one pass per PARAM_LIST_MIN_INTERVAL_S at most, plus the coalesced one after the flood
    assert received % n_params == 0 and 1 <= received // n_params <= flood_s / PARAM_LIST_MIN_INTERVAL_S + 2
    assert b.ep.counts["param_lists"] == received // n_params       # every pass complete
    assert b.ep.counts["internal_errors"] == 0


def test_param_list_arrives_complete_and_in_order(bench):
    b = bench
    got = exchange(b, lambda: b.gcs.mav.param_request_list_send(1, 1),
                   want=lambda ms: sum(m.get_type() == "PARAM_VALUE" for m in ms) >= len(PARAMS), polls=20)
    pv = [m for m in got if m.get_type() == "PARAM_VALUE"]
    assert [m.param_index for m in pv] == list(range(len(PARAMS)))


def test_command_flood_bounded_per_poll(bench):
    b = bench
    for _ in range(200):
        b.gcs.mav.command_long_send(1, 1, 511, 0, NAN, NAN, 0, 0, 0, 0, 0)
    n = b.ep.poll(b.now)
    assert n == POLL_MAX_MSGS
    total = n
    while n:
        n = b.ep.poll(b.now)
        assert n <= POLL_MAX_MSGS
        total += n
    assert b.ep.counts["commands_denied"] == total and b.ep.counts["internal_errors"] == 0


def test_request_message_flood_coalesced_per_poll(bench):
    """200 REQUEST_MESSAGE(NAMED_VALUE_FLOAT): every request ACKed, the 17-message table sent once per poll."""
    b = bench
    for _ in range(200):
        b.gcs.mav.command_long_send(1, 1, 512, 0, 251, 0, 0, 0, 0, 0, 0)
    per_poll_tx, handled = [], 0
    for _ in range(20):
        tx0 = b.ep.counts["tx"]
        handled += b.ep.poll(b.now)
        per_poll_tx.append(b.ep.counts["tx"] - tx0)
    assert handled >= POLL_MAX_MSGS and b.ep.counts["commands"] == handled
    assert max(per_poll_tx) <= POLL_MAX_MSGS + len(NAMED_VALUES)     # main: 18 per request (9 000 for 500)
    assert b.ep.counts["internal_errors"] == 0


def test_rebuild_parameters_rate_limited(bench, monkeypatch):
    """A flood of rebuild-parameter sets: every set accepted and echoed, at most one channel rebuild per
    REBUILD_MIN_INTERVAL_S (main rebuilt on every set: ~20-45 ms each), the last value wins."""
    b = bench
    rebuilds = []
    apply_params = rebuild.apply_params

    def counted(*a, **kw):                            # counts the rebuilds independently of the endpoint
        ok, why = apply_params(*a, **kw)
        rebuilds.append(why.startswith("rebuilt"))
        return ok, why

    monkeypatch.setattr(rebuild, "apply_params", counted)
    for k in range(50):
        lam = 2.0 + k
        got = exchange(b, lambda: b.gcs.mav.param_set_send(1, 1, b"CRS_LAMBDA", lam, 9),
                       want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms))
        assert [m.param_value for m in got if m.get_type() == "PARAM_VALUE"] == [lam]
        b.now += 0.1                                  # one set per 0.1 s tick for 5 s
        b.step(1)
    assert b.params.get("CRS_LAMBDA") == 51.0
    assert 1 <= sum(rebuilds) <= 5 / REBUILD_MIN_INTERVAL_S + 1, sum(rebuilds)     # main: 50
    b.now += REBUILD_MIN_INTERVAL_S
    b.step(1)
    assert b.fw.ch_images["course"].spec.lam == 51.0 and b.fw.telemetry[TI["rebuild_pending"]] == 0
    # a bad value is still refused for its own reason, and a design failure still reverts
    got = exchange(b, lambda: b.gcs.mav.param_set_send(1, 1, b"CRS_LAMBDA", -1.0, 9),
                   want=lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms))
    assert b.params.get("CRS_LAMBDA") == 51.0 and any("outside" in t for t in texts(got))
    assert b.ep.counts["internal_errors"] == 0


# ------------------------------------------------------------------------------------------------ hypothesis
_f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
_param = st.one_of(_f32, st.sampled_from([NAN, INF, -INF, -1.0, 0.0, 1.0, 2.0, 0.5, 21196.0, 20190226.0, 1e9,
                                          -1e9, 3.4e38]))
_u8, _u16 = st.integers(0, 255), st.integers(0, 65535)
_i32 = st.integers(-2 ** 31, 2 ** 31 - 1)
_names = st.one_of(st.sampled_from([p.name for p in PARAMS]), st.binary(max_size=16))


@st.composite
def _message(draw):
    kind = draw(st.sampled_from(["COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ",
                                 "PARAM_REQUEST_LIST", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                                 "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_LIST",
                                 "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_ACK", "HEARTBEAT", "RAW"]))
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        cmd = draw(st.one_of(st.sampled_from(HANDLED), st.sampled_from(UNHANDLED)))
        p = [draw(_param) for _ in range(7)]
        if cmd in (511, 510, 512):
            p[0] = draw(st.one_of(_param, st.sampled_from([0.0, 30.0, 148.0, 242.0, 251.0])))
        return kind, cmd, p
    if kind == "PARAM_SET":
        return kind, draw(_names), draw(_param), draw(_u8)
    if kind == "PARAM_REQUEST_READ":
        return kind, draw(_names), draw(st.integers(-32768, 32767))
    if kind == "MISSION_COUNT":
        return kind, draw(st.one_of(st.integers(0, 4), _u16)), draw(_u8)
    if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
        return (kind, draw(st.integers(0, 4)), draw(_u8), draw(st.sampled_from([16, 178, 31010, 22, 0])),
                draw(_u8), draw(_u8), [draw(_param) for _ in range(4)], draw(_i32), draw(_i32), draw(_param),
                draw(st.sampled_from([0, 0, 1, 2, 255])))
    if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_SET_CURRENT"):
        return kind, draw(_u16)
    if kind in ("MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_ACK"):
        return kind, draw(_u8)
    if kind == "RAW":
        return kind, draw(st.binary(min_size=1, max_size=300))
    return kind, draw(_u8)


def _send(b, msg):
    mav, kind = b.gcs.mav, msg[0]
    if kind == "COMMAND_LONG":
        _, cmd, p = msg
        mav.command_long_send(1, 1, cmd, 0, *p)
    elif kind == "COMMAND_INT":
        _, cmd, p = msg
        x = int(p[4]) if math.isfinite(p[4]) and abs(p[4]) < 2 ** 31 else 0
        y = int(p[5]) if math.isfinite(p[5]) and abs(p[5]) < 2 ** 31 else 0
        mav.command_int_send(1, 1, 0, cmd, 0, 0, *p[:4], x, y, p[6])
    elif kind == "PARAM_SET":
        name = msg[1].encode() if isinstance(msg[1], str) else msg[1]
        mav.param_set_send(1, 1, name, msg[2], msg[3])
    elif kind == "PARAM_REQUEST_READ":
        name = msg[1].encode() if isinstance(msg[1], str) else msg[1]
        mav.param_request_read_send(1, 1, name, msg[2])
    elif kind == "PARAM_REQUEST_LIST":
        mav.param_request_list_send(1, 1)
    elif kind == "MISSION_COUNT":
        mav.mission_count_send(1, 1, msg[1], msg[2])
    elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
        _, seq, frame, cmd, cur, auto, p, x, y, z, mt = msg
        if kind == "MISSION_ITEM_INT":
            mav.mission_item_int_send(1, 1, seq, frame, cmd, cur, auto, *p, x, y, z, mt)
        else:
            mav.mission_item_send(1, 1, seq, frame, cmd, cur, auto, *p, x * 1e-7 if x % 3 else NAN, y * 1e-7, z, mt)
    elif kind == "MISSION_REQUEST_INT":
        mav.mission_request_int_send(1, 1, msg[1], 0)
    elif kind == "MISSION_REQUEST":
        mav.mission_request_send(1, 1, msg[1], 0)
    elif kind == "MISSION_SET_CURRENT":
        mav.mission_set_current_send(1, 1, msg[1])
    elif kind == "MISSION_REQUEST_LIST":
        mav.mission_request_list_send(1, 1, msg[1])
    elif kind == "MISSION_CLEAR_ALL":
        mav.mission_clear_all_send(1, 1, msg[1])
    elif kind == "MISSION_ACK":
        mav.mission_ack_send(1, 1, 0, msg[1])
    elif kind == "HEARTBEAT":
        mav.heartbeat_send(6, 8, 0, 0, msg[1])
    else:
        b.gcs.write(msg[1])


@pytest.fixture(scope="module")
def fuzz_bench(tmp_path_factory):
    b = Bench(param_file=str(tmp_path_factory.mktemp("fuzz") / "params.json"))
    b.step(1)
    yield b
    b.close()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(start=st.sampled_from(["STANDBY", "MISSION", "FAILSAFE"]), msgs=st.lists(_message(), min_size=1, max_size=4))
def test_fuzz_every_message_type(fuzz_bench, start, msgs):
    """Whatever arrives: poll never raises (and never needs its guard), every command is ACKed, a refused
    command changes neither mode nor parameters, parameters stay finite and in range, HEARTBEAT stays on."""
    b = fuzz_bench
    # a known starting state each example
    vehicle.command(b.fw, "reset")
    b.params.reset_defaults()
    rebuild.apply_params(b.fw, b.params)
    b.ep._rebuild_ok_s = -math.inf
    b.ep._plist_next, b.ep._plist_again, b.ep._plist_started_s = None, False, -math.inf
    b.ep._up = None
    b.ep.interval = dict(b.ep.default_interval)
    b.step(1)
    if start != "STANDBY":
        assert vehicle.command(b.fw, "arm")[0] and vehicle.command(b.fw, "mode", "MISSION")[0]
    if start == "FAILSAFE":
        assert vehicle.command(b.fw, "failsafe_test")[0]
    b.step(1)
    exchange(b, polls=1)                                       # drain
    for msg in msgs:
        mode, armed, values = b.fw.mode, b.fw.armed, b.params.values.copy()
        up_before = b.ep._up
        is_cmd = msg[0] in ("COMMAND_LONG", "COMMAND_INT")
        got = exchange(b, lambda: _send(b, msg), want=(lambda ms: acks(ms, msg[1])) if is_cmd else None,
                       polls=4 if is_cmd else 2)
        assert b.ep.counts["internal_errors"] == 0, msg
        if is_cmd:
            a = acks(got, msg[1])
            assert len(a) == 1, (msg, got)
            if a[0].result != ACCEPTED:
                assert (b.fw.mode, b.fw.armed) == (mode, armed), msg
                assert (b.params.values == values).all(), msg
        if msg[0] == "PARAM_SET":
            changed = b.params.values != values
            assert changed.sum() <= 1
            if isinstance(msg[1], str):            # a known name: answered with its (current) value
                pv = [m for m in got if m.get_type() == "PARAM_VALUE" and m.param_id == msg[1]]
                # (a parameter list being streamed may carry the same name too: the last one is the answer)
                assert pv and pv[-1].param_value == pytest.approx(b.params.get(msg[1]), rel=1e-6), msg
                assert changed.sum() == 1 or texts(got) or pv[-1].param_value == pytest.approx(
                    values[b.params.index(msg[1])], rel=1e-6), msg       # unchanged: refused (why) or the same value
        if msg[0] in ("MISSION_ITEM_INT", "MISSION_ITEM") and up_before is None:
            assert [m.type for m in got if m.get_type() == "MISSION_ACK"] == [mi.ERROR], msg
        assert all(math.isfinite(v) and p.min <= v <= p.max for p, v in zip(b.params.defs, b.params.values))
        assert 0 < b.ep.interval["HEARTBEAT"] <= 1.0
        assert isinstance(b.fw.mode, vehicle.Mode)
    b.step(1)
    hb, _ = _heartbeats_over(b, 1.2)
    assert hb >= 1
