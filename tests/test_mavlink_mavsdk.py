"""MAVSDK-Python as the ground station against a running simulated vehicle (in-process runner + endpoint).

The vehicle runs in a thread at 25x realtime. MAVSDK discovers it, reads attitude and position (checked
against the plant state of the tick named by the message's time_boot_ms, and by nearest tick for the
Telemetry plugin), lists every parameter, sets DEP_LAMBDA (the next NAMED_VALUE_FLOAT PARAM_VER shows the
change applied, and the firmware's depth channel image carries it), uploads the Table 4-5 waypoints
(MissionRaw, NAV_WAYPOINT with param1 = arrival time), downloads them back unchanged, reads the flight
mode (STANDBY = HOLD) and ``is_armable``, arms with ``action.arm()``, starts the mission with
``mission_raw.start_mission()`` (flight mode MISSION) and checks that the vehicle flies it (MISSION mode,
reference point on the uploaded legs).
"""
import asyncio
import json
import math
import threading
import time

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")

from firmware_py import vehicle  # noqa: E402
from firmware_py.vehicle import TELEMETRY_INDEX as TI  # noqa: E402
from hil_bridge.mavlink import items as mi  # noqa: E402
from hil_bridge.mavlink.geo import DEFAULT_HOME  # noqa: E402
from hil_bridge.mavlink.sim_vehicle import SimVehicle  # noqa: E402

from test_mavlink_helpers import free_udp_port  # noqa: E402

SCALE = 25.0


async def _first(agen, timeout=5.0, cond=None):
    async def go():
        async for v in agen:
            if cond is None or cond(v):
                return v
    return await asyncio.wait_for(go(), timeout)


async def _gcs(port, sim, out):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.mission_raw import MissionItem
    from mavsdk.plugins.telemetry import FlightMode

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        t0 = time.monotonic()
        system = await sdk.first_autopilot(timeout_s=10.0)
        assert system is not None, "vehicle not discovered"
        out["discovery_s"] = time.monotonic() - t0
        tele, param, mission, direct = (TelemetryAsync(system), ParamAsync(system), MissionRawAsync(system),
                                        MavlinkDirectAsync(system))
        # telemetry: Telemetry plugin values, and raw messages with their time_boot_ms
        out["position"] = await _first(tele.subscribe_position(), 5.0, cond=lambda p: math.isfinite(p.latitude_deg))
        out["position_wall"] = sim.tick
        out["attitude"] = await _first(tele.subscribe_attitude_euler(), 5.0, cond=lambda a: math.isfinite(a.roll_deg))
        raw = await _first(direct.subscribe_message("GLOBAL_POSITION_INT"), 5.0)
        out["gpi"] = json.loads(raw.fields_json)
        raw = await _first(direct.subscribe_message("ATTITUDE"), 5.0)
        out["att"] = json.loads(raw.fields_json)
        # parameters
        allp = await param.get_all_params()
        out["param_names"] = [p.name for p in allp.float_params]
        out["int_params"] = len(allp.int_params)
        v0 = await _first(direct.subscribe_message("NAMED_VALUE_FLOAT"), 5.0,
                          cond=lambda m: json.loads(m.fields_json)["name"] == "PARAM_VER")
        out["param_ver0"] = json.loads(v0.fields_json)["value"]
        await param.set_param_float("DEP_LAMBDA", 300.0)
        out["lambda_read"] = await param.get_param_float("DEP_LAMBDA")
        v1 = await _first(direct.subscribe_message("NAMED_VALUE_FLOAT"), 5.0,
                          cond=lambda m: json.loads(m.fields_json)["name"] == "PARAM_VER"
                          and json.loads(m.fields_json)["value"] != out["param_ver0"])
        out["param_ver1"] = json.loads(v1.fields_json)["value"]
        out["lambda_image"] = sim.fw.ch_images["depth"].spec.lam
        # mission: Table 4-5 upload, download unchanged
        items = mi.store_to_items(vehicle.MissionStore.waypoints(vehicle.thesis_waypoints()), DEFAULT_HOME)
        up = [MissionItem(seq=it.seq, frame=it.frame, command=it.command, current=it.current,
                          autocontinue=it.autocontinue, param1=it.param1, param2=it.param2, param3=it.param3,
                          param4=it.param4, x=it.x, y=it.y, z=it.z, mission_type=0) for it in items]
        out["uploaded"] = [(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
                            m.param4, m.x, m.y, m.z) for m in up]
        await mission.upload_mission(up)
        down = await mission.download_mission()
        out["downloaded"] = [(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2,
                              m.param3, m.param4, m.x, m.y, m.z) for m in down]
        # modes and arming as MAVSDK's own plugins see and command them
        # (the current values: SYS_STATUS and HEARTBEAT came in during the parameter and mission exchanges;
        # waiting for the next ones would leave the vehicle drifting in STANDBY for 25 s of its time per s)
        out["mode_standby"] = await tele.flight_mode()
        out["armable"] = (await tele.health()).is_armable
        action = ActionAsync(system)
        await action.arm()
        await mission.start_mission()
        out["mission_tick"] = sim.tick
        out["mode_mission"] = await _first(tele.subscribe_flight_mode(), 5.0,
                                           cond=lambda m: m == FlightMode.MISSION)
        armed = await _first(tele.subscribe_armed(), 5.0, cond=lambda a: a)
        out["armed"] = armed
        # fly: MISSION_CURRENT reaches item 1 (arrival at waypoint 1 is at t = 75 s)
        mc = await _first(direct.subscribe_message("MISSION_CURRENT"), 20.0,
                          cond=lambda m: json.loads(m.fields_json)["seq"] >= 2)  # t >= 75 s
        out["mission_current"] = json.loads(mc.fields_json)
        out["end_tick"] = sim.tick
    finally:
        sdk.destroy()


def test_mavsdk_ground_station():
    port = free_udp_port()
    sim = SimVehicle(f"udpout:127.0.0.1:{port}", mission="waypoints", duration=900.0, ts=0.1, time_scale=SCALE)
    th = threading.Thread(target=sim.run, daemon=True)
    th.start()
    out = {}
    try:
        asyncio.run(asyncio.wait_for(_gcs(port, sim, out), 60.0))
    finally:
        sim.stop.set()
        th.join(10.0)
        sim.close()
    assert not th.is_alive()
    hist_x = sim.state_by_tick
    # raw GLOBAL_POSITION_INT and ATTITUDE match the plant state of the tick they name
    k = int(round(out["gpi"]["time_boot_ms"] / 100.0))
    x = hist_x[k]
    xf, yf = DEFAULT_HOME.int_to_ft(out["gpi"]["lat"], out["gpi"]["lon"])
    assert abs(xf - x[6]) < 0.02 and abs(yf - x[7]) < 0.02
    assert out["gpi"]["relative_alt"] == round(-x[8] * 304.8)
    k = int(round(out["att"]["time_boot_ms"] / 100.0))
    x = hist_x[k]
    assert out["att"]["roll"] == pytest.approx(x[9], abs=1e-6)
    assert out["att"]["yaw"] == pytest.approx(math.remainder(x[11], 2 * math.pi), abs=1e-6)
    # Telemetry plugin: position and attitude equal the plant state at some recent tick
    pos = out["position"]
    ticks = np.array(sorted(hist_x))
    states = np.array([hist_x[t] for t in ticks])
    px, py = DEFAULT_HOME.to_local(pos.latitude_deg, pos.longitude_deg)
    d = np.hypot(states[:, 6] - px, states[:, 7] - py) + np.abs(states[:, 8] + pos.relative_altitude_m / 0.3048)
    assert d.min() < 0.05, d.min()
    att = out["attitude"]
    assert np.min(np.abs(np.degrees(states[:, 9]) - att.roll_deg) + np.abs(np.degrees(states[:, 10]) - att.pitch_deg)) < 1e-3
    # parameters: every table entry as a float, set applied before the next tick
    assert sorted(out["param_names"]) == sorted(sim.params.names()) and out["int_params"] == 0
    assert out["lambda_read"] == 300.0 and sim.params.get("DEP_LAMBDA") == 300.0
    assert out["param_ver1"] == out["param_ver0"] + 1 and out["lambda_image"] == 300.0
    # mission round trip unchanged, the vehicle flies it
    assert out["downloaded"] == out["uploaded"]
    assert out["mode_standby"] == mavsdk.plugins.telemetry.FlightMode.HOLD and out["armable"] is True
    assert out["mode_mission"] == mavsdk.plugins.telemetry.FlightMode.MISSION
    assert out["armed"] is True
    assert out["mission_current"]["seq"] >= 2 and out["mission_current"]["mission_mode"] == 1
    res_tel = sim.telemetry_rows()
    mis = res_tel[res_tel[:, TI["mode"]] == vehicle.Mode.MISSION]
    assert len(mis) >= 740
    # the reference point follows the uploaded legs: at mission time 75 s it is at waypoint 1
    row = mis[np.argmin(np.abs(mis[:, TI["mission_t_s"]] - 75.0))]
    assert row[TI["ref_x_ft"]] == pytest.approx(160.0, abs=0.05) and row[TI["ref_y_ft"]] == pytest.approx(20.0, abs=0.05)
    # and the vehicle is closing on it (thesis: initial error resolved within ~30 s)
    assert row[TI["range_ft"]] < 15.0
    print(f"\nMAVSDK discovery {out['discovery_s']:.2f} s; {len(out['param_names'])} params; mission ticks {len(mis)}")
