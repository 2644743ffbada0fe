"""HIL over MAVLink: a lockstep waypoint run over UDP loopback reproduces the quantizing in-process run exactly.

The wire quantizes (degE7 positions, cm/s velocities, float32 angles and controls), so the exact reference is
:class:`QuantizedMavlinkLink` (same codec, pymavlink pack/parse, no socket); the distance to the unquantized
in-process run is measured and bounded. Throughput (ticks/s) is printed beside the in-process figure.
"""
import numpy as np
import pytest

from hil_bridge.links.mavlink_link import MavlinkHilLink
from hil_bridge.mavlink.hil_link import QuantizedMavlinkLink, SensorCodec
from hil_bridge.scenarios.missions import run_mission

DURATION = 120.0


def test_codec_resolution():
    from pymavlink.dialects.v20 import common
    mav = common.MAVLink(None, srcSystem=1, srcComponent=200)
    codec = SensorCodec(0.1)
    s = np.array([2.1, -0.05, 0.03, 0.01, -0.02, 0.05, 160.3, -59.7, 22.2, 0.02, -0.1, 2.9, 0.0, 0.0])
    s[12] = -np.sin(s[10]) * s[0] + np.cos(s[10]) * np.sin(s[9]) * s[1] + np.cos(s[10]) * np.cos(s[9]) * s[2]
    s[13] = (np.sin(s[9]) * s[4] + np.cos(s[9]) * s[5]) / np.cos(s[10])
    out = np.zeros(14)
    m = common.MAVLink(None).decode(bytearray(codec.sensors_msg(mav, 1234, s).pack(mav)))
    assert codec.decode_sensors(m, out) == 1234
    tol = np.array([0.02, 0.02, 0.02, 1e-6, 1e-6, 1e-6, 0.02, 0.02, 0.004, 1e-6, 1e-6, 1e-6, 0.02, 1e-5])
    assert np.all(np.abs(out - s) <= tol), out - s
    a = np.array([0.4, -0.4, 0.123, -0.123, 612.5])
    m = common.MAVLink(None).decode(bytearray(codec.actuators_msg(mav, 7, a).pack(mav)))
    ao = np.zeros(5)
    assert codec.decode_actuators(m, ao) == 7
    assert np.allclose(ao, a, rtol=1e-6, atol=0)


def test_lockstep_over_mavlink_reproduces_inproc():
    _, ref = run_mission("waypoints", duration=DURATION, models="thesis", link_obj=QuantizedMavlinkLink(0.1))
    link = MavlinkHilLink(0.1, sync="lockstep")
    try:
        _, res = run_mission("waypoints", duration=DURATION, models="thesis", link_obj=link)
        st = link.stats()
    finally:
        link.close()
    assert res.link == "mavlink" and res.fresh.all()
    assert st["sensor_late"] == 0 and st["actuator_late"] == 0 and st["sensor_frames"] == res.ticks
    for name in ("state", "sensors", "actuators", "applied", "telemetry"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
    # the wire's resolution changes the run only a little against the unquantized in-process run
    _, raw = run_mission("waypoints", duration=DURATION, models="thesis")
    d = np.max(np.abs(raw.state[:, 6:9] - res.state[:, 6:9]))
    assert 0 < d < 2.0, d
    can_tps = "n/a"
    try:
        from hil_bridge.links.can_link import CanLink
        cl = CanLink.virtual()
        try:
            _, cres = run_mission("waypoints", duration=DURATION, models="thesis", link_obj=cl)
            can_tps = f"{cres.ticks_per_s:.0f}"
        finally:
            cl.close()
    except ImportError:
        pass
    print(f"\nticks/s: mavlink lockstep (UDP loopback) {res.ticks_per_s:.0f}, CAN lockstep (virtual bus) {can_tps}, "
          f"quantized in-process {ref.ticks_per_s:.0f}, in-process {raw.ticks_per_s:.0f}; "
          f"max position difference to unquantized {d:.3f} ft")


def test_realtime_link_counts_late_frames():
    link = MavlinkHilLink(0.1, sync="realtime", budget_s=0.02)
    try:
        s = np.zeros(14)
        s[0] = 2.0
        link.send_sensors(0, s)
        fresh, got = link.recv_sensors(0)
        assert fresh and got[0] == pytest.approx(2.0, abs=0.02)
        fresh, _ = link.recv_sensors(1)          # never sent: not fresh after the budget
        assert not fresh and link.stats()["sensor_late"] == 1
    finally:
        link.close()
