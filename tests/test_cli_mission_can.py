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
                        "--duration", "20", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["ticks"] == 201 and d["exit_status"] == 0
    assert d["link"]["nodes"]["plant"]["exit_status"] == 0
    assert sum(sum(v.values()) for v in d["link"]["rejected"].values()) == 0
    for name in ("can.log", "ticks.csv", "summary.json", "mission.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["ticks"] == 201
    # every logged frame decodes with the DBC
    dbc = os.path.join(os.path.dirname(__file__), "..", "hil_bridge", "can", "auv_hil.dbc")
    with open(out / "can.log", "rb") as fh:
        dec = subprocess.run([sys.executable, "-m", "cantools", "decode", dbc], stdin=fh, capture_output=True,
                             text=True, timeout=120)
    lines = [ln for ln in dec.stdout.splitlines() if ln.strip().startswith("(")]
    # every frame the plant saw (default frame set fd): per tick sync + 2 sensor + 1 actuator + 1 status frames,
    # theta (3) every 10th tick
    assert d["link"]["frame_set"] == "fd"
    assert dec.returncode == 0 and len(lines) == d["link"]["frames"]["frames"] >= 201 * 5 + 21 * 3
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
