"""HIL over MAVLink between processes (``--link mavlink``): exactness, run directory, faults, ground-station flags.

The orchestrator starts the firmware and plant processes on a free UDP port of 127.0.0.1 and stops them by
PID (bounded waits); every run here has its ground-station endpoint off (``mavlink="none"``, the function's
default) or on a free port of the test's own.
"""
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from hil_bridge.mavlink.hil_link import QuantizedMavlinkLink  # noqa: E402
from hil_bridge.nodes.common import read_csv  # noqa: E402
from hil_bridge.nodes.orchestrator import load_run, run_mission_nodes  # noqa: E402
from hil_bridge.scenarios.missions import run_mission  # noqa: E402

pytestmark = pytest.mark.process
FAILSAFE = 3


def test_lockstep_over_mavlink_processes_reproduces_quantized_inprocess_bit_for_bit(tmp_path):
    out = str(tmp_path / "run")
    s = run_mission_nodes("waypoints", link="mavlink", duration=120.0, ts=0.1, out_dir=out, progress=False)
    ref_summary, ref = run_mission("waypoints", duration=120.0, ts=0.1, link_obj=QuantizedMavlinkLink(0.1))
    res, pres, fres = load_run(out)
    assert s["exit_status"] == 0, s["link"]["nodes"]
    assert res.ticks == ref.ticks == 1201 and res.link == "mavlink"
    for name in ("actuators", "state", "sensors", "applied", "telemetry"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
    assert res.fresh.all()
    for key in ("range_ft", "resolve_time_s", "depth_err_ft", "cross_track_ft", "theta_final", "faults"):
        assert s[key] == ref_summary[key], key
    # the unquantized in-process run differs: the reference had to be the quantizing twin
    _, raw = run_mission("waypoints", duration=120.0, ts=0.1)
    assert not np.array_equal(raw.state, res.state)
    link = s["link"]
    assert link["name"] == "mavlink" and link["rejected"] == {"firmware": {}, "plant": {}}
    by_type = link["messages"]["by_type"]
    assert by_type["HIL_STATE_QUATERNION"] == by_type["HIL_ACTUATOR_CONTROLS"] == 1201
    assert link["messages_per_s"] == pytest.approx(link["messages"]["messages"] / (1201 * 0.1))
    assert link["latency_ms"]["n"] == 1201 and link["missed_deadlines"] == 0 and link["ticks_per_s"] > 50
    assert link["gcs"] == {"url": None, "stats": None}
    for f in ("hil.tlog", "ticks.csv", "summary.json", "mission.png"):
        assert os.path.exists(os.path.join(out, f)), f
    assert not os.path.exists(os.path.join(out, "can.log"))
    # pymavlink reads the tlog back: every message, the stern rudder of each tick as the firmware sent it
    tlog = mavutil.mavlink_connection(os.path.join(out, "hil.tlog"), dialect="common")
    n, acts = 0, {}
    while True:
        m = tlog.recv_msg()
        if m is None:
            break
        n += 1
        if m.get_type() == "HIL_ACTUATOR_CONTROLS":
            acts[int(round(m.time_usec / 1e5))] = m.controls[0] * 0.6
    tlog.close()
    assert n == link["messages"]["messages"]
    assert sorted(acts) == list(range(1201))
    wire = np.float32(res.actuators[:, 0] / 0.6).astype(np.float64) * 0.6    # float32 controls in units of 0.6 rad
    np.testing.assert_array_equal(np.array([acts[k] for k in range(1201)]), wire)


def test_mission_command_link_mavlink_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "mavlink",
                        "--duration", "60", "--mavlink", "none", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    # 60 s: the shortest waypoint run whose path resolves, so the mission completes (exit 0)
    assert d["ticks"] == 601 and d["exit_status"] == 0 and d["completed"] is True and d["link"]["name"] == "mavlink"
    assert d["link"]["nodes"]["firmware"]["exit_status"] == 0
    for name in ("hil.tlog", "ticks.csv", "summary.json", "mission.png"):
        assert (out / name).stat().st_size > 0, name
    fres = json.loads((out / "firmware_result.json").read_text())
    assert fres["link"] == "mavlink" and fres["gcs"] is None


@pytest.mark.parametrize("inject,reason", [("stop-sensors:15", None), ("corrupt:15", "bad_data"),
                                           ("replay:15", "stale_tick")])
def test_sensor_faults_over_mavlink_failsafe_within_3_ticks(tmp_path, inject, reason):
    out = str(tmp_path / "run")
    s = run_mission_nodes("waypoints", link="mavlink", duration=2.5, out_dir=out, inject=[inject], progress=False,
                          plots=False, node_options={"sensor_wait_s": 0.1})
    link = s["link"]
    assert link["nodes"]["plant"]["exit_status"] == 0
    assert link["nodes"]["firmware"]["exit_status"] == 1 and link["final_mode"] == "FAILSAFE"
    cols, F = read_csv(os.path.join(out, "firmware_ticks.csv"))
    fw = {c: F[:, i] for i, c in enumerate(cols)}
    tick, mode, fresh = fw["tick"], fw["fw_mode"], fw["fresh"]
    assert np.all(fresh[tick < 15] == 1) and not np.any(fresh[tick >= 15])
    fs = tick[mode == FAILSAFE]
    assert fs[0] == 17 and np.all(mode[tick > 17] == FAILSAFE)      # the 3rd tick without sensors
    if reason:
        assert link["rejected"]["firmware"] == {reason: 26 - 15}
    else:
        assert link["rejected"]["firmware"] == {}
    fres = json.loads(open(os.path.join(out, "firmware_result.json")).read())
    assert fres["input_rejects"] == 0


def test_inprocess_mission_hosts_the_endpoint_and_none_turns_it_off(tmp_path):
    from hil_bridge.cli import main

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.settimeout(0.5)
    try:
        out = tmp_path / "a"
        # 20 s and 5 s are too short for the path to resolve: the mission exits 1 (not completed); what counts
        # here is the endpoint
        assert main(["mission", "waypoints", "--duration", "20", "--mavlink", f"udpout:127.0.0.1:{port}",
                     "--out", str(out)]) == 1
        s = json.loads((out / "summary.json").read_text())
        assert s["gcs"]["url"] == f"udpout:127.0.0.1:{port}" and s["gcs"]["stats"]["tx"] > 0
        mav = mavutil.mavlink.MAVLink(None)
        types = []
        while True:
            try:
                data = sock.recv(4096)
            except socket.timeout:
                break
            for m in mav.parse_buffer(data) or []:
                types.append((m.get_type(), getattr(m, "type", None)))
        assert ("HEARTBEAT", mavutil.mavlink.MAV_TYPE_SUBMARINE) in types
        assert len(types) == s["gcs"]["stats"]["tx"]
        # --mavlink none: no endpoint, nothing sent
        out = tmp_path / "b"
        assert main(["mission", "waypoints", "--duration", "5", "--mavlink", "none", "--out", str(out)]) == 1
        assert "gcs" not in json.loads((out / "summary.json").read_text())
        with pytest.raises(socket.timeout):
            sock.recv(4096)
    finally:
        sock.close()


@pytest.mark.parametrize("argv,word", [
    (["firmware", "--link", "mavlink", "--mavlink", "bogus"], "--mavlink"),
    (["firmware", "--home", "95,0"], "latitude"),
    (["mission", "waypoints", "--link", "mavlink", "--can-channel", "x"], "--can-channel"),
    (["plant", "--link", "mavlink", "--hil-port", "0"], "--hil-port"),
])
def test_bad_flags_are_one_line_exit_2(argv, word, capsys, tmp_path):
    from hil_bridge.cli import main

    key = tmp_path / "short.key"
    key.write_bytes(b"x" * 7)
    assert main(argv + (["--out", str(tmp_path)] if argv[0] != "mission" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hopfield-auv: error: ") and word in err[0], err
    assert main(["firmware", "--signing-key", str(key), "--out", str(tmp_path)]) == 2
    assert "32 bytes" in capsys.readouterr().err
