"""Benchmark: the emulated MCU's budgets, QEMU's start-up and the serial round trips the PIL link can make.

Per board (``mps2-an386`` Cortex-M4F, ``mps2-an385`` Cortex-M3) with the self-test
(``firmware_py/c/mcu/selftest.c``, until the firmware is wired in):

* ``build_s``: the cross build (cached builds: 0);
* ``startup``: ``listen_s`` from starting QEMU to its UART socket listening on 127.0.0.1, ``boot_s`` from the
  plant's connect to the guest's first reply, ``whole_s`` from start to QEMU's exit for one echo and a quit;
* ``roundtrips``: echo round trips per second over the socket (plant -> QEMU UART -> guest -> back) for lines
  of ``--sizes`` bytes each way (16: the latency floor; 150: about one tick of the DBC's classic frames in the
  serial framing, 9 plant frames of 8 data bytes + 7 framing bytes = 135, the firmware's 156), and the time
  per byte that implies; ``pil_waypoints_s``: what 300 s of the waypoint mission at Ts = 0.1 s (3 000
  ticks, one round trip each) would take on the link alone at the 150-byte rate;
* ``idle_host_cpu_core``: QEMU's host CPU over 1 s with the guest waiting for the link (WFI: about 0);
* ``--no-icount``: the round trips without ``-icount`` (what instruction counting costs the link; no
  instruction figures then);
* ``budgets``: the self-test's budget line (its known loop as the "step") and sizes through
  :func:`hil_bridge.pil.budgets.budgets` (instructions, not cycles).

``--elf ELF --board B [--report semihost.txt]``: instead, the budgets of a given ELF (sizes, its soft-double
helpers by ``arm-none-eabi-nm``) and of a run's budget line (the run directory's ``semihost.txt``).
No toolchain: one line ``bench_mcu: error: ...`` naming the package, exit 2. Prints one JSON object.
Run: ``python benchmarks/bench_mcu.py [--roundtrips 500]``
"""
import argparse
import json
import os
import pathlib
import statistics
import sys
import tempfile
import time

from hil_bridge.pil import budgets, build, qemu, toolchain

#: the waypoint mission of the PIL acceptance: 300 s at Ts = 0.1 s
MISSION_TICKS = 3000
TICK_BYTES = 150


def _echo_rate(sock, rx, size: int, n: int) -> float:
    line = b"e" + b"x" * (size - 2) + b"\n"
    t0 = time.perf_counter()
    for _ in range(n):
        sock.sendall(line)
        if rx.readline() != line:
            raise RuntimeError("echo mismatch")
    return n / (time.perf_counter() - t0)


def _cpu_s(pid: int) -> float:
    """QEMU's CPU time so far (utime + stime, s)."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_board(board: str, sizes, n_rt: int, cache_dir, icount: bool = True) -> dict:
    t0 = time.perf_counter()
    res = build.build([build.MCU_DIR / "selftest.c"], board=board, name="selftest", cache_dir=cache_dir)
    out = {"build_s": round(time.perf_counter() - t0, 3)}
    with tempfile.TemporaryDirectory(prefix="bench-mcu-") as d:
        # start-up: listen, boot to the first reply, and a whole short run to QEMU's exit
        t0 = time.perf_counter()
        fw = qemu.start_qemu(res.elf, board, pathlib.Path(d) / "short")
        t_listen = time.perf_counter() - t0
        sock = qemu.connect_uart(fw.port)
        rx = sock.makefile("rb")
        t1 = time.perf_counter()
        sock.sendall(b"ehi\n")
        rx.readline()
        t_boot = time.perf_counter() - t1
        sock.sendall(b"q0\n")
        rc = fw.wait(10)
        t_whole = time.perf_counter() - t0
        rx.close()
        sock.close()
        fw.stop()
        out["startup"] = {"listen_s": round(t_listen, 4), "boot_s": round(t_boot, 4), "whole_s": round(t_whole, 4),
                          "exit_status": rc}
        # round trips and the budget of the known loop (50 "steps" of 2 000..4 000 instructions)
        fw = qemu.start_qemu(res.elf, board, pathlib.Path(d) / "rt", icount=icount)
        try:
            sock = qemu.connect_uart(fw.port)
            sock.settimeout(30)
            rx = sock.makefile("rb")
            rates = {str(s): round(_echo_rate(sock, rx, s, n_rt), 1) for s in sizes}
            c0 = _cpu_s(fw.pid)
            time.sleep(1.0)
            idle_core = _cpu_s(fw.pid) - c0
            for i in range(50):
                sock.sendall(b"l%d\n" % (1000 + 20 * i))
                rx.readline()
            sock.sendall(b"q0\n")
            fw.wait(10)
            budget = budgets.find_budget(fw.report_lines())
            guest_log = fw.guest_log_lines()
        finally:
            fw.stop()
    out["icount"] = icount
    out["idle_host_cpu_core"] = round(idle_core, 3)
    out["roundtrips_per_s"] = rates
    if len(sizes) >= 2:
        (s0, r0), (s1, r1) = sorted((int(k), v) for k, v in rates.items())[::len(rates) - 1]
        out["us_per_byte_each_way"] = round((1 / r1 - 1 / r0) / (s1 - s0) / 2 * 1e6, 2)
    if str(TICK_BYTES) in rates:
        out["pil_waypoints_s"] = {"ticks": MISSION_TICKS, "ts_s": 0.1, "bytes_each_way": TICK_BYTES,
                                  "link_only_wall_s": round(MISSION_TICKS / rates[str(TICK_BYTES)], 1)}
    # without -icount SysTick follows the host's clock: the instruction figures would mean nothing
    out["budgets"] = budgets.budgets(budget if icount else None, res, instr_goal=False, guest_log_lines=guest_log)
    return out


def measure_elf(elf: str, board: str, report) -> dict:
    b = build.get_board(board)
    sec = build._sizes(pathlib.Path(elf))
    size = build.BuildResult(pathlib.Path(elf), pathlib.Path(elf).with_suffix(".map"), b, sec["text"], sec["data"],
                             sec["bss"], sec["stack"])
    budget = budgets.find_budget(pathlib.Path(report).read_text().splitlines()) if report else None
    return {"elf": str(elf), "board": b.name, "soft_double_helpers": build.soft_double_helpers(elf),
            "budgets": budgets.budgets(budget, size, instr_goal=b.fpu)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boards", default=",".join(build.BOARDS), help="comma-separated boards")
    ap.add_argument("--roundtrips", type=int, default=300, help="round trips per size")
    ap.add_argument("--sizes", default=f"16,{TICK_BYTES}", help="line sizes in bytes, comma-separated")
    ap.add_argument("--no-icount", action="store_true",
                    help="round trips without -icount (what instruction counting costs the link)")
    ap.add_argument("--elf", help="budgets of this ELF instead of the self-test")
    ap.add_argument("--board", default="mps2-an386", help="the board of --elf")
    ap.add_argument("--report", help="a run's semihost.txt with the budget line (with --elf)")
    args = ap.parse_args(argv)
    try:
        toolchain.find()
        if args.elf:
            result = measure_elf(args.elf, args.board, args.report)
        else:
            sizes = [int(s) for s in args.sizes.split(",")]
            if any(s < 2 or s > 250 for s in sizes) or args.roundtrips < 1:
                raise ValueError("--sizes: each 2..250 bytes; --roundtrips >= 1")
            boards = [build.get_board(b).name for b in args.boards.split(",")]
            load0 = os.getloadavg()
            with tempfile.TemporaryDirectory(prefix="bench-mcu-cache-") as cache:
                per = {b: measure_board(b, sizes, args.roundtrips, cache, not args.no_icount) for b in boards}
            rt = [v["roundtrips_per_s"] for v in per.values()]
            result = {"boards": per, "loadavg_before": [round(v, 2) for v in load0],
                      "loadavg_after": [round(v, 2) for v in os.getloadavg()],
                      "median_roundtrips_per_s": {s: statistics.median(r[s] for r in rt) for s in rt[0]}}
    except (ValueError, OSError, RuntimeError) as exc:
        sys.stderr.write(f"bench_mcu: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}\n")
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
