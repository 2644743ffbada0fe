"""Benchmark: the standalone C firmware's budgets on the emulated boards, measured over a recorded waypoint mission.

Per (target, board): every C-shell target of the registry on every board that runs its build (today c-f32 on
``mps2-an386``, the Cortex-M4F; c-fx32 on it and on ``mps2-an385``, the Cortex-M3). The mission runs in-process on the Python-driven C shell (the reference); its frames and the
tick-1 commands are replayed through ``fw_init`` / ``fw_command`` / ``fw_step`` cross-built with the board
support of ``firmware_py/c/mcu`` (:mod:`hil_bridge.pil.replay`) under QEMU ``-icount shift=0``. Per row:
whether every tick's actuators and telemetry equal the reference bit for bit, the instructions of one
``fw_step`` (mean, worst: SysTick at 40 instructions a tick, instructions, not cycles) and the CPU share at
400 Hz on a 168 MHz part they imply, the stack high-water mark (painted stack), flash (text + data of the ELF
less the recorded frame table: the firmware and a 100-line driver) and RAM (data + bss + the reserved stack),
against the goals (10 000 instructions per step on the M4F f32 build, 64 KiB flash, 16 KiB RAM).
No toolchain: one line ``bench_fw_replay: error: ...`` naming the package, exit 2. Prints one JSON object.
Run: ``python benchmarks/bench_fw_replay.py [--seconds 300]``
"""
import argparse
import json
import pathlib
import sys
import tempfile
import time

import numpy as np

from firmware_py import vehicle
from firmware_py.design import fw_image
from firmware_py.targets.registry import TARGETS
from hil_bridge.pil import budgets, replay, toolchain
from hil_bridge.pil.build import BOARDS
from hil_bridge.runner import make_plant, run_lockstep
from hil_bridge.scenarios.missions import MISSION_COMMANDS, mission_setup

#: every C-shell target on every board that runs its build (the float build needs the FPU)
RUNS = tuple((t.name, b.name) for t in TARGETS.values() if t.c_shell for b in BOARDS.values()
             if b.fpu or t.kind != "float")
TS_S = 0.1


def _code(name, value) -> int:
    cmds = fw_image.FW_COMMANDS
    return cmds.index(str(value).lower() if name == "mode" else name)


def measure(target: str, board: str, ticks: int, tmp: pathlib.Path) -> dict:
    _, _, fw = mission_setup("waypoints", TS_S, target=target)
    fw_image.write_firmware_image(fw, tmp)
    plant, sm = make_plant(2.0)
    ref = run_lockstep(plant, sm, fw, ticks=ticks, commands=list(MISSION_COMMANDS))
    cmds = [(k, _code(name, value)) for k, name, value in MISSION_COMMANDS]
    t0 = time.perf_counter()
    rb = replay.build_replay(tmp, ref.sensors, ref.fresh, cmds, board, cache_dir=tmp / "mcu")
    t1 = time.perf_counter()
    run = replay.run_replay(rb, tmp / "run", 5 + len(vehicle.TELEMETRY_FIELDS), timeout_s=600)
    t2 = time.perf_counter()
    if rb.build_name == "FX32":         # the words: the host build of the same C given the same words
        want = replay.host_outputs(tmp, ref.sensors, ref.fresh, cmds, len(vehicle.TELEMETRY_FIELDS))
        same = run.outputs.shape == want.shape and np.array_equal(run.outputs, want)
    else:
        want = np.hstack([ref.actuators, ref.telemetry])
        same = run.outputs.shape == want.shape and np.array_equal(run.outputs.astype(np.float64), want)
    bud = budgets.budgets(run.budget, rb.result, instr_goal=target == "c-f32")
    bud["flash_bytes_elf"] = bud["flash_bytes"]
    bud["flash_bytes"] = rb.firmware_flash_bytes             # less the recorded frames (test data)
    bud["frame_table_bytes"] = rb.table_bytes
    bud["within_goals"]["flash"] = rb.firmware_flash_bytes <= budgets.FLASH_GOAL_BYTES
    return {"target": target, "board": board, "ticks": ticks, "bit_identical": bool(same),
            "exit_status": run.status, "fw_init": run.init, "commands": run.command_results,
            "build_s": round(t1 - t0, 2), "qemu_s": round(t2 - t1, 2), "budgets": bud}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="mission length (s) at Ts = 0.1 s")
    args = ap.parse_args(argv)
    why = toolchain.missing()
    if why is not None:
        print(f"bench_fw_replay: error: {why}", file=sys.stderr)
        return 2
    if not args.seconds > 0:
        print("bench_fw_replay: error: --seconds must be positive", file=sys.stderr)
        return 2
    ticks = int(round(args.seconds / TS_S)) + 1
    rows = []
    for target, board in RUNS:
        with tempfile.TemporaryDirectory(prefix="bench-fw-replay-") as d:
            rows.append(measure(target, board, ticks, pathlib.Path(d)))
    json.dump({"rows": rows, "unit": budgets.UNIT}, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
