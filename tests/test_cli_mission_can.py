"""The README's main job, shortened: ``hopfield-auv mission waypoints --link can``."""
import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.process


def test_mission_over_can_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "can", "--mavlink", "none",
                        "--duration", "60", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    # 60 s: the shortest waypoint run whose path resolves (range < 5 ft at ~27 s, then < 10 ft for 20 s)
    assert d["ticks"] == 601 and d["exit_status"] == 0 and d["completed"] is True, d["reason"]
    assert d["link"]["nodes"]["plant"]["exit_status"] == 0
    assert sum(sum(v.values()) for v in d["link"]["rejected"].values()) == 0
    for name in ("can.log", "ticks.csv", "summary.json", "mission.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["ticks"] == 601
    # every logged frame decodes with the DBC
    dbc = os.path.join(os.path.dirname(__file__), "..", "hil_bridge", "can", "auv_hil.dbc")
    with open(out / "can.log", "rb") as fh:
        dec = subprocess.run([sys.executable, "-m", "cantools", "decode", dbc], stdin=fh, capture_output=True,
                             text=True, timeout=120)
    lines = [ln for ln in dec.stdout.splitlines() if ln.strip().startswith("(")]
    # every frame the plant saw (default frame set fd): per tick sync + 2 sensor + 1 actuator + 1 status frames,
    # theta (3) every 10th tick
    assert d["link"]["frame_set"] == "fd"
    assert dec.returncode == 0 and len(lines) == d["link"]["frames"]["frames"] >= 601 * 5 + 61 * 3
    assert "Unknown frame id" not in dec.stdout


def test_sync_flags_need_the_can_link():
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "schedule", "--sync", "realtime"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1


@pytest.mark.parametrize("flags", [["--can-frames", "fd"], ["--link", "mavlink", "--can-frames", "classic"],
                                   ["--link", "can", "--can-frames", "flexray"]])
def test_can_frames_needs_the_can_link_and_a_known_set(flags):
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", *flags],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--can-frames" in r.stderr


def test_mission_too_short_to_resolve_exits_1_with_the_reason(tmp_path):
    """20 s of waypoints: both nodes finish, the path cannot resolve; the mission says so and exits 1."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "can", "--mavlink",
                        "none", "--duration", "20", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines()[-1].startswith("hopfield-auv: error: mission over can not completed: the "
                                                        "path never resolved")
    d = json.loads((out / "summary.json").read_text())
    assert d["completed"] is False and d["exit_status"] == 1
    assert [v["exit_status"] for v in d["link"]["nodes"].values()] == [0, 0]
