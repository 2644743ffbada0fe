"""A truthful bench (issue #12, item 4): nodes that notice a dead or stopped peer, honest exit statuses.

Every test that starts processes lets the orchestrator start the hub (127.0.0.1, a free port) or starts its
own, stops every child it started by PID in ``finally`` and bounds every wait in wall-clock time. The
bounds are generous on purpose (this machine has 2 cores shared with other jobs): a survivor must end
within its own bound (plant realtime: max(1 s, 10 periods); plant lockstep: the 2 s actuator bound;
firmware: ``--plant-lost`` 3 s) plus ``MARGIN_S`` for start-up of its last tick, files and scheduling.
"""
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hil_bridge.nodes.common import CsvTicks, NodeConfig, read_csv
from hil_bridge.nodes.orchestrator import node_command, run_mission_can, run_mission_nodes

from test_nodes import _wait_rows

#: slack on top of a node's own silence bound: its last wait, result JSON, exit, the orchestrator's 0.1 s poll
MARGIN_S = 8.0
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def _clean_can_env(monkeypatch):
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)


def _run_in_thread(fn, **kw):
    box = {}

    def target():
        try:
            box["summary"] = fn(**kw)
        except BaseException as exc:  # pragma: no cover - surfaced by the assertions
            box["error"] = exc
    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th, box


def _wait_file(path, timeout_s):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if os.path.exists(path):
            return True
        time.sleep(0.02)
    return False


def _pids(out):
    assert _wait_file(os.path.join(out, "pids.json"), 30.0)
    return json.load(open(os.path.join(out, "pids.json")))


def _csv_complete_up_to_the_fault(path):
    """The CSV reads back: every row complete, ticks 0..last without a gap; returns the last tick."""
    raw = open(path, "rb").read()
    assert raw.endswith(b"\n"), "the last row is cut"
    cols, rows = read_csv(path)
    assert len(rows) == raw.count(b"\n") - 1          # no row dropped by read_csv (none cut, none short)
    assert np.array_equal(rows[:, 0], np.arange(len(rows)))
    return int(rows[-1, 0])


# --------------------------------------------------------------------------------------------------------
# the survivor of a killed or stopped peer ends with a reason and status 1 within its bound

@pytest.mark.slow
@pytest.mark.parametrize("sync", ["realtime", "lockstep"])
@pytest.mark.parametrize("victim", ["firmware", "plant"])
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGSTOP"])
def test_survivor_of_a_killed_or_stopped_peer_ends_with_a_reason_within_its_bound(tmp_path, sync, victim, sig):
    _survivor_case(tmp_path, "can", sync, victim, sig)


@pytest.mark.slow
@pytest.mark.parametrize("sync,victim,sig", [("realtime", "firmware", "SIGSTOP"), ("realtime", "plant", "SIGKILL"),
                                             ("lockstep", "firmware", "SIGKILL"), ("lockstep", "plant", "SIGSTOP")])
def test_survivor_over_mavlink_ends_with_a_reason_within_its_bound(tmp_path, sync, victim, sig):
    _survivor_case(tmp_path, "mavlink", sync, victim, sig)


def _survivor_case(tmp_path, link, sync, victim, sig):
    out = str(tmp_path / "run")
    # realtime at 5x (20 ms ticks): 600 s of mission would be 120 s of wall time, far beyond every bound below
    kw = dict(mission="waypoints", link=link, duration=600.0, ts=0.1, sync=sync, time_scale=5.0, out_dir=out,
              progress=False, plots=False, timeout_s=150.0)
    # the survivor's bound: plant realtime max(1 s, 10 periods of 20 ms) = 1 s, plant lockstep the 2 s actuator
    # bound, firmware --plant-lost 3 s (NodeConfig.firmware_lost_bound_s / plant_lost_s)
    bound_s = {("firmware", "realtime"): 1.0, ("firmware", "lockstep"): 2.0}.get((victim, sync), 3.0)
    survivor = "plant" if victim == "firmware" else "firmware"
    th, box = _run_in_thread(run_mission_nodes, **kw)
    pid = None
    try:
        assert _wait_rows(os.path.join(out, "plant_ticks.csv"), 40)
        pid = _pids(out)[victim]
        t_sig = time.monotonic()
        os.kill(pid, getattr(signal, sig))
        assert _wait_file(os.path.join(out, f"{survivor}_result.json"), bound_s + MARGIN_S), \
            f"the {survivor} did not end within {bound_s} + {MARGIN_S} s of the {sig} of the {victim}"
        t_end = time.monotonic() - t_sig
    finally:
        if pid is not None and sig == "SIGSTOP":
            os.kill(pid, signal.SIGKILL)       # the stopped node: ended by PID (SIGKILL works on a stopped one)
        th.join(60)
    assert not th.is_alive() and "summary" in box, box.get("error")
    s = box["summary"]
    res = json.load(open(os.path.join(out, f"{survivor}_result.json")))
    assert res["exit_status"] == 1, res["reason"]
    want = "firmware lost" if survivor == "plant" else "plant lost"
    if survivor == "plant" and sync == "lockstep":
        want = "no complete actuator frames"
    assert want in res["reason"] and "\n" not in res["reason"]
    assert t_end >= 0.5 * bound_s           # it waited for its bound, not for a random event
    # the mission's verdict: not completed, exit 1, the nodes' own reasons in one line
    assert s["completed"] is False and s["exit_status"] == 1 and "\n" not in s["reason"]
    assert f"{survivor} node: " in s["reason"] and f"{victim} node: killed by SIGKILL" in s["reason"]
    # logs readable up to the fault: both CSVs complete row by row, the survivor's past the victim's end
    last = {node: _csv_complete_up_to_the_fault(os.path.join(out, f"{node}_ticks.csv"))
            for node in ("plant", "firmware")}
    assert last["plant"] >= 39 and last["firmware"] >= 38       # the kill came after 40 plant rows


# --------------------------------------------------------------------------------------------------------
# the firmware holds FAILSAFE through a silent plant and recovers when it comes back

@pytest.mark.parametrize("resume", [1, 0])
def test_firmware_holds_failsafe_through_a_stopped_plant_and_recovers(tmp_path, resume):
    out = str(tmp_path / "run")
    # realtime 5x, 12 s of mission (2.4 s of wall time after start): the plant stopped 1 s (50 ticks) at tick 40
    th, box = _run_in_thread(run_mission_can, mission="waypoints", duration=12.0, ts=0.1, sync="realtime",
                             time_scale=5.0, out_dir=out, progress=False, plots=False, timeout_s=90.0,
                             params={"WD_RESUME": float(resume)})
    pid = None
    try:
        assert _wait_rows(os.path.join(out, "plant_ticks.csv"), 40)
        pid = _pids(out)["plant"]
        os.kill(pid, signal.SIGSTOP)
        time.sleep(1.0)
        os.kill(pid, signal.SIGCONT)
        pid = None
    finally:
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        th.join(60)
    assert not th.is_alive() and "summary" in box, box.get("error")
    s = box["summary"]
    fres = json.load(open(os.path.join(out, "firmware_result.json")))
    pres = json.load(open(os.path.join(out, "plant_result.json")))
    assert pres["exit_status"] == 0, pres["reason"]
    assert fres["ticks_done"] >= 121 - 1, fres["reason"]   # it flew on to the end (the last tick may be skipped)
    assert fres["failsafe_tick"] is not None and fres["failsafe_recoveries"] >= 1, fres["reason"]
    assert 0.5 < fres["max_plant_silence_s"] < fres["plant_lost_s"]
    if resume:
        assert fres["exit_status"] == 0 and fres["final_mode"] == "MISSION", fres["reason"]
    else:
        # FAILSAFE -> STANDBY: the mission was not flown to its end; the node and the mission say so
        assert fres["exit_status"] == 1 and fres["final_mode"] == "STANDBY"
        assert "STANDBY" in fres["reason"]
        assert s["completed"] is False and s["exit_status"] == 1 and "STANDBY" in s["reason"]


# --------------------------------------------------------------------------------------------------------
# realtime at 10x beside two CPU-bound processes completes the 300 s waypoint mission

@pytest.mark.slow
def test_realtime_10x_waypoint_mission_completes_beside_two_busy_processes(tmp_path):
    out = str(tmp_path / "run")
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        s = run_mission_can("waypoints", duration=300.0, ts=0.1, sync="realtime", time_scale=10.0, out_dir=out,
                            progress=False, plots=False, timeout_s=240.0)
    finally:
        for p in hogs:
            p.kill()
            p.wait(10)
    link = s["link"]
    print(json.dumps({"missed_deadlines": link["missed_deadlines"], "latency_ms": link["latency_ms"],
                      "unfresh": link["firmware_unfresh_ticks"], "reason": s["reason"]}))
    assert s["completed"] is True and s["exit_status"] == 0, (s["reason"], link["nodes"])
    assert s["ticks"] == 3001 and link["latency_ms"]["n"] + link["missed_deadlines"] == 3001
    # no bound on missed deadlines: measured on this machine (load average ~6 from other jobs + the two hogs)
    # 1605 of 3001 missed (the plant's own start lag p99 183 ms), 153 ticks without fresh sensors, none 3 in a
    # row; the longest silence either node saw was 0.06 s against its 1 s / 3 s bound. What must hold is that
    # no node took the load for a lost peer and the vehicle flew the mission to the end.
    for node in ("plant", "firmware"):
        res = json.load(open(os.path.join(out, f"{node}_result.json")))
        silence = res["max_firmware_silence_s" if node == "plant" else "max_plant_silence_s"]
        assert silence < (res["firmware_lost_s"] if node == "plant" else res["plant_lost_s"])


# --------------------------------------------------------------------------------------------------------
# errors a user meets: one line, the failing node's own reason, non-zero status, no traceback

def _free_tcp_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _mission(args, out, timeout_s=90):
    return subprocess.run([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--duration", "5",
                           "--out", str(out), "--json", *args], capture_output=True, text=True, timeout=timeout_s,
                          cwd=REPO)


@pytest.mark.parametrize("args,code,words", [
    (["--link", "can", "--can-interface", "virtual", "--mavlink", "none"], 2, ["virtual", "one process"]),
    (["--link", "can", "--can-interface", "socketcan", "--mavlink", "none"], 2, ["socketcan", "SocketCAN"]),
    (["--link", "can", "--can-interface", "remote", "--can-channel", "ws://127.0.0.1:{port}/", "--mavlink", "none"],
     2, ["firmware node: ", "plant node: ", "cannot open CAN bus remote"]),
])
def test_mission_bus_errors_are_one_line_with_the_node_reason(tmp_path, args, code, words):
    port = _free_tcp_port()      # nobody listens there
    args = [a.format(port=port) for a in args]
    t0 = time.monotonic()
    r = _mission(args, tmp_path / "run")
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("hopfield-auv: error: ")
    for w in words:
        assert w in r.stderr, (w, r.stderr)
    # a node that failed at start-up does not leave its peer waiting for --start-timeout (30 s)
    assert time.monotonic() - t0 < 25.0


def test_mission_with_a_bound_udpin_port_prints_the_firmware_reason(tmp_path):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    try:
        port = sock.getsockname()[1]
        r = _mission(["--link", "mavlink", "--mavlink", f"udpin:127.0.0.1:{port}"], tmp_path / "run")
    finally:
        sock.close()
    assert r.returncode == 2, r.stderr          # a node that cannot start: a set-up error
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("hopfield-auv: error: ") and f"firmware node: --mavlink udpin:127.0.0.1:{port}" \
        in r.stderr
    d = json.loads(open(tmp_path / "run" / "summary.json").read())
    assert d["completed"] is False and d["exit_status"] == 2 and d["startup_failed"] and "firmware node: " in d["reason"]


# --------------------------------------------------------------------------------------------------------
# Ctrl-C and stale files

def test_sigint_to_the_mission_writes_an_interrupted_summary_and_old_files_are_gone(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("summary.json", "ticks.csv", "mission.png", "xy.png"):     # an earlier run's files
        (out / name).write_text("old run\n")
    (out / "notes.txt").write_text("the user's own file\n")
    p = subprocess.Popen([sys.executable, "-m", "hil_bridge.cli", "mission", "waypoints", "--link", "can",
                          "--mavlink", "none", "--out", str(out), "--json"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert _wait_rows(str(out / "plant_ticks.csv"), 20)
        for name in ("summary.json", "ticks.csv", "mission.png", "xy.png"):
            assert not (out / name).exists(), name        # cleared at the start of the run
        p.send_signal(signal.SIGINT)                     # to the mission command only (by PID)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and stderr.strip().splitlines()[-1] == "hopfield-auv: interrupted"
    d = json.loads((out / "summary.json").read_text())
    assert d["interrupted"] is True and d["completed"] is False and d["reason"].startswith("interrupted by SIGINT")
    assert d["exit_status"] == 130 and d["ticks"] >= 20
    assert not (out / "mission.png").exists()            # no figure of an interrupted run
    assert (out / "notes.txt").read_text() == "the user's own file\n"
    for node in ("plant", "firmware"):     # the nodes were stopped by SIGTERM: they ended with a reason
        res = json.loads((out / f"{node}_result.json").read_text())
        assert res["reason"].startswith("interrupted by SIGTERM") and res["exit_status"] == 128 + signal.SIGTERM
        _csv_complete_up_to_the_fault(str(out / f"{node}_ticks.csv"))


def test_sigint_to_the_firmware_node_ends_it_with_a_reason(tmp_path):
    out = str(tmp_path / "run")
    th, box = _run_in_thread(run_mission_can, mission="waypoints", duration=600.0, out_dir=out, progress=False,
                             plots=False, timeout_s=90.0)
    try:
        assert _wait_rows(os.path.join(out, "plant_ticks.csv"), 20)
        os.kill(_pids(out)["firmware"], signal.SIGINT)
    finally:
        th.join(60)
    assert not th.is_alive() and "summary" in box, box.get("error")
    fres = json.load(open(os.path.join(out, "firmware_result.json")))
    assert fres["exit_status"] == 130 and fres["reason"].startswith("interrupted by SIGINT after tick ")
    s = box["summary"]
    assert s["exit_status"] == 1 and s["reason"].startswith("firmware node: interrupted by SIGINT")
    assert s["interrupted"] is True and s["completed"] is False
    assert "Traceback" not in open(os.path.join(out, "firmware.err")).read()


def test_run_files_are_the_files_a_run_writes(tmp_path):
    from hil_bridge.nodes.orchestrator import RUN_FILES

    out = str(tmp_path / "run")
    s = run_mission_nodes("waypoints", link="mavlink", duration=1.0, out_dir=out, progress=False)
    written = set(os.listdir(out))
    assert written <= set(RUN_FILES), written - set(RUN_FILES)    # clearing them clears a whole earlier run
    assert {"summary.json", "ticks.csv", "mission.png", "hil.tlog"} <= written and s["ticks"] == 11


# --------------------------------------------------------------------------------------------------------
# a failing log write is counted and the vehicle keeps flying

def test_csv_write_failure_is_counted_not_raised(capsys):
    csv = CsvTicks("/dev/full", ["tick", "x"])       # every write: ENOSPC
    for k in range(5):
        csv.write([float(k), 1.0])
    csv.close()
    assert csv.rows == 0 and csv.errors.count >= 5 and "No space left" in csv.errors.first
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "keeps flying" in err


def test_nodes_keep_flying_when_their_logs_cannot_be_written(tmp_path):
    from hil_bridge.can.hub import RemoteHub

    out = tmp_path / "run"
    out.mkdir()
    os.symlink("/dev/full", out / "firmware_ticks.csv")     # the firmware's CSV and the plant's candump log fail
    os.symlink("/dev/full", out / "can.log")
    cfg = NodeConfig(mission="waypoints", ts=0.1, duration=3.0, out_dir=str(out), models="thesis")
    procs = []
    with RemoteHub(max_lifetime_s=120.0) as hub:
        env = dict(os.environ, **hub.bus_config().env())
        try:
            for node in ("firmware", "plant"):
                procs.append(subprocess.Popen(node_command(node, cfg), env=env, stdin=subprocess.DEVNULL,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            codes = [p.wait(90) for p in procs]
            errs = [p.stderr.read() for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait(10)
    assert codes == [0, 0], errs
    fres = json.loads((out / "firmware_result.json").read_text())
    pres = json.loads((out / "plant_result.json").read_text())
    assert fres["final_mode"] == "MISSION" and fres["ticks_done"] == 0          # no row reached the disk
    assert fres["log_write_errors"]["count"] >= 31 and "No space left" in fres["log_write_errors"]["first"]
    assert pres["log_write_errors"]["count"] >= 31 and pres["ticks_done"] == 31
    assert "cannot write" in errs[0] and "Traceback" not in errs[0] + errs[1]


# --------------------------------------------------------------------------------------------------------
# node processes import the installed package, not a hil_bridge/ in the current directory

def test_node_processes_do_not_import_a_hil_bridge_in_the_cwd(tmp_path):
    decoy = tmp_path / "hil_bridge"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise SystemExit(97)\n")
    (decoy / "cli.py").write_text("raise SystemExit(97)\n")
    cmd = node_command("plant", NodeConfig()) + ["--help"]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage:" in r.stdout, (r.returncode, r.stderr[-500:])


def test_inprocess_mission_that_cannot_resolve_exits_1(capsys):
    from hil_bridge.cli import main

    # 20 s: the path needs ~27 s to come within 5 ft and then 20 s within 10 ft
    assert main(["mission", "waypoints", "--mavlink", "none", "--duration", "20", "--json"]) == 1
    cap = capsys.readouterr()
    s = json.loads(cap.out.strip().splitlines()[-1])
    assert s["completed"] is False and s["reason"].startswith("the path never resolved")
    assert cap.err.strip().splitlines()[-1] == f"hopfield-auv: error: mission not completed: {s['reason']}"


def test_in_process_run_keeps_flying_when_its_progress_log_fails(monkeypatch):
    """A progress line that cannot be written (stderr a closed pipe) turns progress off; control goes on."""
    from firmware_py.vehicle import Mode
    from hil_bridge.scenarios.missions import MISSION_COMMANDS, mission_setup
    from hil_bridge.runner import make_plant, run_lockstep

    class Broken:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")
    _, _, fw = mission_setup("waypoints", 0.1)
    plant, sensors = make_plant(2.0)
    monkeypatch.setattr(sys, "stderr", Broken())
    res = run_lockstep(plant, sensors, fw, ticks=60, commands=list(MISSION_COMMANDS), progress=True)
    assert res.ticks == 60 and Mode(int(res.telem("mode")[-1])).name == "MISSION"
