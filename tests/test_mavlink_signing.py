"""MAVLink 2 signing against an attacker: lock-out by a forged timestamp, replay after a restart, future skew.

The vehicle endpoint and a keyed pymavlink ground station talk over UDP loopback (test-owned clock, see
``test_mavlink_helpers.Bench``); the attacker is a second socket that writes raw frames. The restart tests
go through the hosts' own path (``gcs_options`` with a key file, ``GcsHost``), so the timestamps file is the
one a firmware node uses. :class:`~hil_bridge.mavlink.signing.Signing` is also checked alone against a
model of the MAVLink timestamp rules (hypothesis).
"""
import json
import os
import socket
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from firmware_py import vehicle
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.params import ParamTable
from hil_bridge.mavlink import signing as sg
from hil_bridge.mavlink.endpoint import VehicleEndpoint
from hil_bridge.nodes.gcs_host import GcsHost, gcs_options

from test_mavlink_helpers import Bench, free_udp_port

KEY = bytes(range(32))
TS_MAX = (1 << 48) - 1
UNITS = 100_000                      # signing timestamp units per second


def _forged(src=(255, 190), link_id=0, timestamp=TS_MAX, key=None, msg=None):
    """A signed PARAM_SET frame from ``src``: with ``key`` None the signature is garbage (no key)."""
    mav = mavutil.mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    mav.signing.secret_key = key if key is not None else os.urandom(32)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    msg = msg or mav.param_set_encode(1, 1, b"PF_KY", 0.3, 9)
    return bytes(msg.pack(mav))


def _addr(conn):
    return ("127.0.0.1", conn.port.getsockname()[1])


def _param_echo(b, name, timeout=1.5):
    return b.one("PARAM_VALUE", timeout, cond=lambda m: m.param_id == name)


def test_bad_signature_with_max_timestamp_does_not_lock_out_the_ground_station():
    b = Bench(signing_key=KEY, gcs_key=KEY)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.15, 9)
        assert _param_echo(b, "PF_KY") is not None and b.params.get("PF_KY") == 0.15
        # the attacker has no key: it spoofs the GCS's stream (link id, sysid, compid) with timestamp 2**48-1
        frame = _forged(link_id=b.gcs.mav.signing.link_id)
        attacker.sendto(frame, _addr(b.ep.conn))
        b.pump("PARAM_VALUE", timeout=0.5)
        assert b.params.get("PF_KY") == 0.15          # the forged set was not applied
        # the legitimate ground station still gets answers
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.2, 9)
        m = _param_echo(b, "PF_KY")
        assert m is not None and m.param_value == pytest.approx(0.2) and b.params.get("PF_KY") == 0.2
        ack = b.command(512, 148)
        assert ack is not None and ack.result == 0
        st_ = b.ep.stats()
        assert st_["signing_bad_signature"] == 1 and st_["signing_rejects"] == 1
        b.pump("SYS_STATUS", timeout=0.2)
        b.ep._next["SYS_STATUS"] = None
        b.ep.publish(b.now)
        assert b.one("SYS_STATUS").errors_comm == 1    # one bad frame, counted once
    finally:
        attacker.close()
        b.close()


def test_ground_station_is_not_locked_out_by_a_forged_vehicle_frame():
    from hil_bridge.gcs.monitor import GroundStation

    port = free_udp_port()
    gs = GroundStation(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    ep = None
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        params = ParamTable()
        mission = vehicle.MissionStore.waypoints(vehicle.thesis_waypoints())
        fw = vehicle.init(build_vehicle_image(params, mission, 0.1, target="f64", models=THESIS_MODELS), params)
        ep = VehicleEndpoint(f"udpout:127.0.0.1:{port}", params, fw, mission, signing_key=KEY)
        ep.publish(0.0)
        assert gs.wait_vehicle(5.0)
        # forged SYS_STATUS "from the vehicle" (its link id, sysid 1, compid 1) with timestamp 2**48-1
        mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        forged = mav.sys_status_encode(0, 0, 0, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)
        frame = _forged(src=(1, 1), link_id=ep.mav.signing.link_id, msg=forged)
        attacker.sendto(frame, ("127.0.0.1", port))
        gs.update(0.3)
        # the vehicle's next (signed) SYS_STATUS still arrives
        ep._next["SYS_STATUS"] = None
        ep.publish(10.0)
        m = gs.wait("SYS_STATUS", 3.0)
        assert m is not None and m.get_signed() and m.onboard_control_sensors_present != 0
        assert gs.signing.counts["bad_signature"] == 1
    finally:
        attacker.close()
        if ep is not None:
            ep.close()
        gs.close()


def _host(port, keyfile):
    """The firmware node's endpoint for a key file (gcs_options + GcsHost), fresh parameters."""
    opts = gcs_options(f"udpout:127.0.0.1:{port}", str(keyfile))
    params = ParamTable()
    mission = vehicle.MissionStore.waypoints(vehicle.thesis_waypoints())
    fw = vehicle.init(build_vehicle_image(params, mission, 0.1, target="f64", models=THESIS_MODELS), params)
    return GcsHost(opts, params, fw, mission), params


def _serve(host, gcs, until, timeout=2.0):
    """Poll the host and read the GCS until ``until(msg)``; returns that message or None."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        host.ep.poll(time.monotonic())
        m = gcs.recv_match(blocking=True, timeout=0.02)
        if m is not None and until(m):
            return m
    return None


def test_captured_frame_does_not_replay_after_a_vehicle_restart(tmp_path):
    keyfile = tmp_path / "vehicle.key"
    keyfile.write_bytes(KEY)
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    gcs.setup_signing(KEY, sign_outgoing=True)
    host, params = _host(port, keyfile)
    try:
        host.ep.publish(0.0)
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        captured = bytes(gcs.mav.param_set_encode(1, 1, b"PF_KY", 0.2, 9).pack(gcs.mav))
        gcs.write(captured)
        assert _serve(host, gcs, lambda m: m.get_type() == "PARAM_VALUE") is not None
        assert params.get("PF_KY") == 0.2
        host.close()
        # restart with the same key file: the captured frame is refused, the live GCS is not
        host, params = _host(port, keyfile)
        host.ep.publish(0.0)
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        gcs.write(captured)
        assert _serve(host, gcs, lambda m: m.get_type() == "PARAM_VALUE", timeout=0.8) is None
        assert params.get("PF_KY") == 0.1
        gcs.mav.param_set_send(1, 1, b"PF_KY", 0.3, 9)
        m = _serve(host, gcs, lambda m: m.get_type() == "PARAM_VALUE")
        assert m is not None and params.get("PF_KY") == pytest.approx(0.3)
        assert host.stats()["signing_replayed"] == 1
        saved = json.loads((tmp_path / "vehicle.key.timestamps").read_text())
        assert any(row[1:3] == [255, 190] for row in saved["streams"])
    finally:
        host.close()
        gcs.close()


def test_outgoing_timestamps_grow_across_a_restart_even_when_the_wall_clock_steps_back(tmp_path, monkeypatch):
    keyfile = tmp_path / "vehicle.key"
    keyfile.write_bytes(KEY)
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    gcs.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=lambda mav, i: True)
    host, _ = _host(port, keyfile)
    try:
        host.ep.publish(0.0)
        m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        before = sg.frame_timestamp(m.get_msgbuf())[1]
        host.close()
        real = time.time
        monkeypatch.setattr(time, "time", lambda: real() - 3600.0)      # the vehicle's clock steps back 1 h
        host, _ = _host(port, keyfile)
        host.ep.publish(0.0)
        m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        after = sg.frame_timestamp(m.get_msgbuf())[1]
        assert after > before
    finally:
        host.close()
        gcs.close()


def test_future_timestamp_is_refused_and_does_not_move_the_stream():
    b = Bench(signing_key=KEY, gcs_key=KEY)
    try:
        now_ts = sg.wall_timestamp()
        b.gcs.mav.signing.timestamp = now_ts + 120 * UNITS          # a valid key, a clock 2 min fast
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.2, 9)
        b.pump("PARAM_VALUE", timeout=0.5)
        assert b.params.get("PF_KY") == 0.1
        b.gcs.mav.signing.timestamp = now_ts + 5 * UNITS            # back within the bound: accepted
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.3, 9)
        assert _param_echo(b, "PF_KY") is not None and b.params.get("PF_KY") == 0.3
        assert b.ep.stats()["signing_future_timestamp"] == 1
    finally:
        b.close()


def test_corrupt_timestamps_file_is_a_one_line_error(tmp_path):
    keyfile = tmp_path / "k.key"
    keyfile.write_bytes(KEY)
    (tmp_path / "k.key.timestamps").write_text('{"timestamp": "soon"}')
    with pytest.raises(ValueError, match="not a timestamps file"):
        _host(free_udp_port(), keyfile)
    (tmp_path / "k.key.timestamps").write_text("{")
    with pytest.raises(ValueError, match="unreadable"):
        _host(free_udp_port(), keyfile)


# --------------------------------------------------------------------------- Signing alone, by model
class _Clock:
    def __init__(self, t):
        self.t = t

    def __call__(self):
        return self.t


def _frame(ts, link=7, src=(255, 190), key=KEY):
    return _forged(src=src, link_id=link, timestamp=ts, key=key)


def test_signature_matches_pymavlink_and_lease_survives_a_crash(tmp_path):
    wall = _Clock(1.7e9)
    mono = _Clock(0.0)
    path = tmp_path / "s.timestamps"
    s = sg.Signing(KEY, path, wall_clock=wall, monotonic=mono)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    s.install(mav)
    t0 = sg.wall_timestamp(wall.t)
    f = _frame(t0 + 10)
    assert s.check(f, 255, 190)                         # pymavlink's signature = ours
    assert not s.check(f, 255, 190) and s.counts["replayed"] == 1
    sent = [sg.frame_timestamp(mav.heartbeat_encode(12, 12, 0, 0, 0).pack(mav))[1] for _ in range(5)]
    s.service()                                         # writes at most once per save_interval_s ...
    assert s.flush() and json.loads(path.read_text())["streams"] == []
    mono.t += 1.5
    s.service()                                         # ... and then the changed stream table (writer thread)
    assert s.flush() and json.loads(path.read_text())["streams"] == [[7, 255, 190, t0 + 10]]
    # crash: no close. A restart with the clock 1 h back still signs above everything sent and accepted
    wall.t -= 3600.0
    s2 = sg.Signing(KEY, path, wall_clock=wall, monotonic=mono)
    mav2 = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    s2.install(mav2)
    first = sg.frame_timestamp(mav2.heartbeat_encode(12, 12, 0, 0, 0).pack(mav2))[1]
    assert first > max(sent) and first > t0 + 10
    assert not s2.check(f, 255, 190)                    # the stream table came back too
    # a clean close stores the exact value: the next start is not pushed ahead by the lease
    s2.close()
    s3 = sg.Signing(KEY, path, wall_clock=wall, monotonic=mono)
    assert s3.timestamp == mav2.signing.timestamp


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(-3 * UNITS, 90 * UNITS), st.integers(0, 2)),
                min_size=1, max_size=25))
def test_signing_follows_the_timestamp_rules(ops):
    """Model: a frame is accepted iff its signature is good, ts <= max(wall, own) + 60 s, and ts is above its
    stream's last accepted ts (new stream: at most 60 s behind own); bad frames change nothing."""
    wall = _Clock(1.7e9)
    s = sg.Signing(KEY, None, wall_clock=wall, monotonic=_Clock(0.0))
    base = sg.wall_timestamp(wall.t)
    own = s.timestamp
    streams = {}
    for good, dt, link in ops:
        ts = max(0, base + dt)
        f = _frame(ts, link=link, key=KEY if good else bytes(32))
        last = streams.get(link)
        want = (good and ts <= max(base, own) + 60 * UNITS
                and (ts > last if last is not None else ts + 60 * UNITS >= own))
        assert s.check(f, 255, 190) == want
        if want:
            streams[link] = ts
            own = max(own, ts)
        assert s.timestamp == own
        assert {k[0]: v for k, v in s.streams.items()} == streams


def test_a_failing_disk_holds_the_outgoing_timestamp_below_the_lease_on_disk(tmp_path):
    wall, mono = _Clock(1.7e9), _Clock(0.0)
    s = sg.Signing(KEY, tmp_path / "s.timestamps", wall_clock=wall, monotonic=mono)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    s.install(mav)                                      # the first lease is written before anything is signed
    on_disk = json.loads((tmp_path / "s.timestamps").read_text())["timestamp"]
    good_write = s._write

    def broken(data):
        raise OSError(28, "No space left on device")
    s._write = broken
    for _ in range(6):                                  # 60 s of wall time, renewals failing
        wall.t += 10.0
        mono.t += 10.0
        s.service()
        assert s.flush()
        assert s.timestamp <= on_disk - UNITS           # never signs above what a restart starts from
    assert s.counts["save_errors"] >= 1
    s._write = good_write
    mono.t += 10.0
    s.service()                                         # the renewal goes through ...
    assert s.flush()
    s.service()                                         # ... and the timestamp follows the wall clock again
    assert s.timestamp == sg.wall_timestamp(wall.t)
    s.close()
