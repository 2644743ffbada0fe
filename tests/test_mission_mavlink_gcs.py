"""A ground station (pymavlink) against the real two-process HIL run: ``mission --link can --sync realtime``.

The mission command starts the hub, the plant and the firmware processes; the firmware process hosts the
vehicle endpoint and sends to the test's own free UDP port on 127.0.0.1. The test checks the heartbeat, a
parameter set (echoed in PARAM_VALUE and seen in the firmware's telemetry, NAMED_VALUE_FLOAT PARAM_VER) and
that GLOBAL_POSITION_INT matches the run's ticks.csv tick by tick; it stops the mission process by PID.
"""
import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from hil_bridge.mavlink.geo import DEFAULT_HOME, FT  # noqa: E402
from hil_bridge.links.mavlink_link import free_udp_port  # noqa: E402

pytestmark = pytest.mark.process

NEW_LAMBDA = 2.5


def _wait(conn, types, cond=lambda m: True, timeout=10.0, sink=None):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        if sink is not None:
            sink(m)
        if m.get_type() in types and cond(m):
            return m
    return None


def test_gcs_against_realtime_two_process_can_run(tmp_path):
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    out = tmp_path / "run"
    env = dict(os.environ)
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        env.pop(key, None)
    proc = subprocess.Popen([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "can",
                             "--sync", "realtime", "--time-scale", "10", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--duration", "120", "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, env=env)
    gpos = []

    def sink(m):
        if m.get_type() == "GLOBAL_POSITION_INT":
            gpos.append((m.time_boot_ms, m.lat, m.lon, m.relative_alt))
    try:
        hb = _wait(gcs, ("HEARTBEAT",), lambda m: m.get_srcSystem() == 1, timeout=30.0, sink=sink)
        assert hb is not None, "no heartbeat from the firmware process"
        assert hb.type == mavutil.mavlink.MAV_TYPE_SUBMARINE and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        gcs.target_system, gcs.target_component = 1, 1
        # the mission is flown (arm + MISSION at tick 1): PX4 AUTO/MISSION, what a stock GCS shows as MISSION
        hb = _wait(gcs, ("HEARTBEAT",), lambda m: m.get_srcSystem() == 1 and mavutil.mode_string_v10(m) == "MISSION",
                   timeout=10.0, sink=sink)
        assert hb is not None and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        ver0 = _wait(gcs, ("NAMED_VALUE_FLOAT",), lambda m: m.name == "PARAM_VER", timeout=5.0, sink=sink)
        assert ver0 is not None
        gcs.mav.param_request_read_send(1, 1, b"CRS_LAMBDA", -1)
        pv = _wait(gcs, ("PARAM_VALUE",), lambda m: m.param_id == "CRS_LAMBDA", timeout=5.0, sink=sink)
        assert pv is not None and pv.param_value == pytest.approx(1.0)
        gcs.mav.param_set_send(1, 1, b"CRS_LAMBDA", NEW_LAMBDA, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        pv = _wait(gcs, ("PARAM_VALUE",), lambda m: m.param_id == "CRS_LAMBDA", timeout=5.0, sink=sink)
        assert pv is not None and pv.param_value == pytest.approx(NEW_LAMBDA)
        ver1 = _wait(gcs, ("NAMED_VALUE_FLOAT",), lambda m: m.name == "PARAM_VER" and m.value > ver0.value,
                     timeout=5.0, sink=sink)
        assert ver1 is not None, "parameter version did not change in the firmware's telemetry"
        # keep listening to the end of the run (bounded)
        t_end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < t_end:
            _wait(gcs, ("GLOBAL_POSITION_INT",), timeout=0.5, sink=sink)
        assert proc.poll() is not None, "mission did not finish in time"
        stdout = proc.stdout.read().decode()
        assert proc.returncode == 0, proc.stderr.read().decode()[-2000:]
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(5)
        gcs.close()
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["exit_status"] == 0 and summary["link"]["sync"] == "realtime"
    assert summary["link"]["gcs"]["url"] == f"udpout:127.0.0.1:{port}"
    st = summary["link"]["gcs"]["stats"]
    assert st["param_sets"] == 1 and st["param_refused"] == 0
    fres = json.loads((out / "firmware_result.json").read_text())
    assert fres["params"]["CRS_LAMBDA"] == NEW_LAMBDA
    # GLOBAL_POSITION_INT tracks the run's CSV: the firmware's position at the tick of time_boot_ms
    with open(out / "ticks.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    by_ms = {int(round(float(r["fw_t_s"]) * 1000)): r for r in rows}
    assert len(gpos) > 30          # 4 Hz for ~12 s of wall time
    d_xy, d_z, matched = [], [], 0
    for ms, lat, lon, rel in gpos:
        r = by_ms.get(ms)
        if r is None:
            continue
        matched += 1
        x, y = DEFAULT_HOME.int_to_ft(lat, lon)
        d_xy.append(max(abs(x - float(r["fw_x_ft"])), abs(y - float(r["fw_y_ft"]))))
        d_z.append(abs(-rel / 1000.0 / FT - float(r["fw_z_ft"])))
    assert matched >= 0.9 * len(gpos)
    assert max(d_xy) < 0.03, max(d_xy)          # degE7 rounding: <= 0.019 ft
    assert max(d_z) < 0.005, max(d_z)           # 1 mm
    # the vehicle moved, so this is not a comparison of constants
    xs = [float(by_ms[ms]["fw_x_ft"]) for ms, *_ in gpos if ms in by_ms]
    assert np.ptp(xs) > 20.0
