"""``--link pil`` on the host build: the C firmware executable on its serial line, the plant node over SerialFrameBus.

- a short waypoint mission is bit-identical (plant state, sensors, applied actuators, every actuator / status /
  theta frame the firmware sent) to the same mission over CAN with the Python firmware node of the same target,
  and to the in-process run through QuantizedInprocLink of that target;
- a firmware killed or hung mid-run: one error line, a non-zero exit, the files kept, no process left;
- bad input: --mavlink with --link pil, or a target without a C build: one line, exit 2.
"""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hil_bridge.nodes.common import read_csv
from pil_helpers import firmware_frames

pytestmark = pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="the host build needs gcc")


@pytest.mark.slow
@pytest.mark.parametrize("target", ["c-f32", "c-fx32"])
def test_pil_host_mission_bit_identical_to_can_and_inproc(tmp_path, target):
    from hil_bridge.links.quantized import QuantizedInprocLink
    from hil_bridge.nodes.orchestrator import run_mission_nodes
    from hil_bridge.pil.run import run_mission_pil
    from hil_bridge.scenarios.config import MissionConfig
    from hil_bridge.scenarios.missions import run_mission

    d = 10.0
    pil = run_mission_pil(MissionConfig("waypoints", duration=d, target=target, link="pil", board="host"),
                          out_dir=str(tmp_path / "pil"), progress=False, plots=False)
    # (10 s is too short for the path to resolve: the verdict is the CAN run's, not completed, for that reason)
    assert pil["link"]["nodes"]["firmware"]["exit_status"] == 0 == pil["link"]["nodes"]["plant"]["exit_status"]
    assert pil["link"]["final_mode"] == "MISSION" and "path never resolved" in pil["reason"]
    # the path metrics come from the replay of the Python firmware, checked against the C firmware's actuators
    assert pil["replay"]["actuators_identical"] and "range_ft" in pil and "metrics_error" not in pil
    can_run = run_mission_nodes("waypoints", out_dir=str(tmp_path / "can"), link="can", target=target, duration=d,
                                can_frames="classic", progress=False, plots=False)
    assert can_run["link"]["nodes"]["firmware"]["exit_status"] == 0, can_run["reason"]
    _, p_pil = read_csv(tmp_path / "pil" / "plant_ticks.csv")
    _, p_can = read_csv(tmp_path / "can" / "plant_ticks.csv")
    assert p_pil.shape == p_can.shape == (101, p_can.shape[1])
    # tick, t, plant state, sensors, applied actuators, act_ok: bit for bit
    assert np.array_equal(p_pil[:, :34], p_can[:, :34])
    a, b = firmware_frames(tmp_path / "pil" / "can.log"), firmware_frames(tmp_path / "can" / "can.log")
    assert len(a) > 3 * 101 and a == b
    # the firmware's log as the plant received it: the CAN node's actuators after one trip over the wire
    from hil_bridge.can.codec import quantize, wire_real
    from firmware_py.targets.registry import get_target
    _, f_pil = read_csv(tmp_path / "pil" / "firmware_ticks.csv")
    _, f_can = read_csv(tmp_path / "can" / "firmware_ticks.csv")
    sent = np.array([quantize("actuator", a, tx_real=wire_real(get_target(target))) for a in f_can[:, 2:7]])
    assert np.array_equal(f_pil[:, 2:7], sent) and np.all(f_pil[:, 1] == 1.0)
    _, ref = run_mission("waypoints", duration=d, ts=0.1, target=target, link_obj=QuantizedInprocLink(target=target))
    # the replay check can fail: the other C target on the same sensors flies other actuators
    from hil_bridge.nodes.common import NodeConfig
    from hil_bridge.pil.run import replay
    other = "c-fx32" if target == "c-f32" else "c-f32"
    act_other, _ = replay(NodeConfig(MissionConfig("waypoints", duration=d, target=other, link="pil", board="host")),
                          p_pil[:, 14:28], np.ones(len(p_pil), bool))
    assert not np.array_equal(act_other, f_pil[:, 2:7])
    assert np.array_equal(ref.state, p_pil[:, 2:14])
    # the C firmware's own accounting: every frame accepted, every step counted
    fres = json.loads((tmp_path / "pil" / "firmware_result.json").read_text())
    assert fres["rx_counts"]["accepted"] == 101 * 9 + 1 and sum(
        v for k, v in fres["rx_counts"].items() if k != "accepted") == 0
    assert fres["budget"]["steps"] == 101


def _cli(*args):
    return subprocess.run([sys.executable, "-P", "-m", "hil_bridge.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_pil_refuses_gcs_and_targets_without_c(tmp_path):
    r = _cli("mission", "waypoints", "--link", "pil", "--target", "c-f32", "--mavlink", "udpout:127.0.0.1:14999",
             "--duration", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not supported with --link pil" in r.stderr
    r = _cli("mission", "waypoints", "--link", "pil", "--target", "f64", "--duration", "1", "--out", str(tmp_path))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "has no C build" in r.stderr, r.stderr


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:       # a zombie of a child that was reaped elsewhere is gone for us too
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("how", ["kill", "hang"])
def test_firmware_killed_or_hung_mid_run(tmp_path, how):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-P", "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "pil",
                             "--target", "c-f32", "--board", "host", "--duration", "60", "--out", str(out),
                             "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 90
        while time.monotonic() < t_end:
            try:
                pids = json.loads((out / "pids.json").read_text())
                if read_csv(out / "plant_ticks.csv")[1].shape[0] > 20:
                    break
            except (OSError, ValueError):
                pass
            time.sleep(0.1)
        else:
            pytest.fail("the PIL run did not reach tick 20")
        os.kill(pids["firmware"], signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    errors = [ln for ln in stderr.splitlines() if ln.startswith("hopfield-auv: error:")]
    assert len(errors) == 1 and "plant node:" in errors[0], stderr
    assert ("closed the serial line" if how == "kill" else "no complete actuator frames") in errors[0]
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert not summary["completed"] and 20 <= summary["ticks"] < 601
    rows = read_csv(out / "plant_ticks.csv")[1]
    assert rows.shape[0] == summary["ticks"]           # the files are kept to the last good tick
    assert not _alive(pids["firmware"]) and not _alive(pids["plant"])
