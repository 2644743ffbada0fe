"""Ground-station monitor and CLI against the simulated vehicle (thread in this process, fresh UDP port).

The live monitor runs as a subprocess on a pseudo-terminal (headless, --plot writes a PNG, --log a tlog) and
must show the vehicle's live values; the CLI actions (params, set, upload/download, arm/mode) run in-process.
"""
import os
import pty
import select
import subprocess
import sys
import threading
import time

import pytest

from hil_bridge.cli import main
from hil_bridge.mavlink.sim_vehicle import SimVehicle

from test_mavlink_helpers import free_udp_port


@pytest.fixture
def sim(request):
    port = free_udp_port()
    auto = getattr(request, "param", False)
    s = SimVehicle(f"udpout:127.0.0.1:{port}", mission="waypoints", duration=600.0, time_scale=10.0,
                   auto_start=auto)
    s.port = port
    th = threading.Thread(target=s.run, daemon=True)
    th.start()
    yield s
    s.stop.set()
    th.join(10.0)
    s.close()
    assert not th.is_alive()


@pytest.mark.parametrize("sim", [True], indirect=True)     # armed and in MISSION from tick 1
def test_monitor_on_pty_shows_live_values(sim, tmp_path):
    png, tlog = tmp_path / "live.png", tmp_path / "run.tlog"
    master, slave = pty.openpty()
    env = dict(os.environ, MAVLINK20="1", MPLBACKEND="Agg")
    env.pop("DISPLAY", None)
    p = subprocess.Popen([sys.executable, "-m", "hil_bridge.cli", "gcs", "--connect", f"udpin:127.0.0.1:{sim.port}",
                          "--duration", "6", "--plot", str(png), "--log", str(tlog)],
                         stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    buf = b""
    t_end = time.monotonic() + 30
    try:
        while time.monotonic() < t_end:
            r, _, _ = select.select([master], [], [], 0.5)
            if r:
                try:
                    chunk = os.read(master, 65536)
                except OSError:
                    break
                if not chunk:
                    break
                buf += chunk
            elif p.poll() is not None:
                break
        rc = p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        os.close(master)
    text = buf.decode("utf-8", "replace")
    assert rc == 0, text[-2000:]
    frames = text.split("\x1b[H\x1b[2J")
    assert len(frames) >= 5, len(frames)              # refreshed in place, about twice a second
    last = frames[-1]
    assert "mode MISSION" in last and "ARMED" in last, last
    for word in ("depth", "theta course", "theta depth", "theta surge", "track err", "shaft", "mission item",
                 "signing rejects", "heartbeat"):
        assert word in last, (word, last)
    # the values move: the time shown differs between the first and last full frames
    times = [f.split("t ", 1)[1].split(" s", 1)[0] for f in frames if "\nt " in f or f.startswith("t ")]
    assert len(set(times)) >= 2, times
    assert png.exists() and png.stat().st_size > 5000
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(tlog))
    types = set()
    while True:
        m = log.recv_match()
        if m is None:
            break
        types.add(m.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT"} <= types


def test_gcs_cli_actions(sim, tmp_path, capsys):
    url = f"udpin:127.0.0.1:{sim.port}"
    assert main(["gcs", "--connect", url, "--params"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(sim.params.names()) and out[0].split()[0] == sim.params.names()[0]
    assert main(["gcs", "--connect", url, "--set", "DEP_LAMBDA=250", "--set", "CRS_LAMBDA=-3"]) == 1
    out = capsys.readouterr().out
    assert "DEP_LAMBDA = 250" in out and "CRS_LAMBDA = 1.0  REFUSED" in out and "outside" in out
    assert sim.params.get("DEP_LAMBDA") == 250.0 and sim.params.get("CRS_LAMBDA") == 1.0
    f = tmp_path / "down.waypoints"
    assert main(["gcs", "--connect", url, "--upload", "waypoints", "--download", str(f)]) == 0
    out = capsys.readouterr().out
    assert "upload 5 items: ACCEPTED" in out and "downloaded 5 items" in out
    from hil_bridge.mavlink.wpl import read_wpl
    assert [it.param1 for it in read_wpl(f)] == [0, 75, 105, 200, 250]
    f2 = tmp_path / "up.waypoints"
    f2.write_text(f.read_text())
    assert main(["gcs", "--connect", url, "--upload", str(f2), "--arm", "--mode", "MISSION"]) == 0
    out = capsys.readouterr().out
    assert "upload 5 items: ACCEPTED" in out and out.count("ACCEPTED") == 3
    time.sleep(0.3)
    assert sim.fw.mode == 2 and sim.fw.armed
    assert main(["gcs", "--connect", url, "--upload", "waypoints"]) == 1        # refused in MISSION
    assert "DENIED" in capsys.readouterr().out


def test_gcs_cli_bad_input(capsys, tmp_path):
    assert main(["gcs", "--set", "DEP_LAMBDA"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hopfield-auv: error: --set: expects NAME=VALUE") and err.count("\n") == 1
    assert main(["gcs", "--upload", str(tmp_path / "missing.txt")]) == 2
    assert main(["gcs", "--connect", "serial0", "--params"]) == 2
    assert main(["gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--params", "--timeout", "0.5"]) == 2
    assert "no vehicle heartbeat" in capsys.readouterr().err
