"""MAVProxy compatibility (skipped when MAVProxy is not installed; it is large and kept out of CI).

MAVProxy as the ground station: with ``set param_ftp 0`` it reads the parameters over the classic
protocol, and ``wp load`` uploads a QGC WPL 110 file written by :mod:`hil_bridge.mavlink.wpl`. It names
the modes (LOITER = STANDBY, MISSION), says no "fence breach", arms and starts the mission with
``long DO_SET_MODE 1 4 4`` (its ``mode MISSION`` fails inside pymavlink for PX4 autopilots, see
:mod:`hil_bridge.mavlink.modes`).
"""
import os
import shutil
import subprocess
import threading
import time

import pytest

MAVPROXY = shutil.which("mavproxy.py")
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy not installed (kept out of CI)")


def test_mavproxy_params_and_mission(tmp_path):
    from firmware_py import vehicle
    from hil_bridge.mavlink.geo import DEFAULT_HOME
    from hil_bridge.mavlink.items import store_to_items
    from hil_bridge.mavlink.sim_vehicle import SimVehicle
    from hil_bridge.mavlink.wpl import write_wpl

    from test_mavlink_helpers import free_udp_port

    port = free_udp_port()
    sim = SimVehicle(f"udpout:127.0.0.1:{port}", duration=600.0, time_scale=5.0)
    th = threading.Thread(target=sim.run, daemon=True)
    th.start()
    wp = tmp_path / "t45.waypoints"
    wps = list(vehicle.thesis_waypoints())
    wps[1] = vehicle.Waypoint(80.0, *wps[1][1:])
    write_wpl(wp, store_to_items(vehicle.MissionStore.waypoints(wps), DEFAULT_HOME))
    # --non-interactive stops MAVProxy reading stdin: keep the console, and turn MAVLink FTP off at start
    # (--cmd) so the parameters come over the classic protocol at once
    p = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--nowait", "--cmd", "set param_ftp 0"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         cwd=tmp_path, env=dict(os.environ, MAVLINK20="1"))

    def say(line):
        p.stdin.write(line + "\n")
        p.stdin.flush()
    try:
        time.sleep(4.0)
        say("wp load " + str(wp))            # one command at a time: a download during an upload aborts it
        t_end = time.monotonic() + 40
        while time.monotonic() < t_end and sim.endpoint.counts["missions_uploaded"] == 0:
            time.sleep(0.2)
        time.sleep(1.0)
        say("wp list")
        time.sleep(3.0)
        say("param show PF_KPSI")
        time.sleep(2.0)
        say("arm throttle")
        time.sleep(1.5)
        say("long DO_SET_MODE 1 4 4")
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and sim.fw.mode != vehicle.Mode.MISSION:
            time.sleep(0.2)
        time.sleep(1.5)
    finally:
        p.terminate()
        try:
            out = p.communicate(timeout=10)[0]
        except subprocess.TimeoutExpired:
            p.kill()
            out = p.communicate(timeout=5)[0]
        sim.stop.set()
        th.join(10)
        sim.close()
    assert sim.endpoint.counts["missions_uploaded"] == 1, out[-3000:]
    assert [w.t_s for w in sim.mission.items] == [0, 80, 105, 200, 250]
    assert "PF_KPSI" in out, out[-3000:]
    from firmware_py.params import PARAMS
    assert f"Received {len(PARAMS)} parameters" in out, out[-3000:]
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in out
    assert "Mode LOITER" in out and "Mode MISSION" in out, out[-3000:]
    assert "fence breach" not in out
    assert sim.fw.mode == vehicle.Mode.MISSION
