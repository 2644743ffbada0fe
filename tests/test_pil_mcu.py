"""``--link pil`` on the emulated boards: the cross-built C firmware under QEMU against the plant node.

- the board of a run comes from the target registry (``c-f32`` on mps2-an386, ``c-fx32`` on mps2-an385 and
  mps2-an386, ``--board host``: the host build); a board that does not fit the target is one line, exit 2;
- a short mission on each board is bit-identical to the host build of the same C (plant state, sensors, applied
  actuators, every frame the firmware sent) and writes the run's budgets (``budgets.json``, the summary);
- a firmware built to fault (HardFault at tick N) or to hang: the run ends with one line (the fault's CFSR and
  PC), the files kept to the last good tick, QEMU stopped by PID;
- no cross toolchain or no QEMU on PATH: one line naming the package, exit 2.

The 300 s acceptance runs (PIL vs the host build vs the Python target over CAN, accuracy vs f64) are in
``tests/test_pil_acceptance.py``.
"""
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from firmware_py.targets.registry import HOST_BOARD, TARGETS, board_names, check_board, get_target
from hil_bridge.nodes.common import read_csv
from hil_bridge.pil import build, toolchain
from hil_bridge.scenarios.config import MissionConfig
from pil_helpers import firmware_frames

_MISSING = toolchain.missing()
needs_tools = pytest.mark.skipif(_MISSING is not None, reason=_MISSING or "")
ROOT = pathlib.Path(__file__).resolve().parents[1]
#: the targets with emulated boards, and every (target, board) pair the registry allows
BOARD_TARGETS = tuple(t.name for t in TARGETS.values() if t.boards)
PAIRS = tuple((t, b) for t in BOARD_TARGETS for b in get_target(t).boards)


def _cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-P", "-m", "hil_bridge.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# -- the board of a run: the registry, MissionConfig, the CLI --------------------------------------------------

def test_registry_boards_are_the_cross_build_boards():
    assert "c-f32" in BOARD_TARGETS and "c-fx32" in BOARD_TARGETS
    for name in BOARD_TARGETS:
        t = get_target(name)
        assert t.board == t.boards[0] and set(t.boards) <= set(build.BOARDS), t
        if t.is_float:                       # the single-precision build needs the FPU
            assert all(build.BOARDS[b].fpu for b in t.boards), t
    assert get_target("c-f32").boards == ("mps2-an386",)                 # M4F
    assert get_target("c-fx32").boards == ("mps2-an385", "mps2-an386")   # M3 first, the M4F too
    assert board_names()[-1] == HOST_BOARD and set(board_names()[:-1]) == set(build.BOARDS)


def test_mission_config_resolves_and_checks_the_board():
    pil = dict(mission="waypoints", duration=1.0, link="pil")
    assert MissionConfig(target="c-f32", **pil).board == "mps2-an386"
    assert MissionConfig(target="c-fx32", **pil).board == "mps2-an385"
    assert MissionConfig(target="c-fx32", board="mps2-an386", **pil).board == "mps2-an386"
    for t in BOARD_TARGETS:
        assert MissionConfig(target=t, board="host", **pil).board == HOST_BOARD
    with pytest.raises(ValueError) as e:
        MissionConfig(target="c-f32", board="mps2-an385", **pil)
    assert "\n" not in str(e.value) and "does not fit --target c-f32" in str(e.value)
    with pytest.raises(ValueError, match="--board needs --link pil"):
        MissionConfig(target="c-fx32", board="mps2-an385", link="can")
    with pytest.raises(ValueError, match="must be one of"):
        check_board("c-fx32", "mps2-an999")
    with pytest.raises(ValueError, match="no C build"):
        MissionConfig(target="f32", board="host", **pil)
    assert MissionConfig(target="c-f32").board is None         # in-process: no board


def test_cli_refuses_a_board_that_does_not_fit(tmp_path):
    r = _cli("mission", "waypoints", "--link", "pil", "--target", "c-f32", "--board", "mps2-an385",
             "--duration", "1", "--out", str(tmp_path))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stdout == "", r
    assert r.stderr.startswith("hopfield-auv: error: --board mps2-an385 does not fit --target c-f32")
    assert not any(tmp_path.iterdir())                          # refused before anything was built or started


def test_missing_toolchain_or_qemu_is_one_line_and_exit_2(tmp_path):
    """PATH without the cross tools, then with the cross tools but without QEMU: one line naming the package."""
    env = dict(os.environ, PATH=str(tmp_path / "empty"))
    r = _cli("mission", "waypoints", "--link", "pil", "--target", "c-fx32", "--duration", "1",
             "--out", str(tmp_path / "a"), env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r
    assert "arm-none-eabi-gcc not found" in r.stderr and "gcc-arm-none-eabi" in r.stderr
    assert toolchain.INSTALL_LINE in r.stderr
    gcc = shutil.which("arm-none-eabi-gcc")
    if gcc is None:
        pytest.skip(_MISSING or "arm-none-eabi-gcc not found")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for role in ("gcc", "size", "nm", "objdump"):
        exe = shutil.which(toolchain.TOOLS[role][0])
        if exe:
            (bin_dir / toolchain.TOOLS[role][0]).symlink_to(exe)
    env = dict(os.environ, PATH=str(bin_dir))
    r = _cli("mission", "waypoints", "--link", "pil", "--target", "c-f32", "--duration", "1",
             "--out", str(tmp_path / "b"), env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r
    assert "qemu-system-arm not found" in r.stderr and "Debian package qemu-system-arm" in r.stderr


# -- short missions on each board -----------------------------------------------------------------------------

@needs_tools
@pytest.mark.process
@pytest.mark.parametrize("target,board", PAIRS)
def test_short_mission_on_the_board_is_the_host_build_bit_for_bit(tmp_path, target, board):
    from hil_bridge.pil.run import run_mission_pil
    d = 4.0
    runs = {}
    for b in (board, HOST_BOARD):
        runs[b] = run_mission_pil(MissionConfig("waypoints", duration=d, target=target, link="pil", board=b),
                                  out_dir=str(tmp_path / b), progress=False, plots=False)
        nodes = runs[b]["link"]["nodes"]
        assert nodes["firmware"]["exit_status"] == 0 == nodes["plant"]["exit_status"], runs[b]["reason"]
        assert runs[b]["link"]["board"] == b and runs[b]["replay"]["actuators_identical"]
    _, p_mcu = read_csv(tmp_path / board / "plant_ticks.csv")
    _, p_host = read_csv(tmp_path / HOST_BOARD / "plant_ticks.csv")
    assert p_mcu.shape == p_host.shape == (41, p_host.shape[1])
    assert np.array_equal(p_mcu[:, :34], p_host[:, :34])       # tick, t, state, sensors, applied actuators, act_ok
    a, h = firmware_frames(tmp_path / board / "can.log"), firmware_frames(tmp_path / HOST_BOARD / "can.log")
    assert len(a) > 3 * 41 and a == h
    # the board run's files: the CAN run's, the firmware's ELF and map, its report lines and the budgets
    run = tmp_path / board
    for f in ("fw.elf", "fw.map", "budgets.json", "firmware_report.txt", "summary.json", "can.log", "ticks.csv"):
        assert (run / f).is_file(), f
    assert (run / "fw.elf").read_bytes()[:4] == b"\x7fELF" and "Memory Configuration" in (run / "fw.map").read_text()
    bud = json.loads((run / "budgets.json").read_text())
    s = runs[board]
    assert bud == json.loads(json.dumps(s["budgets"])) and bud["board"] == board and bud["target"] == target
    assert any(ln.startswith("fw-budget steps=41 ") for ln in (run / "firmware_report.txt").read_text().splitlines())
    ins = bud["instructions_per_step"]
    assert ins["steps"] == 41 and ins["resolution"] == 40 and 0 < ins["mean"] <= ins["worst"]
    assert ins["worst"] % 40 == 0
    assert bud["cpu_share"]["worst"] == pytest.approx(ins["worst"] * 400 / 168e6)
    # the sizes as arm-none-eabi-size reads the ELF copied into the run directory
    out = subprocess.run([toolchain.tool("size"), "-A", "-d", str(run / "fw.elf")], capture_output=True, text=True,
                         check=True).stdout
    sec = {p[0]: int(p[1]) for p in (ln.split() for ln in out.splitlines()) if len(p) == 3 and p[1].isdigit()}
    assert bud["sections_bytes"]["bss"] == sec[".bss"] and bud["sections_bytes"]["stack"] == sec[".stack"] > 0
    assert bud["flash_bytes"] == bud["sections_bytes"]["text"] + sec[".data"]
    assert 0 < bud["stack"]["high_water_bytes"] < bud["stack"]["size_bytes"] and bud["stack"]["overflow_accesses"] == 0
    assert bud["within_goals"]["flash"] and bud["within_goals"]["stack"]
    assert ("instructions_per_step" in bud["within_goals"]) is (target == "c-f32")
    assert runs[HOST_BOARD].get("budgets") is None                  # the host build counts no instructions
    assert not _alive(json.loads((run / "pids.json").read_text())["firmware"])       # QEMU ended


# -- a firmware that faults or hangs --------------------------------------------------------------------------

@needs_tools
@pytest.mark.process
def test_a_hardfault_ends_the_run_with_cfsr_and_pc_and_the_files_kept(tmp_path):
    from hil_bridge.pil.run import run_mission_pil
    n_fault = 12
    s = run_mission_pil(MissionConfig("waypoints", duration=3.0, target="c-f32", link="pil"), out_dir=str(tmp_path),
                        progress=False, plots=False, test_defines=(f"FW_TEST_FAULT_AT_TICK={n_fault}",),
                        node_options={"actuator_timeout_s": 1.0, "plant_lost_s": 1.0})
    assert not s["completed"] and s["exit_status"] == 1
    why = s["reason"]
    assert "\n" not in why and "the MCU faulted: firmware hardfault at pc=0x" in why and "CFSR=0x" in why, why
    assert s["link"]["nodes"]["firmware"]["exit_status"] == 3           # the HardFault handler's exit
    lines = (tmp_path / "firmware_report.txt").read_text().splitlines()
    from hil_bridge.pil.budgets import find_fault
    f = find_fault(lines)
    assert f is not None and f"pc=0x{f.pc:08x}" in why and f.cfsr & (1 << 16)      # UNDEFINSTR
    # the PC is the trap (udf) of the test hook in the ELF copied into the run directory
    dis = subprocess.run([toolchain.tool("objdump"), "-d", f"--start-address={f.pc:#x}",
                          f"--stop-address={f.pc + 2:#x}", str(tmp_path / "fw.elf")], capture_output=True, text=True,
                         check=True).stdout
    assert re.search(rf"^\s*{f.pc:x}:\s+\w+\s+udf", dis, re.M), dis
    # the files are kept to the last good tick: ticks 0..N-1 flown, the fault in the step of tick N
    rows = read_csv(tmp_path / "plant_ticks.csv")[1]
    assert rows.shape[0] == s["ticks"] == n_fault
    assert np.all(read_csv(tmp_path / "firmware_ticks.csv")[1][:, 1] == 1.0)
    pids = json.loads((tmp_path / "pids.json").read_text())
    assert not _alive(pids["firmware"]) and not _alive(pids["plant"])
    assert "budget_error" in s["budgets"] and s["budgets"]["flash_bytes"] > 0    # no budget line, sizes kept


@needs_tools
@pytest.mark.process
def test_a_hang_times_out_the_plant_and_qemu_is_stopped_by_pid(tmp_path):
    from hil_bridge.pil.run import run_mission_pil
    n_hang = 8
    s = run_mission_pil(MissionConfig("waypoints", duration=3.0, target="c-fx32", link="pil"),
                        out_dir=str(tmp_path), progress=False, plots=False,
                        test_defines=(f"FW_TEST_HANG_AT_TICK={n_hang}",),
                        node_options={"actuator_timeout_s": 1.0, "plant_lost_s": 1.0})
    assert not s["completed"] and "\n" not in s["reason"]
    assert "plant node:" in s["reason"] and "no complete actuator frames" in s["reason"], s["reason"]
    fw = s["link"]["nodes"]["firmware"]
    assert fw["stopped_by_bench"] and "stopped by the bench by PID" in fw["reason"]   # (QEMU exits 0 on SIGTERM)
    pids = json.loads((tmp_path / "pids.json").read_text())
    assert not _alive(pids["firmware"]) and not _alive(pids["plant"])
    assert read_csv(tmp_path / "plant_ticks.csv")[1].shape[0] == s["ticks"] == n_hang
    assert (tmp_path / "qemu.log").exists() and (tmp_path / "fw.elf").exists()


@needs_tools
def test_the_test_hooks_are_not_in_a_normal_build(tmp_path):
    """The fault/hang hooks exist only with their defines: the run's ELF has no trap instruction."""
    from hil_bridge.pil.run import run_mission_pil
    s = run_mission_pil(MissionConfig("waypoints", duration=0.5, target="c-fx32", link="pil"), out_dir=str(tmp_path),
                        progress=False, plots=False)
    assert s["link"]["nodes"]["firmware"]["exit_status"] == 0
    dis = subprocess.run([toolchain.tool("objdump"), "-d", str(tmp_path / "fw.elf")], capture_output=True, text=True,
                         check=True).stdout
    names = {n for _, n in build.symbols(tmp_path / "fw.elf")}
    assert "test_hooks" not in names and "fw_node_run" in names
    body = dis.split("<fw_node_run>:", 1)[1].split("\n\n", 1)[0]
    assert " udf" not in body


def test_bench_pil_without_tools_is_one_line_and_exit_2(tmp_path):
    env = dict(os.environ, PATH=str(tmp_path))
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_pil.py"), "--duration", "1"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and r.stdout == "", r
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("bench_pil: error: arm-none-eabi-gcc not found")
    assert toolchain.INSTALL_LINE in r.stderr


@needs_tools
@pytest.mark.process
def test_bench_pil_reports_every_registry_pair(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_pil.py"), "--duration", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert [(x["target"], x["board"]) for x in out["runs"]] == list(PAIRS) and len(out["loadavg_before"]) == 3
    for x in out["runs"]:
        assert x["ticks"] == 11 and x["replay_identical"] and x["instructions_per_step"]["steps"] == 11
        assert x["flash_bytes"] > 0 and 0 < x["stack_high_water_bytes"] < x["stack_bytes"]
        assert x["cpu_share"]["worst"] == pytest.approx(x["instructions_per_step"]["worst"] * 400 / 168e6)
