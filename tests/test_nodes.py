"""HIL over CAN between processes: exactness vs in-process, faults on purpose, fuzz into a running node.

Every test starts its own hub (127.0.0.1, free port) or lets the orchestrator start one; every child is
stopped by PID with a bounded lifetime (the orchestrator bounds every wait and kills in ``finally``).
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import can
import numpy as np
import pytest

from hil_bridge.can.codec import GROUP_FIELDS, Transmitter, group_layouts
from hil_bridge.can.e2e import e2e_crc
from hil_bridge.can.hub import RemoteHub
from hil_bridge.links import QuantizedInprocLink
from hil_bridge.nodes.common import read_csv
from hil_bridge.nodes.orchestrator import load_run, node_command, run_mission_can
from hil_bridge.nodes.common import NodeConfig
from hil_bridge.scenarios.missions import run_mission

FAILSAFE = 3
DEFAULT_FRAMES = NodeConfig().can_frames     # the nodes' default frame set (fd)


def _first_id(group, frames=DEFAULT_FRAMES):
    """Frame ID of the group's first frame in a frame set (ACT_RUDDER / ACT_ALL, SENS_UV / SENS_MOTION ...)."""
    return group_layouts(group, frames=frames)[0].frame_id


def _n_frames(group, frames=DEFAULT_FRAMES):
    return len(group_layouts(group, frames=frames))


@pytest.fixture(autouse=True)
def _clean_can_env(monkeypatch):
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)


def _log_ticks(path):
    """{frame id: [tick12 of each logged frame]} from a candump log (parsed by python-can)."""
    out = {}
    with can.LogReader(path) as reader:
        for m in reader:
            out.setdefault(m.arbitration_id, []).append((m.data[1] >> 4) | (m.data[2] << 4))
    return out


def _fw_csv(out):
    cols, F = read_csv(os.path.join(out, "firmware_ticks.csv"))
    return {c: F[:, i] for i, c in enumerate(cols)}


def _assert_failsafe_within_3(out, first_bad_tick):
    fw = _fw_csv(out)
    ticks, mode, fresh = fw["tick"], fw["fw_mode"], fw["fresh"]
    assert np.all(fresh[ticks < first_bad_tick] == 1)
    assert fresh[ticks == first_bad_tick][0] == 0
    fs = ticks[mode == FAILSAFE]
    assert len(fs) and fs[0] - first_bad_tick <= 2  # 3rd tick without sensors (tick N, N+1, N+2)
    assert np.all(mode[ticks > fs[0]] == FAILSAFE)
    return int(fs[0] - first_bad_tick) + 1


# ---------------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("frames", ["classic", "fd"])
def test_lockstep_over_hub_reproduces_inprocess_waypoint_mission_bit_for_bit(tmp_path, frames):
    out = str(tmp_path / "run")
    s = run_mission_can("waypoints", duration=300.0, ts=0.1, out_dir=out, progress=False, can_frames=frames)
    ref_summary, ref = run_mission("waypoints", duration=300.0, ts=0.1, link_obj=QuantizedInprocLink())
    res, pres, fres = load_run(out)
    assert s["exit_status"] == 0, s["link"]["nodes"]
    assert res.ticks == ref.ticks == 3001
    assert np.array_equal(res.actuators, ref.actuators)
    assert np.array_equal(res.state, ref.state)          # positions and the whole plant state
    assert np.array_equal(res.applied, ref.applied)
    assert np.array_equal(res.telemetry, ref.telemetry)
    assert res.fresh.all()
    # the same metric code gives the same mission JSON
    for key in ("range_ft", "resolve_time_s", "depth_err_ft", "cross_track_ft", "theta_final", "faults"):
        assert s[key] == ref_summary[key], key
    link = s["link"]
    assert link["rejected"] == {"firmware": {}, "plant": {}}
    # theta every 1000 ms of mission time (10 ticks), status every 100 ms (every tick)
    n_theta = 3 * len(range(0, 3001, 10))
    assert link["frame_set"] == frames
    if frames == "classic":
        assert link["frames"]["fd_frames"] == n_theta
    else:   # + SENS_MOTION, SENS_POSE, ACT_ALL and FW_STATE every tick, and the firmware's hello frames before tick 0
        assert link["frames"]["fd_frames"] >= n_theta + 4 * 3001
        assert link["frames"]["classic_frames"] == 3001 + 1       # HIL_SYNC per tick + the stop
    assert 0 < link["bus_load"]["classic_equiv_frames_per_s"] < link["bus_load"]["classic_limit_frames_per_s"]
    assert link["ticks_per_s"] > 50
    for f in ("can.log", "ticks.csv", "summary.json", "mission.png"):
        assert os.path.exists(os.path.join(out, f)), f
    # python -m cantools decode reads every frame of the log
    n_lines = sum(1 for _ in open(os.path.join(out, "can.log")))
    dec = subprocess.run([sys.executable, "-m", "cantools", "decode", "hil_bridge/can/auv_hil.dbc"],
                         stdin=open(os.path.join(out, "can.log")), capture_output=True, text=True, timeout=120,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert dec.returncode == 0
    assert dec.stdout.count(" ::\n") == n_lines == link["frames"]["frames"]
    assert "Unknown" not in dec.stdout


@pytest.mark.parametrize("frames", ["fd", "classic"])
@pytest.mark.parametrize("inject,reason", [("stop-sensors:15", None), ("corrupt:15", "bad_crc"),
                                           ("replay:15", "stale_tick")])
def test_sensor_faults_failsafe_within_3_ticks(tmp_path, inject, reason, frames):
    out = str(tmp_path / "run")
    s = run_mission_can("waypoints", duration=2.5, out_dir=out, inject=[inject], progress=False, plots=False,
                        node_options={"sensor_wait_s": 0.1}, can_frames=frames)
    link = s["link"]
    # the plant finished its ticks; the firmware ends in FAILSAFE: mission not completed, firmware status 1; the
    # run is a fault test that went as injected (every node ended with its reason), so the run's status is 0
    assert link["nodes"]["plant"]["exit_status"] == 0
    assert link["nodes"]["firmware"]["exit_status"] == 1
    assert "FAILSAFE" in link["nodes"]["firmware"]["reason"]
    assert s["completed"] is False and "FAILSAFE" in s["reason"] and s["reason"].startswith("firmware node: ")
    assert s["injected_fault_test"] is True and s["exit_status"] == 0 and link["final_mode"] == "FAILSAFE"
    assert _assert_failsafe_within_3(out, 15) == 3
    pres = json.load(open(os.path.join(out, "plant_result.json")))
    fres = json.load(open(os.path.join(out, "firmware_result.json")))
    kind = inject.split(":")[0]
    assert pres["injected"][kind] == 26 - 15
    if reason:
        n_sens = _n_frames("sensor", frames)     # every sensor frame of the ticks 15..25
        assert fres["rx_counts"][reason] == n_sens * (26 - 15)
        assert link["rejected"]["firmware"] == {reason: n_sens * (26 - 15)}
    else:
        assert link["rejected"]["firmware"] == {}
    assert fres["input_rejects"] == 0  # nothing bad reached the step
    ticks = _log_ticks(os.path.join(out, "can.log"))
    act_id = _first_id("actuator", frames)
    assert max(ticks[act_id]) == 25 and max(ticks[128]) == 26  # actuators to the last tick, then the stop


def test_plant_dies_at_tick_n(tmp_path):
    out = str(tmp_path / "run")
    s = run_mission_can("waypoints", duration=10.0, out_dir=out, inject=["die:20"], progress=False, plots=False)
    link = s["link"]
    assert link["nodes"]["plant"]["exit_status"] == -signal.SIGKILL
    assert link["nodes"]["firmware"]["exit_status"] == 1
    assert link["nodes"]["firmware"]["reason"].startswith("plant lost: no frame from the plant for ")
    assert "FAILSAFE" in link["nodes"]["firmware"]["reason"]
    assert _assert_failsafe_within_3(out, 20) == 3
    _, P = read_csv(os.path.join(out, "plant_ticks.csv"))
    assert P[-1, 0] == 19                      # plant CSV complete up to the tick before it died
    ticks = _log_ticks(os.path.join(out, "can.log"))
    assert max(ticks[_first_id("actuator")]) == 19 and max(ticks[_first_id("sensor")]) == 19
    assert s["ticks"] == 20 and s["completed"] is False and "plant node: killed by SIGKILL" in s["reason"]
    assert s["injected_fault_test"] is True and s["exit_status"] == 0      # die:20 is what was asked for


def _run_in_thread(kw):
    box = {}

    def target():
        try:
            box["summary"] = run_mission_can(**kw)
        except Exception as exc:  # pragma: no cover - surfaced by the assertion below
            box["error"] = exc
    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th, box


def _wait_rows(path, rows, timeout_s=60.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            with open(path, "rb") as fh:
                if fh.read().count(b"\n") > rows:
                    return True
        except OSError:
            pass
        time.sleep(0.02)
    return False


def test_kill_plant_by_pid(tmp_path):
    out = str(tmp_path / "run")
    th, box = _run_in_thread(dict(mission="waypoints", duration=600.0, out_dir=out, progress=False, plots=False,
                                  timeout_s=90.0))
    assert _wait_rows(os.path.join(out, "plant_ticks.csv"), 40)
    pid = json.load(open(os.path.join(out, "pids.json")))["plant"]
    os.kill(pid, signal.SIGKILL)
    th.join(60)
    assert not th.is_alive() and "summary" in box, box.get("error")
    link = box["summary"]["link"]
    assert link["nodes"]["plant"]["exit_status"] == -signal.SIGKILL
    assert link["nodes"]["firmware"]["exit_status"] == 1 and "plant lost" in link["nodes"]["firmware"]["reason"]
    assert box["summary"]["exit_status"] == 1 and box["summary"]["completed"] is False
    assert box["summary"]["reason"].startswith("plant node: killed by SIGKILL; firmware node: plant lost")
    fw = _fw_csv(out)
    first_bad = int(fw["tick"][fw["fresh"] == 0][0])
    assert _assert_failsafe_within_3(out, first_bad) == 3
    _, P = read_csv(os.path.join(out, "plant_ticks.csv"))
    # the plant CSV holds every tick the firmware answered with fresh sensors, at most one behind; the row of
    # tick k - 1 is written just after tick k's sensors are sent (off the lockstep's critical path), so a kill
    # landing between the two (seen on a loaded machine) leaves the last row two behind
    assert first_bad - 3 <= P[-1, 0] <= first_bad - 1
    ticks = _log_ticks(os.path.join(out, "can.log"))
    assert max(ticks[_first_id("actuator")]) >= P[-1, 0]


def test_kill_hub_by_pid(tmp_path):
    out = str(tmp_path / "run")
    with RemoteHub(max_lifetime_s=120.0) as hub:
        th, box = _run_in_thread(dict(mission="waypoints", duration=600.0, out_dir=out, progress=False,
                                      plots=False, can_interface="remote", can_channel=hub.url, timeout_s=90.0))
        assert _wait_rows(os.path.join(out, "plant_ticks.csv"), 40)
        hub.process.kill()  # SIGKILL by PID
        hub.process.wait(10)
        th.join(60)
    assert not th.is_alive() and "summary" in box, box.get("error")
    link = box["summary"]["link"]
    for node in ("plant", "firmware"):
        assert link["nodes"][node]["exit_status"] == 1, link["nodes"]
        reason = link["nodes"][node]["reason"]
        assert "bus" in reason and "\n" not in reason
    fw = _fw_csv(out)
    first_bad = int(fw["tick"][fw["fresh"] == 0][0])
    assert _assert_failsafe_within_3(out, first_bad) == 3
    _, P = read_csv(os.path.join(out, "plant_ticks.csv"))
    assert first_bad - 2 <= P[-1, 0] <= first_bad
    ticks = _log_ticks(os.path.join(out, "can.log"))
    # log complete up to the fault: every frame up to the last finished tick, at most the tick in progress
    last = int(P[-1, 0])
    act = ticks[_first_id("actuator")]
    assert max(act) in (last, last + 1) and max(ticks[128]) in (last, last + 1)
    assert sorted(set(act)) == list(range(max(act) + 1))


def test_realtime_short_run_reports_latency_jitter_and_deadlines(tmp_path):
    out = str(tmp_path / "run")
    s = run_mission_can("waypoints", duration=4.0, ts=0.02, sync="realtime", out_dir=out, progress=False,
                        plots=False)
    link = s["link"]
    # both nodes ran the 4 s to the end; 4 s cannot resolve the path (it needs 20 s within 10 ft): not completed
    assert [v["exit_status"] for v in link["nodes"].values()] == [0, 0], link["nodes"]
    assert s["completed"] is False and s["reason"].startswith("the path never resolved") and s["exit_status"] == 1
    assert link["latency_ms"]["n"] + link["missed_deadlines"] == 201
    assert 0 < link["latency_ms"]["p50_ms"] <= link["latency_ms"]["p99_ms"] < 20.0  # one period
    assert link["jitter"]["start_lag"]["n"] == 201
    assert link["ticks_per_s"] is None
    # sync + sensor + actuator frames every tick at 50 Hz, status every 5th tick, theta (3) once a second
    per_tick = 1 + _n_frames("sensor") + _n_frames("actuator")
    assert link["frame_set"] == DEFAULT_FRAMES
    assert 50 * per_tick <= link["bus_load"]["frames_per_s"] <= 50 * per_tick + 10 * _n_frames("status") + 3 + 10
    assert link["tasks"]["control"]["rate_hz"] == 50.0 and link["tasks"]["telemetry"]["rate_hz"] == 10.0
    res, _, _ = load_run(out)
    assert res.ticks == 201 and np.all(np.isfinite(res.actuators))


def _fuzz_frames(seed=2024, frame_set="fd"):
    """100 000 frames that the firmware node (on ``frame_set``) must reject, with the reason each one must get."""
    rng = np.random.default_rng(seed)
    lays = {lay.frame_id: lay for g in ("sync", "sensor") for lay in group_layouts(g, frames=frame_set)}
    fw_ids = list(lays)
    other = np.setdiff1d(np.arange(0x800), fw_ids)  # includes the actuator/status/theta IDs and the other set's
    frames, expect = [], {"unknown_id": 0, "bad_length": 0, "bad_crc": 0, "bad_frame": 0}
    fd_len = [12, 16, 20, 24, 32, 48, 64]
    for i in range(30_000):  # unknown IDs: standard and extended, any length
        ext = i % 4 == 0
        fd = i % 3 == 0
        ln = int(rng.choice(fd_len)) if fd else int(rng.integers(0, 9))
        aid = int(rng.integers(0, 1 << 29)) if ext else int(rng.choice(other))
        frames.append(can.Message(arbitration_id=aid, is_extended_id=ext, is_fd=fd, data=rng.bytes(ln),
                                  check=False))
    expect["unknown_id"] += 30_000
    for i in range(20_000):  # firmware IDs, wrong length (classic or FD lengths other than the frame's own)
        aid = int(rng.choice(fw_ids))
        wrong = [n for n in (list(range(0, 9)) + fd_len) if n != lays[aid].length]
        ln = int(rng.choice(wrong))
        frames.append(can.Message(arbitration_id=aid, is_extended_id=False, is_fd=ln > 8, data=rng.bytes(ln),
                                  check=False))
    expect["bad_length"] += 20_000
    txs = [Transmitter("sync", frames=frame_set), Transmitter("sensor", frames=frame_set)]
    for i in range(30_000):  # genuine frames with 1-bit, 2-bit or one-byte errors: CRC-8 detects all
        tx = txs[i % 2]
        vec = rng.uniform(-1, 1, len(GROUP_FIELDS[tx.group]))
        msgs = tx.encode(vec, int(rng.integers(0, 1 << 20)))
        m = msgs[int(rng.integers(0, len(msgs)))]
        d = bytearray(m.data)
        nbits = 8 * len(d)
        kind = i % 3
        if kind == 0:
            b = int(rng.integers(0, nbits))
            d[b // 8] ^= 1 << (b % 8)
        elif kind == 1:
            b1, b2 = rng.choice(nbits, 2, replace=False)
            d[b1 // 8] ^= 1 << (b1 % 8)
            d[b2 // 8] ^= 1 << (b2 % 8)
        else:
            d[int(rng.integers(0, len(d)))] ^= int(rng.integers(1, 256))
        frames.append(can.Message(arbitration_id=m.arbitration_id, is_extended_id=False, is_fd=m.is_fd, data=d,
                                  check=False))
    for i in range(19_000):  # random payloads on firmware IDs with a wrong CRC byte
        aid = int(rng.choice(fw_ids))
        lay = lays[aid]
        d = bytearray(rng.bytes(lay.length))
        good = e2e_crc(lay.data_id, d)
        d[0] = (good + 1 + int(rng.integers(0, 255))) & 0xFF
        frames.append(can.Message(arbitration_id=aid, is_extended_id=False, is_fd=lay.is_fd, data=d, check=False))
    expect["bad_crc"] += 49_000
    for i in range(1_000):  # remote frames on firmware IDs
        frames.append(can.Message(arbitration_id=int(rng.choice(fw_ids)), is_extended_id=False,
                                  is_remote_frame=True, dlc=8, check=False))
    expect["bad_frame"] += 1_000
    order = rng.permutation(len(frames))
    return [frames[i] for i in order], expect


@pytest.mark.slow
def test_fuzz_100k_frames_into_running_firmware_node(tmp_path):
    # 40 s of realtime: the fuzz goes out in ~10 s, but the hub relays each sender on its own thread, so under load
    # its reader of the fuzz connection falls behind (measured: 13 % of the fuzz still unrelayed when the plant
    # stopped a 20 s run, on a machine at load ~5); frames it relays after the plant's stop never reach the
    # firmware. 30 s of slack lets a hub at a third of its unloaded rate catch up.
    cfg = NodeConfig(mission="waypoints", ts=0.1, duration=40.0, sync="realtime", out_dir=str(tmp_path / "run"),
                     models="thesis")
    frames, expect = _fuzz_frames(frame_set=cfg.can_frames)     # the nodes' default set (fd)
    assert len(frames) == 100_000 and sum(expect.values()) == 100_000
    out = cfg.out_dir
    os.makedirs(out)
    procs = []
    with RemoteHub(max_lifetime_s=180.0) as hub:
        env = dict(os.environ, **hub.bus_config().env())
        fuzz_bus = None
        try:
            for node in ("firmware", "plant"):
                procs.append(subprocess.Popen(node_command(node, cfg), env=env, stdin=subprocess.DEVNULL,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
            assert _wait_rows(os.path.join(out, "firmware_ticks.csv"), 5)
            fuzz_bus = hub.bus_config().open()
            t0 = time.monotonic()
            for i in range(0, len(frames), 250):   # about 10 k frames/s: the hub keeps up
                for m in frames[i:i + 250]:
                    fuzz_bus.send(m)
                time.sleep(max(0.0, t0 + (i + 250) / 10_000 - time.monotonic()))
            fuzz_done = time.monotonic() - t0
            codes = [p.wait(90) for p in procs]
        finally:
            if fuzz_bus is not None:
                fuzz_bus.shutdown()
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait(10)
    fres = json.load(open(os.path.join(out, "firmware_result.json")))
    pres = json.load(open(os.path.join(out, "plant_result.json")))
    assert codes == [0, 0], (fres["reason"], pres["reason"])
    assert fuzz_done < 15.0  # all fuzz frames went out while the firmware was running
    counts = fres["rx_counts"]
    # every fuzz frame counted under its reason (exactly); nothing else rejected, except that in realtime
    # on a loaded machine a genuine plant frame can come late: it is then a stale tick, and the next
    # on-time frame of that ID a skipped counter (one late tick costs two); both are the plant's frames
    late = counts["stale_tick"] + counts["skipped_counter"]
    assert {k: v for k, v in counts.items() if k not in ("accepted", "stale_tick", "skipped_counter")} == dict(
        expect, out_of_range=0, repeated_counter=0, conflict=0, session=0, auth=0)
    assert counts["stale_tick"] <= 50 and counts["skipped_counter"] <= counts["stale_tick"] + 9
    # none used: the firmware accepted only the plant's frames (all of them but the late ones)
    assert counts["accepted"] + late == pres["sent"]["sync"] + pres["sent"]["sensor"]
    assert fres["input_rejects"] == 0 and fres["final_mode"] == "MISSION"
    fresh = _fw_csv(out)["fresh"]
    assert np.sum(fresh == 0) <= counts["stale_tick"]
