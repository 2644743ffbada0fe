"""Vehicle modes as a stock ground station sees and sets them (pymavlink: what MAVProxy uses).

The endpoint and a pymavlink GCS on UDP loopback, stepped by hand (``test_mavlink_helpers.Bench``): mode
names from ``mavutil.mode_string_v10`` and the GCS's ``mode_mapping()``, mode changes by DO_SET_MODE with
PX4 main/sub modes as MAVSDK and pymavlink's px4_map send them and by the SET_MODE message, SYS_STATUS
bits as MAVProxy's fence module and MAVSDK's ``is_armable`` read them, the pre-arm bit against the
firmware's own ``arm`` rule. See :mod:`hil_bridge.mavlink.modes` for the mapping and why.
"""
import math

import pytest
from pymavlink import mavutil

from firmware_py import vehicle
from hil_bridge.mavlink import modes as md

from test_mavlink_helpers import Bench

GEOFENCE = mavutil.mavlink.MAV_SYS_STATUS_GEOFENCE
PREARM = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def _now(b, typ):
    """Publish ``typ`` now and return the GCS's copy (older queued copies drained first)."""
    b.pump(typ, timeout=0.2)
    b.ep._next[typ] = None
    b.ep.publish(b.now)
    return b.one(typ)


def _px4(name):
    """(param1, param2, param3) pymavlink's px4_map gives for a PX4 mode name (what MAVSDK sends too)."""
    base, main, sub = mavutil.px4_map[name]
    return float(base), float(main), float(sub)


def test_a_stock_gcs_names_every_mode_and_sets_them(bench):
    b = bench
    hb = _now(b, "HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mavutil.mavlink.MAV_TYPE_SUBMARINE, mavutil.mavlink.MAV_AUTOPILOT_PX4)
    b.step(1)
    assert b.fw.mode == vehicle.Mode.STANDBY
    hb = _now(b, "HEARTBEAT")
    assert mavutil.mode_string_v10(hb) == "LOITER"
    mapping = b.gcs.mode_mapping()                 # MAVProxy's `mode NAME` table, from the heartbeat
    assert mapping is not None and {"MISSION", "LOITER", "LAND"} <= set(mapping)
    assert b.command(400, 1).result == 0
    assert b.command(176, *_px4("MISSION")).result == 0 and b.fw.mode == vehicle.Mode.MISSION
    b.step(2)
    hb = _now(b, "HEARTBEAT")
    assert mavutil.mode_string_v10(hb) == "MISSION" and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert b.command(176, *_px4("LOITER")).result == 0 and b.fw.mode == vehicle.Mode.STANDBY
    # the SET_MODE message: same meaning, answered with a COMMAND_ACK for DO_SET_MODE
    b.gcs.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, md.custom_mode(4, 4))
    ack = b.one("COMMAND_ACK", cond=lambda m: m.command == 176)
    assert ack is not None and ack.result == 0 and b.fw.mode == vehicle.Mode.MISSION
    # a mode the vehicle does not have: denied with the reason
    b.gcs.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, md.custom_mode(3, 0))
    msgs = b.pump(["COMMAND_ACK", "STATUSTEXT"], timeout=0.8)
    assert any(m.get_type() == "COMMAND_ACK" and m.result == 2 for m in msgs)
    assert any(m.get_type() == "STATUSTEXT" and "not settable" in m.text for m in msgs)
    assert b.command(176, *_px4("ALTCTL")).result == 2 and b.fw.mode == vehicle.Mode.MISSION
    # LAND is the failsafe (test), named as such
    assert b.command(176, *_px4("LAND")).result == 0
    b.step(1)
    hb = _now(b, "HEARTBEAT")
    assert b.fw.mode == vehicle.Mode.FAILSAFE and mavutil.mode_string_v10(hb) == "LAND"
    assert md.firmware_mode(hb.custom_mode) == vehicle.Mode.FAILSAFE


@pytest.mark.parametrize("params", [(1.0, math.nan, 4.0), (math.inf, 4.0, 4.0), (1.0, 4.5, 4.0),
                                    (1.0, 4.0, 300.0), (0.0, 4.0, 4.0)])
def test_mode_requests_that_are_not_whole_or_lack_the_custom_flag_are_denied(bench, params):
    b = bench
    b.step(1)
    assert b.command(400, 1).result == 0
    ack = b.command(176, *params)
    assert ack is not None and ack.result == 2 and b.fw.mode == vehicle.Mode.STANDBY


@pytest.mark.parametrize("p1", [math.nan, 0.5, 2.0, -1.0])
def test_arm_disarm_needs_exactly_0_or_1(bench, p1):
    b = bench
    b.step(1)
    assert b.command(400, 1).result == 0 and b.fw.armed
    ack = b.command(400, p1)
    assert ack is not None and ack.result == 2
    assert b.fw.armed                              # a NaN or 0.5 does not disarm


def test_sys_status_gives_no_fence_breach_and_tells_when_the_vehicle_can_arm(bench):
    b = bench
    ss = _now(b, "SYS_STATUS")                      # BOOT: cannot arm yet
    # MAVProxy's fence module starts "healthy" and says "fence breach" when the health bit is missing
    assert ss.onboard_control_sensors_health & GEOFENCE
    assert not ss.onboard_control_sensors_present & GEOFENCE
    assert ss.onboard_control_sensors_present & PREARM and ss.onboard_control_sensors_enabled & PREARM
    assert not ss.onboard_control_sensors_health & PREARM
    b.step(1)
    ss = _now(b, "SYS_STATUS")                      # STANDBY, no fault: MAVSDK's is_armable
    assert ss.onboard_control_sensors_health & PREARM
    assert b.command(185, 1).result == 0            # failsafe test: an active fault, cannot arm
    b.step(1)
    ss = _now(b, "SYS_STATUS")
    assert not ss.onboard_control_sensors_health & PREARM
    assert ss.onboard_control_sensors_health & GEOFENCE


def test_prearm_bit_is_the_firmwares_arm_rule(bench):
    """prearm_ok(mode, armed, faults) == vehicle.command(arm) accepted, over every disarmed mode/fault case."""
    b = bench
    b.step(1)
    st = b.fw                                      # arm touches only these three fields
    faults = [0] + [int(f) for f in vehicle.Fault if f.value]
    for mode in vehicle.Mode:
        for fa in faults:
            st.mode, st.armed, st.faults_active = int(mode), False, fa
            ok, _ = vehicle.command(st, "arm")
            assert md.prearm_ok(int(mode), False, fa) == ok, (mode, fa)
    assert md.prearm_ok(vehicle.Mode.MISSION, True, 0)      # armed in MISSION: the checks passed
