"""Vehicle MAVLink endpoint against a pymavlink ground station: every message, parameters, missions, commands.

The test owns the clock: the firmware and plant are stepped by hand, ``ep.poll``/``ep.publish`` are called
between ticks, so every field can be checked against the firmware state it came from.
"""
import math
import os
import time

import numpy as np
import pytest

from firmware_py import vehicle
from firmware_py.vehicle import TELEMETRY_INDEX as TI
from hil_bridge.mavlink import items as mi
from hil_bridge.mavlink import modes as md
from hil_bridge.mavlink.endpoint import NAMED_VALUES, REBUILD_MIN_INTERVAL_S, pwm_to_shaft, pwm_to_surface
from hil_bridge.mavlink.geo import DEFAULT_HOME, FT

from test_mavlink_helpers import Bench

F32 = 1e-6   # relative tolerance of a float32 field


@pytest.fixture
def bench(tmp_path):
    b = Bench(param_file=str(tmp_path / "params.json"))
    yield b
    b.close()


def _collect_all(b, types, seconds=1.2):
    got = {}
    for m in b.pump(types, timeout=seconds):
        got.setdefault(m.get_type(), []).append(m)
    return got


def test_every_stream_matches_firmware_state(bench):
    b = bench
    b.start_mission(40)
    b.ep.interval = {k: (v if v > 0 else -1.0) for k, v in b.ep.interval.items()}
    b.ep._next = {k: None for k in b.ep._next}
    b.ep.publish(b.now)          # every enabled stream is due on the first call after a reset
    types = ["HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD",
             "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "MISSION_CURRENT", "NAMED_VALUE_FLOAT", "STATUSTEXT"]
    got = _collect_all(b, types, 1.0)
    for t in types:
        assert t in got, f"no {t}"
    s, tel = b.fw.sens, b.fw.telemetry
    t_ms = int(round(tel[TI["t_s"]] * 1000))
    hb = got["HEARTBEAT"][-1]
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (12, 12, md.custom_mode(4, 4), 4)
    assert hb.base_mode & 1 and hb.base_mode & 128 and hb.base_mode & 4
    a = got["ATTITUDE"][-1]
    assert a.time_boot_ms == t_ms
    for got_v, want in ((a.roll, s[9]), (a.pitch, s[10]), (a.yaw, math.remainder(s[11], 2 * math.pi)),
                        (a.rollspeed, s[3]), (a.pitchspeed, s[4]), (a.yawspeed, s[5])):
        assert got_v == pytest.approx(want, rel=F32, abs=1e-7)
    lp = got["LOCAL_POSITION_NED"][-1]
    assert (lp.x, lp.y, lp.z) == pytest.approx((s[6] * FT, s[7] * FT, s[8] * FT), rel=F32)
    # body (u, v, w) rotated to NED: the horizontal speed equals the body speed projected (small angles)
    assert math.hypot(lp.vx, lp.vy) == pytest.approx(math.hypot(*b.ep._ned_velocity()[:2]) * FT, rel=1e-5)
    g = got["GLOBAL_POSITION_INT"][-1]
    x, y = DEFAULT_HOME.int_to_ft(g.lat, g.lon)
    assert abs(x - s[6]) < 0.02 and abs(y - s[7]) < 0.02
    assert g.relative_alt == round(-s[8] * FT * 1000)
    assert g.hdg == round(math.degrees(s[11]) % 360 * 100) % 36000
    hud = got["VFR_HUD"][-1]
    assert hud.airspeed == pytest.approx(s[0] * FT, rel=F32)
    assert hud.climb == pytest.approx(-s[12] * FT, rel=F32, abs=1e-7)
    assert hud.alt == pytest.approx(-s[8] * FT, rel=F32)
    assert hud.throttle == round(100 * tel[TI["act_shaft_rpm"]] / 750.0)
    sv = got["SERVO_OUTPUT_RAW"][-1]
    for field, name in (("servo1_raw", "stern_rudder_rad"), ("servo2_raw", "bow_rudder_rad"),
                        ("servo3_raw", "stern_planes_rad"), ("servo4_raw", "bow_planes_rad")):
        assert abs(pwm_to_surface(getattr(sv, field)) - tel[TI["act_" + name]]) <= 0.0005 + 1e-12
    assert abs(pwm_to_shaft(sv.servo5_raw) - tel[TI["act_shaft_rpm"]]) <= 0.75 + 1e-9
    assert abs(tel[TI["act_stern_rudder_rad"]]) > 1e-4 or abs(tel[TI["act_stern_planes_rad"]]) > 1e-4
    nav = got["NAV_CONTROLLER_OUTPUT"][-1]
    assert nav.wp_dist == round(tel[TI["range_ft"]] * FT)
    assert nav.xtrack_error == pytest.approx(tel[TI["err_y_ft"]] * FT, rel=F32, abs=1e-7)
    assert nav.alt_error == pytest.approx((s[8] - tel[TI["ref_z_ft"]]) * FT, rel=1e-5, abs=1e-6)
    mc = got["MISSION_CURRENT"][-1]
    assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (int(tel[TI["mission_index"]]), 5, 3, 1)
    nv = {m.name: m.value for m in got["NAMED_VALUE_FLOAT"]}
    assert set(nv) == {n for n, _ in NAMED_VALUES} and all(len(n) <= 10 for n in nv)
    for name, field in NAMED_VALUES:
        assert nv[name] == pytest.approx(tel[TI[field]], rel=F32, abs=1e-30), name
    assert nv["C_GP"] != 0.0
    ss = got["SYS_STATUS"][-1]
    assert ss.onboard_control_sensors_health & ss.onboard_control_sensors_present == ss.onboard_control_sensors_present
    assert ss.errors_count1 == int(tel[TI["input_rejects"]])
    texts = [m.text for m in got["STATUSTEXT"]]
    assert any(t.startswith("mode MISSION") for t in texts), texts


def test_requested_messages_and_rates(bench):
    b = bench
    b.step(2)
    ack = b.command(512, 148)
    assert ack.result == 0
    av = b.one("AUTOPILOT_VERSION")
    assert av is not None and av.capabilities & 4 and av.capabilities & 8192
    assert b.command(512, 242).result == 0
    hp = b.one("HOME_POSITION")
    assert (hp.latitude, hp.longitude) == DEFAULT_HOME.ft_to_int(0.0, 0.0)
    assert b.command(520).result == 0 and b.one("AUTOPILOT_VERSION") is not None
    # message interval: ATTITUDE at 50 Hz over 1 s of endpoint clock; -1 turns it off; unknown id denied
    assert b.command(511, 30, 20000).result == 0
    assert b.command(510, 30).result == 0
    mi_msg = b.one("MESSAGE_INTERVAL")
    assert (mi_msg.message_id, mi_msg.interval_us) == (30, 20000)
    b.pump(["ATTITUDE"], timeout=0.3)
    n0 = b.ep.counts["tx"]
    att = []
    for k in range(100):
        b.now += 0.01
        b.ep.publish(b.now)
    att = b.pump(["ATTITUDE"], timeout=0.5)
    assert 49 <= len(att) <= 51, len(att)
    assert b.ep.counts["tx"] > n0
    assert b.command(511, 30, -1).result == 0
    b.pump(["ATTITUDE"], timeout=0.2)
    for k in range(50):
        b.now += 0.01
        b.ep.publish(b.now)
    assert b.pump(["ATTITUDE"], timeout=0.3) == []
    assert b.command(511, 30, 0).result == 0          # back to the default 10 Hz
    assert b.command(511, 9999, 1000).result == 2      # not streamed -> DENIED
    assert b.command(42424).result == 3                # unknown command -> UNSUPPORTED


def test_param_protocol(bench, tmp_path):
    b = bench
    names = b.params.names()
    b.gcs.mav.param_request_list_send(1, 1)
    pv = b.pump("PARAM_VALUE", timeout=2, until=lambda ms: len(ms) >= len(names))
    assert [m.param_index for m in pv] == list(range(len(names)))
    assert all(m.param_count == len(names) and m.param_type == 9 for m in pv)
    assert [m.param_id for m in pv] == list(names)
    assert [m.param_value for m in pv] == pytest.approx(list(b.params.values), rel=F32)
    # read by name and by index
    b.gcs.mav.param_request_read_send(1, 1, b"PF_KPSI", -1)
    m = b.one("PARAM_VALUE")
    assert (m.param_id, m.param_index) == ("PF_KPSI", names.index("PF_KPSI"))
    b.gcs.mav.param_request_read_send(1, 1, b"", 3)
    assert b.one("PARAM_VALUE").param_id == names[3]
    # unknown name / index past the end: no PARAM_VALUE, a STATUSTEXT saying why
    b.gcs.mav.param_request_read_send(1, 1, b"NO_SUCH", -1)
    msgs = b.pump(["PARAM_VALUE", "STATUSTEXT"], timeout=1.0)
    assert [m.get_type() for m in msgs] == ["STATUSTEXT"] and "unknown parameter" in msgs[0].text
    b.gcs.mav.param_request_read_send(1, 1, b"", len(names))
    msgs = b.pump(["PARAM_VALUE", "STATUSTEXT"], timeout=1.0)
    assert [m.get_type() for m in msgs] == ["STATUSTEXT"] and "past the end" in msgs[0].text
    b.gcs.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, 9)
    msgs = b.pump(["PARAM_VALUE", "STATUSTEXT"], timeout=1.0)
    assert [m.get_type() for m in msgs] == ["STATUSTEXT"]
    # out of range: unchanged, echoed, STATUSTEXT why
    v0 = b.params.get("DEP_LAMBDA")
    b.gcs.mav.param_set_send(1, 1, b"DEP_LAMBDA", -5.0, 9)
    msgs = b.pump(["PARAM_VALUE", "STATUSTEXT"], timeout=1.0)
    pvs = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    sts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert len(pvs) == 1 and pvs[0].param_value == pytest.approx(v0) and b.params.get("DEP_LAMBDA") == v0
    assert any("outside" in t for t in sts), sts
    b.gcs.mav.param_set_send(1, 1, b"WD_STALE_TICKS", 2.5, 9)     # ticks must be whole
    assert b.one("PARAM_VALUE").param_value == 3.0
    # in range: echoed, applied before the next tick (depth channel rebuilt with the new lambda)
    b.step(3)
    ver0 = b.fw.telemetry[TI["param_version"]]
    b.gcs.mav.param_set_send(1, 1, b"DEP_LAMBDA", 250.0, 9)
    m = b.one("PARAM_VALUE", cond=lambda m: m.param_id == "DEP_LAMBDA")
    assert m.param_value == 250.0 and b.params.get("DEP_LAMBDA") == 250.0
    assert b.fw.ch_images["depth"].spec.lam == 250.0            # apply_params ran inside poll
    b.step(1)
    assert b.fw.telemetry[TI["param_version"]] == ver0 + 1 and b.fw.telemetry[TI["rebuild_pending"]] == 0
    # a decimal sent as float32 is stored as that decimal; a limit as the limit
    b.gcs.mav.param_set_send(1, 1, b"PF_KPSI", 0.7, 9)
    b.one("PARAM_VALUE", cond=lambda m: m.param_id == "PF_KPSI")
    assert b.params.get("PF_KPSI") == 0.7
    # a second rebuild parameter within REBUILD_MIN_INTERVAL_S of the last rebuild: accepted, echoed, and its
    # rebuild waits for the interval (rebuild_pending meanwhile)
    b.gcs.mav.param_set_send(1, 1, b"ACT_SURF_MAX", 0.6, 9)
    b.one("PARAM_VALUE", cond=lambda m: m.param_id == "ACT_SURF_MAX")
    assert b.params.get("ACT_SURF_MAX") == 0.6 and b.fw.ch_images["course"].spec.u_max == 0.4
    b.step(1)
    assert b.fw.telemetry[TI["rebuild_pending"]] == 1
    b.now += REBUILD_MIN_INTERVAL_S
    b.step(1)
    assert b.fw.ch_images["course"].spec.u_max == 0.6 and b.fw.telemetry[TI["rebuild_pending"]] == 0
    # persistence: PREFLIGHT_STORAGE 1 writes the file, 2 resets, 0 reads it back (each a rebuild: time passes)
    assert b.command(245, 1).result == 0
    assert os.path.exists(b.ep.param_file)
    assert b.command(245, 2).result == 1                 # TEMPORARILY_REJECTED: rebuilt < 1 s ago
    b.now += REBUILD_MIN_INTERVAL_S
    assert b.command(245, 2).result == 0 and b.params.get("DEP_LAMBDA") == 100.0
    b.now += REBUILD_MIN_INTERVAL_S
    assert b.command(245, 0).result == 0 and b.params.get("DEP_LAMBDA") == 250.0
    assert b.fw.ch_images["depth"].spec.lam == 250.0


def _upload(b, items, count=None, timeout=2.0):
    """Run the upload protocol; returns the MISSION_ACK type (or None)."""
    items = list(items)
    b.gcs.mav.mission_count_send(1, 1, len(items) if count is None else count, 0)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        b.ep.poll(b.now)
        m = b.gcs.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.05)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m.type
        it = items[m.seq]
        b.gcs.mav.mission_item_int_send(1, 1, *it[:12], it.mission_type)
    return None


def _download(b):
    b.gcs.mav.mission_request_list_send(1, 1, 0)
    cnt = b.one("MISSION_COUNT")
    out = []
    for seq in range(cnt.count):
        b.gcs.mav.mission_request_int_send(1, 1, seq, 0)
        out.append(mi.MissionItem.from_msg(b.one("MISSION_ITEM_INT", cond=lambda m: m.seq == seq)))
    b.gcs.mav.mission_ack_send(1, 1, 0, 0)
    return out


def _wp_items(wps):
    store = vehicle.MissionStore.waypoints(wps)
    return list(mi.store_to_items(store, DEFAULT_HOME))


def test_mission_upload_download_and_fly(bench):
    b = bench
    b.step(2)
    wps = [vehicle.Waypoint(0, 0, 0, 10), vehicle.Waypoint(50, 100, 0, 15), vehicle.Waypoint(100, 100, 80, 12)]
    items = _wp_items(wps)
    items[1] = items[1]._replace(param2=2.5, param4=float("nan"))        # stored and echoed
    speed = mi.MissionItem(2, 2, mi.CMD_CHANGE_SPEED, 0, 1, 1.0, mi.f32(0.6), -1.0, 0.0, 0, 0, 0.0)
    items = items[:2] + [speed] + [items[2]._replace(seq=3)]
    assert _upload(b, items) == 0
    got = _download(b)
    assert len(got) == 4
    for a, c in zip(got, items):
        assert a[:8] == c[:8] and a[9:] == c[9:]
        assert (math.isnan(a.param4) and math.isnan(c.param4)) or a.param4 == c.param4
    assert b.mission.kind == vehicle.mission.KIND_WAYPOINTS and len(b.mission) == 3
    for w, g in zip(wps, b.mission.items):
        assert g.t_s == w.t_s and abs(g.x_ft - w.x_ft) < 0.02 and abs(g.y_ft - w.y_ft) < 0.02
        assert g.z_ft == pytest.approx(w.z_ft, abs=1e-5)
    # the firmware flies the uploaded mission: the reference point starts at waypoint 0
    assert b.command(400, 1).result == 0
    assert b.command(176, 1, 4, 4).result == 0         # AUTO/MISSION
    b.step(20)
    assert b.fw.mode == vehicle.Mode.MISSION
    tel = b.fw.telemetry
    assert tel[TI["ref_x_ft"]] == pytest.approx(100 / 50 * 1.9, abs=0.01)
    assert tel[TI["ref_z_ft"]] == pytest.approx(10 + 5 / 50 * 1.9, abs=0.01)
    # MISSION_CURRENT reports the uploaded numbering: waypoint 2 is item seq 3
    assert b.command(224, 3).result == 0
    b.step(1)
    b.ep._next["MISSION_CURRENT"] = None
    b.ep.publish(b.now)
    assert b.one("MISSION_CURRENT").seq == 3
    assert b.command(224, 2).result == 2               # a speed item is not a target
    # no upload, no clear while in MISSION
    assert _upload(b, items) == mi.DENIED
    b.gcs.mav.mission_clear_all_send(1, 1, 0)
    assert b.one("MISSION_ACK").type == mi.DENIED
    assert b.command(176, 1, 4, 3).result == 0         # AUTO/LOITER = STANDBY
    b.step(1)
    b.gcs.mav.mission_clear_all_send(1, 1, 0)
    assert b.one("MISSION_ACK").type == 0
    assert _download(b) == []
    assert b.command(176, 1, 4, 4).result == 2         # no mission -> MISSION refused


@pytest.mark.parametrize("edit, result", [
    (lambda it: [it[0]._replace(frame=1)] + it[1:], mi.UNSUPPORTED_FRAME),          # LOCAL_NED
    (lambda it: [it[0]._replace(command=22)] + it[1:], mi.UNSUPPORTED),              # NAV_TAKEOFF
    (lambda it: [it[0], it[1]._replace(param1=0.0)] + it[2:], mi.INVALID_PARAM1),    # time not increasing
    (lambda it: [it[0]._replace(param1=float("nan"))] + it[1:], mi.INVALID_PARAM1),
    (lambda it: [it[0]._replace(x=950_000_000)] + it[1:], mi.INVALID_PARAM5_X),
    (lambda it: [it[0]._replace(y=-1_850_000_000)] + it[1:], mi.INVALID_PARAM6_Y),
    (lambda it: [it[0]._replace(z=float("inf"))] + it[1:], mi.INVALID_PARAM7),
    (lambda it: [it[0]._replace(z=-7000.0)] + it[1:], mi.INVALID_PARAM7),            # 23000 ft deep
    (lambda it: it[:1], mi.INVALID),                                                  # one waypoint
    (lambda it: [it[0], mi.MissionItem(1, 2, mi.CMD_SCHEDULE_ROW, 0, 1, 5, 0, 0, 2, 0, 0, 0)], mi.INVALID),
    (lambda it: [it[0], it[2]._replace(seq=1)] + it[2:], mi.INVALID_SEQUENCE),       # a seq skipped on the wire
])
def test_mission_errors(bench, edit, result):
    b = bench
    b.step(2)
    good = _wp_items(vehicle.thesis_waypoints())
    before = b.mission.items
    bad = edit(list(good))
    if result == mi.INVALID_SEQUENCE:
        # send item seq 2 when 1 is requested
        b.gcs.mav.mission_count_send(1, 1, len(bad), 0)
        r1 = b.one("MISSION_REQUEST_INT")
        b.gcs.mav.mission_item_int_send(1, 1, *good[0][:12], 0)
        b.one("MISSION_REQUEST_INT", cond=lambda m: m.seq == 1)
        b.gcs.mav.mission_item_int_send(1, 1, *good[2][:12], 0)
        assert r1.seq == 0 and b.one("MISSION_ACK").type == result
    else:
        assert _upload(b, bad) == result
    assert b.mission.items == before
    assert b.ep.counts["mission_errors"] == 1


def test_mission_limits_and_types(bench):
    b = bench
    b.step(2)
    b.gcs.mav.mission_count_send(1, 1, 500, 0)
    assert b.one("MISSION_ACK").type == mi.NO_SPACE
    b.gcs.mav.mission_count_send(1, 1, 3, 1)                # fence
    assert b.one("MISSION_ACK").type == mi.UNSUPPORTED
    b.gcs.mav.mission_request_list_send(1, 1, 2)             # rally: none
    assert b.one("MISSION_COUNT").count == 0
    # the boot mission downloads as the thesis waypoints, and a schedule mission round-trips
    got = _download(b)
    assert len(got) == 5 and [g.param1 for g in got] == [0, 75, 105, 200, 250]
    sched = vehicle.MissionStore.schedule(vehicle.thesis_schedule())
    items = mi.store_to_items(sched, DEFAULT_HOME)
    assert _upload(b, items) == 0
    assert b.mission.kind == vehicle.mission.KIND_SCHEDULE
    assert [r.t_s for r in b.mission.items] == [r.t_s for r in sched.items]
    assert b.mission.items[1].course_rate_rps == pytest.approx(math.pi / 20, rel=F32)
    assert b.mission.start[:3] == pytest.approx(sched.start[:3], abs=0.02)


def test_commands(bench):
    b = bench
    assert b.command(400, 1).result == 2                   # BOOT: arm refused
    b.step(1)
    assert b.fw.mode == vehicle.Mode.STANDBY
    assert b.command(176, 1, 4, 4).result == 2             # MISSION needs armed
    assert b.command(400, 1).result == 0 and b.fw.armed
    assert b.command(300).result == 0 and b.fw.mode == vehicle.Mode.MISSION    # MISSION_START
    b.step(5)
    assert b.command(176, 1, 4, 3).result == 0 and b.fw.mode == vehicle.Mode.STANDBY
    assert b.command(176, 0, 4, 4).result == 2             # custom mode flag missing
    assert b.command(176, 1, 4, 4).result == 0
    assert b.command(185, 1).result == 0                   # failsafe test
    b.step(2)
    assert b.fw.mode == vehicle.Mode.FAILSAFE and b.fw.faults_active & vehicle.Fault.TEST
    b.ep._next["HEARTBEAT"] = None
    b.ep.publish(b.now)
    msgs = b.pump(["HEARTBEAT", "STATUSTEXT"], timeout=0.8)
    assert any(m.get_type() == "HEARTBEAT" and m.custom_mode == md.custom_mode(4, 6) and m.system_status == 5 for m in msgs)
    assert any(m.get_type() == "STATUSTEXT" and m.text.startswith("mode FAILSAFE") for m in msgs)
    assert b.command(400, 0).result == 0 and not b.fw.armed
    assert b.command(246, 1).result == 0 and b.fw.mode == vehicle.Mode.BOOT    # reset clears TEST
    assert b.command(246, 2).result == 3
    assert b.ep.counts["commands"] == 11 and b.ep.counts["commands_unsupported"] == 1


def test_signing(tmp_path):
    key = bytes(range(32))
    # unsigned ground station: PARAM_SET rejected and counted, heartbeat accepted unsigned
    b = Bench(signing_key=key)
    try:
        b.gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.2, 9)
        assert b.pump("PARAM_VALUE", timeout=1.0) == []
        assert b.params.get("PF_KY") == 0.1
        st = b.ep.stats()
        assert st["signing_rejects"] == 1 and st["gcs_heartbeats"] == 1 and st["param_sets"] == 0
    finally:
        b.close()
    # same key: accepted; the vehicle's messages are signed
    b = Bench(signing_key=key, gcs_key=key)
    try:
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.2, 9)
        m = b.one("PARAM_VALUE")
        assert m is not None and m.param_value == pytest.approx(0.2) and b.params.get("PF_KY") == 0.2
        assert b.ep.stats()["signing_rejects"] == 0
        assert b.gcs.mav.signing.goodsig_count > 0
    finally:
        b.close()
    # wrong key: rejected
    b = Bench(signing_key=key, gcs_key=bytes(32), gcs_accept_all=True)
    try:
        b.gcs.mav.param_set_send(1, 1, b"PF_KY", 0.3, 9)
        b.pump("PARAM_VALUE", timeout=0.5)
        assert b.params.get("PF_KY") == 0.1 and b.ep.stats()["signing_rejects"] == 1
    finally:
        b.close()


def test_geo_and_wpl_roundtrip(tmp_path):
    from hil_bridge.mavlink.geo import Home, parse_home
    from hil_bridge.mavlink.wpl import read_wpl, write_wpl

    h = Home(36.6, -121.9, 2.0)
    for x, y in ((0, 0), (160, 20), (-60, -80), (1e4, -3e4)):
        lat, lon = h.to_latlon(x, y)
        assert h.to_local(lat, lon) == pytest.approx((x, y), abs=1e-6)
        xi, yi = h.int_to_ft(*h.ft_to_int(x, y))
        assert abs(xi - x) <= 0.0185 and abs(yi - y) <= 0.0185
    # 1 ft north is 0.3048 m of arc
    lat1, _ = h.to_latlon(1.0, 0.0)
    assert math.radians(lat1 - 36.6) * 6378137.0 == pytest.approx(0.3048, rel=1e-9)
    assert parse_home("10,20").lat_deg == 10.0
    with pytest.raises(ValueError):
        parse_home("95,0")
    items = list(mi.store_to_items(vehicle.MissionStore.waypoints(vehicle.thesis_waypoints()), h))
    items[2] = items[2]._replace(param2=mi.f32(0.1), z=mi.f32(-7.62))
    p = tmp_path / "m.waypoints"
    write_wpl(p, items)
    assert p.read_text().splitlines()[0] == "QGC WPL 110"
    assert list(read_wpl(p)) == items
    back, seqs = mi.items_to_store(read_wpl(p), h)
    assert [w.t_s for w in back.items] == [0, 75, 105, 200, 250] and seqs == (0, 1, 2, 3, 4)
    assert back.items[2].z_ft == pytest.approx(25.0, abs=1e-5)
    p.write_text("QGC WPL 110\n0\t1\t6\t16\t0\t0\n")
    with pytest.raises(ValueError, match="line 2"):
        read_wpl(p)
