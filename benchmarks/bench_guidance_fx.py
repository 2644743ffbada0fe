"""Benchmark: instructions per call of the fx32 build's integer guidance (``firmware_py/c/guidance_fx.c``) on the
emulated Cortex-M boards.

Per board (``mps2-an385`` Cortex-M3, ``mps2-an386`` Cortex-M4F) a bench program (generated here, with the thesis
schedule's segment table quantized by :func:`firmware_py.guidance.fx.segments_q`) calls each function ``--calls``
times between two reads of the instruction counter (SysTick under QEMU ``-icount shift=0``, resolution 40:
instructions, not cycles) and reports the means: ``sincos``, ``wrap_pi``, ``reference_at`` (mission times
sweeping the schedule, arcs and lines), ``error_posture``, ``commands``, ``hypot``, ``loop`` (the empty loop's
own cost, not subtracted), and ``guidance_tick`` = reference_at + error_posture + commands + hypot. Also the
object's text size. No toolchain: one line ``bench_guidance_fx: error: ...`` naming the package, exit 2. Prints
one JSON object. Run: ``python benchmarks/bench_guidance_fx.py [--calls 1000] [--boards mps2-an385,...]``
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

from firmware_py.guidance import fx
from firmware_py.guidance.reference import build_segments
from firmware_py.targets import c_build
from firmware_py.vehicle.mission import KIND_WAYPOINTS, thesis_schedule
from hil_bridge.pil import build, toolchain

NAMES = ("sincos", "wrap_pi", "reference_at", "error_posture", "commands", "hypot", "loop")

BENCH = r"""
#include "platform.h"
#include "fw_text.h"
#include "guidance_fx.h"
static const int32_t seg[] = {%(table)s};
volatile int32_t sink;
#define N %(calls)d
int main(void)
{
    static char buf[256];
    static const char *names[] = {%(names)s};
    int32_t s, c, out[7] = {0}, err[4] = {0}, cmd[3], t[8];
    char *q;
    int k;
    plat_init();
    (void)plat_instr();
    for (k = 0; k < 100; k++) sink = k;         /* the counter's first period after plat_init reads wrong */
    t[0] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) { gfx_sincos(k * 2000003, &s, &c); sink = s + c; }
    t[1] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) sink = gfx_wrap_pi((int64_t)k * 1000000007);
    t[2] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) sink = gfx_reference_at(seg, %(n)d, (int32_t)(k * (%(t_end)d / N)), out);
    t[3] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) {
        gfx_error_posture(1000 + k, -2000, 3000, 12345678, out[0], out[1], out[2], out[3], 0, err);
        sink = err[0];
    }
    t[4] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) {
        err[0] += k;
        gfx_commands(err, out[4], out[5], out[6], 8388608, 1677722, 10569646, 8388608, 0, 83886080, 40265318,
                     16777216, cmd);
        sink = cmd[0];
    }
    t[5] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) sink = gfx_hypot(k * 1234567, -k * 765432);
    t[6] = (int32_t)plat_instr();
    for (k = 0; k < N; k++) sink = k;
    t[7] = (int32_t)plat_instr();
    q = fwt_str(buf, "gfx");
    for (k = 0; k < 7; k++) {
        q = fwt_str(q, " ");
        q = fwt_str(q, names[k]);
        q = fwt_str(q, "=");
        q = fwt_u64(q, (uint32_t)(t[k + 1] - t[k]));
    }
    *q = 0;
    plat_report(buf);
    plat_exit(0);
    return 0;
}
"""


def bench_source(calls: int) -> str:
    """The bench program's C text for ``calls`` calls per function."""
    seg = build_segments(1 - KIND_WAYPOINTS, thesis_schedule())
    seg_q = np.zeros((len(seg), len(fx.SEG_FRAC)), np.int32)
    fx.segments_q(seg, len(seg), seg_q)
    return BENCH % {"table": ", ".join(str(int(v)) for v in seg_q.ravel()), "calls": calls, "n": len(seg),
                    "t_end": int(seg_q[-1, 0]) + 20 * 2**14, "names": ", ".join(f'"{n}"' for n in NAMES)}


def measure_board(board: str, calls: int, work: pathlib.Path) -> dict:
    src = work / "gbench.c"
    src.write_text(bench_source(calls))
    res = build.build([src, c_build.SRC_DIR / "guidance_fx.c"], board=board, name="gbench", cache_dir=work)
    b = build.get_board(board)
    r = subprocess.run([toolchain.tool("qemu"), "-M", b.machine, "-nographic", "-monitor", "none", "-icount",
                        "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel", str(res.elf)],
                       capture_output=True, text=True, timeout=120, check=True)
    line = next(s for s in (r.stdout + r.stderr).splitlines() if s.startswith("gfx "))   # semihosting: stderr
    per = {k: int(v) / calls for k, v in (f.split("=") for f in line.split()[1:])}
    obj, = build.compile_objects([c_build.SRC_DIR / "guidance_fx.c"], board=board, out_dir=work / board)
    text = int(subprocess.run([toolchain.tool("size"), str(obj)], capture_output=True, text=True,
                              check=True).stdout.splitlines()[1].split()[0])
    per["guidance_tick"] = sum(per[k] for k in ("reference_at", "error_posture", "commands", "hypot"))
    return {"instructions_per_call": per, "text_bytes": text, "calls": calls}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boards", default=",".join(build.BOARDS), help="comma-separated boards")
    ap.add_argument("--calls", type=int, default=1000, help="calls per function (>= 100)")
    args = ap.parse_args(argv)
    try:
        toolchain.find()
        if args.calls < 100:
            raise ValueError("--calls: >= 100")
        boards = [build.get_board(b).name for b in args.boards.split(",")]
        load0 = os.getloadavg()
        with tempfile.TemporaryDirectory(prefix="bench-gfx-") as work:
            result = {"boards": {b: measure_board(b, args.calls, pathlib.Path(work)) for b in boards},
                      "loadavg_before": [round(v, 2) for v in load0]}
    except (ValueError, OSError, RuntimeError, subprocess.SubprocessError) as exc:
        sys.stderr.write(f"bench_guidance_fx: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}\n")
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
