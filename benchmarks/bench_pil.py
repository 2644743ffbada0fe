"""Benchmark: the C firmware's budgets processor-in-the-loop, per board, over the waypoint mission.

For every (target, board) pair of the target registry (``c-f32`` on mps2-an386, the Cortex-M4F; ``c-fx32`` on
mps2-an385, the Cortex-M3, and on mps2-an386), one ``--link pil`` waypoint mission of ``--duration`` s (default
300 s, 3 001 ticks at Ts = 0.1 s) with the cross-built firmware under QEMU (``-icount shift=0``) and the plant
node, through :func:`hil_bridge.pil.run.run_mission_pil`:

* ``flash_bytes`` (text + data) and ``ram_bytes`` (data + bss + the reserved stack) from ``arm-none-eabi-size``;
* ``stack_high_water_bytes`` (stack painting) of the reserved ``stack_bytes``;
* ``instructions_per_step`` mean and worst over every step of the mission (SysTick under ``-icount``,
  resolution 40: instructions, not cycles) and the ``cpu_share`` they imply at 400 Hz on a 168 MHz part (one
  instruction per cycle);
* ``within_goals`` (<= 10 000 instructions per step on the M4F f32 build, <= 64 KiB flash, <= 16 KiB RAM);
* ``pil_ticks_per_s`` (the plant's lockstep rate), ``wall_s`` of the whole run (builds cached after the first);
* ``completed`` and ``replay_identical`` (the Python firmware of the target, replayed on the plant's sensors,
  gives the actuators the MCU sent, bit for bit);
* ``loadavg_before`` each run and for the whole benchmark (this 2-core machine is shared: the rates depend on it).

No toolchain or QEMU: one line ``bench_pil: error: ...`` naming the package, exit 2. Prints one JSON object.
Run: ``python benchmarks/bench_pil.py [--duration 300] [--pairs c-f32:mps2-an386,...]``
"""
import argparse
import json
import os
import sys
import tempfile
import time

from firmware_py.targets.registry import TARGETS, check_board
from hil_bridge.pil import toolchain

#: every (target, board) pair the registry allows, in registry order
PAIRS = tuple((t.name, b) for t in TARGETS.values() for b in t.boards)


def measure(target: str, board: str, duration_s: float, out_dir: str) -> dict:
    """One PIL waypoint mission of ``target`` on ``board``: its budgets and rates."""
    from hil_bridge.pil.run import run_mission_pil
    from hil_bridge.scenarios.config import MissionConfig

    load = os.getloadavg()
    t0 = time.perf_counter()
    s = run_mission_pil(MissionConfig("waypoints", duration=duration_s, target=target, link="pil", board=board),
                        out_dir=out_dir, progress=False, plots=False)
    wall = time.perf_counter() - t0
    b = s.get("budgets") or {}
    ins = b.get("instructions_per_step") or {}
    cpu = b.get("cpu_share") or {}
    st = b.get("stack") or {}
    return {"target": target, "board": board, "cpu": b.get("cpu"), "completed": s.get("completed"),
            "reason": s.get("reason"), "ticks": s.get("ticks"),
            "replay_identical": (s.get("replay") or {}).get("actuators_identical"),
            "flash_bytes": b.get("flash_bytes"), "ram_bytes": b.get("ram_bytes"), "sections_bytes": b.get("sections_bytes"),
            "stack_bytes": st.get("size_bytes"), "stack_high_water_bytes": st.get("high_water_bytes"),
            "instructions_per_step": {"mean": ins.get("mean"), "worst": ins.get("worst"),
                                      "resolution": ins.get("resolution"), "steps": ins.get("steps")},
            "cpu_share": {"rate_hz": cpu.get("rate_hz"), "clock_hz": cpu.get("clock_hz"), "mean": cpu.get("mean"),
                          "worst": cpu.get("worst")},
            "unit": b.get("unit"), "goals": b.get("goals"), "within_goals": b.get("within_goals"),
            "pil_ticks_per_s": s.get("ticks_per_s"), "wall_s": round(wall, 2),
            "loadavg_before": [round(v, 2) for v in load]}


def _pairs(text):
    if not text:
        return PAIRS
    out = []
    for item in text.split(","):
        target, _, board = item.partition(":")
        out.append((target, check_board(target, board or None)))
    return tuple(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="mission length (s, default 300)")
    ap.add_argument("--pairs", default="", help="TARGET:BOARD,... (default every pair of the target registry)")
    ap.add_argument("--keep", metavar="DIR", help="keep the run directories under DIR")
    args = ap.parse_args(argv)
    try:
        why = toolchain.missing()
        if why:
            raise toolchain.ToolchainError(why)
        if not 0 < args.duration <= 3600:
            raise ValueError("--duration must be in (0, 3600] s")
        pairs = _pairs(args.pairs)
        load0 = os.getloadavg()
        with tempfile.TemporaryDirectory(prefix="bench-pil-") as tmp:
            root = args.keep or tmp
            rows = [measure(t, b, args.duration, os.path.join(root, f"{t}-{b}")) for t, b in pairs]
        result = {"mission": "waypoints", "duration_s": args.duration, "ts_s": 0.1, "loadavg_before": [
            round(v, 2) for v in load0], "loadavg_after": [round(v, 2) for v in os.getloadavg()],
            "cpus": os.cpu_count(), "runs": rows}
    except (ValueError, OSError, RuntimeError) as exc:
        sys.stderr.write(f"bench_pil: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}\n")
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
