"""``hopfield-auv sysid``: identify the NPS AUV channel models (thesis Tables 4-1..4-3, Figures 4-9..4-11).

JSON (``--json``, the last line): ``{channel: {"models": [{"N", "M", "num", "den", "mean_abs_error"}, ...],
"first_order": {"num", "den", "dc_gain"}, "thesis_first_order": {...}, ...}, "settings": {...}}``.
An unstable model's ``mean_abs_error`` is JSON ``null`` (the thesis's infinity); ``stable`` says so
explicitly.
"""
from __future__ import annotations

import math
import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run"]

#: trim forward speed (ft/s): 750 RPM, the shaft limit, holds ~3.43 ft/s
SPEED_FPS = A.number(0.0, 3.4, lo_open=True, unit="ft/s", why="the 750 RPM shaft limit holds ~3.43 ft/s")


def add_parser(p) -> None:
    """Arguments of ``sysid``."""
    p.add_argument("--channel", choices=("course", "depth", "surge", "all"), default="all",
                   help="channel to identify (default all)")
    p.add_argument("--speed", type=SPEED_FPS, default=2.0, help="trim forward speed, ft/s (default 2, at most 3.4)")
    p.add_argument("--ts", type=A.number(1e-3, 1.0, unit="s"), default=0.1,
                   help="sample interval of the data, s (default 0.1, 0.001..1)")
    p.add_argument("--bow", choices=("opposite", "none"), default="opposite",
                   help="bow surfaces: opposite = -stern as the thesis and firmware (default), none = stern alone")
    p.add_argument("--no-refine", action="store_true", help="least squares only, no output-error refinement")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--plot", metavar="FILE.png", type=A.out_file(".png"),
                   help="write the data and model comparison figure")


def _finite_or_none(v):
    return v if (isinstance(v, float) and math.isfinite(v)) else None


def run(args) -> int:
    """Run the identification; print a table per channel (and JSON)."""
    from hil_bridge.scenarios import sysid_study

    channels = ("course", "depth", "surge") if args.channel == "all" else (args.channel,)
    res = sysid_study.run_sysid(channels, speed_fps=args.speed, ts_s=args.ts, refine=not args.no_refine,
                                bow=args.bow, progress=True)
    summary = {}
    for ch, r in res.items():
        thesis_tab = sysid_study.THESIS_TABLES[ch]
        tfo = r["thesis_first_order"]
        print(f"{ch}: input {r['input_units']} (deviation from {r['u_trim']:.4g}), "
              f"output {r['output_units']} (deviation from {r['y_trim']:.4g})")
        print("   N  M  mean abs error   thesis       DC gain      poles")
        for mm in r["models"]:
            th = thesis_tab.get((mm["N"], mm["M"]))
            th_s = "" if th is None else ("inf" if math.isinf(th) else f"{th:.3g}")
            poles = ", ".join(f"{p[0]:.4g}" + (f"{p[1]:+.4g}j" if abs(p[1]) > 1e-12 else "") for p in mm["poles"])
            print(f"  {mm['N']:2d} {mm['M']:2d}  {mm['mean_abs_error']:<14.4g} {th_s:<12s} "
                  f"{mm['dc_gain']:<12.5g} {poles}")
        fo = r["first_order"]
        print(f"  first order: {fo['num'][0]:.5g}/(s + {fo['den'][1]:.5g}), DC {fo['dc_gain']:.5g}, "
              f"pole {-fo['den'][1]:.4g}   thesis: {tfo['num'][0]:.5g}/(s + {tfo['den'][1]:.5g}), "
              f"DC {tfo['dc_gain']:.5g}, pole {-tfo['den'][1]:.4g}")
        summary[ch] = {
            "models": [{"N": mm["N"], "M": mm["M"], "num": mm["num"], "den": mm["den"],
                        "mean_abs_error": _finite_or_none(mm["mean_abs_error"]), "stable": mm["stable"],
                        "dc_gain": _finite_or_none(mm["dc_gain"]),
                        "ls_mean_abs_error": _finite_or_none(mm["ls_mean_abs_error"])} for mm in r["models"]],
            "first_order": fo,
            "thesis_first_order": tfo,
            "input_trim": r["u_trim"], "output_trim": r["y_trim"],
            "input_units": r["input_units"], "output_units": r["output_units"],
        }
    if args.plot:
        sysid_study.plot_sysid(res, args.plot)
        sys.stderr.write(f"sysid: wrote {args.plot}\n")
    if args.json:
        summary["settings"] = {"speed_fps": args.speed, "ts_s": args.ts, "bow": args.bow,
                               "refine": not args.no_refine, "unstable_error": None}
        print(dumps(summary))
    return 0
