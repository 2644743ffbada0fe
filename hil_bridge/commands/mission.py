"""``hopfield-auv mission schedule|waypoints``: fly the thesis's AUV missions (ch. IV.D.4).

Path-follower flags read their defaults and ranges from the parameter table
(:mod:`firmware_py.params`), the single source of truth shared with MAVLink.
"""
from __future__ import annotations

import json
import math
import os
import sys

from firmware_py.params import ParamTable

__all__ = ["add_parser", "run", "FLAG_PARAMS"]

#: flag -> (parameter name, help)
FLAG_PARAMS = {
    "--kx": ("PF_KX", "along-track gain Kx"),
    "--ky": ("PF_KY", "cross-track gain Ky"),
    "--kpsi": ("PF_KPSI", "heading gain K_psi"),
    "--kz": ("PF_KZ", "depth gain Kz"),
    "--look-ahead": ("PF_R0", "following range R0 behind the reference point"),
}


def _param_type(name):
    table = ParamTable()
    d = table.definition(name)

    def conv(text):
        v = float(text)
        if not (math.isfinite(v) and d.min <= v <= d.max):
            raise ValueError
        return v
    conv.__name__ = f"number in [{d.min:g}, {d.max:g}] {d.unit}"
    return conv


def add_parser(p) -> None:
    """Arguments of ``mission`` (added to an already-created subparser)."""
    table = ParamTable()
    p.add_argument("name", choices=("schedule", "waypoints"), help="Table 4-4 schedule or Table 4-5 waypoints")
    for flag, (pname, text) in FLAG_PARAMS.items():
        d = table.definition(pname)
        metavar = "FT" if d.unit == "ft" else "K"
        p.add_argument(flag, type=_param_type(pname), default=None, metavar=metavar,
                       help=f"{text} ({d.unit}, {d.min:g}..{d.max:g}; default {d.default:g}, parameter {pname})")
    p.add_argument("--duration", type=float, default=300.0, metavar="S", help="mission length (s, default 300)")
    p.add_argument("--ts", type=float, default=0.1, metavar="S", help="firmware and plant step (s, default 0.1)")
    p.add_argument("--target", choices=("f64", "f32"), default="f64", help="firmware arithmetic target")
    p.add_argument("--link", choices=("inproc",), default="inproc", help="plant <-> firmware link")
    p.add_argument("--models", choices=("identified", "thesis"), default="identified",
                   help="initial channel models: identified on the plant (bow = -stern) or the thesis's fits")
    p.add_argument("--json", action="store_true", help="print one JSON summary as the last line")
    p.add_argument("--plot", metavar="FILE.png", help="write the mission figure (Figures 4-12..4-16)")
    p.add_argument("--out", metavar="DIR", help="write ticks.csv, summary.json and the figures into DIR")


def run(args) -> int:
    """Fly the mission; print a short report or JSON."""
    from hil_bridge.scenarios.missions import run_mission

    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration}")
    if not (math.isfinite(args.ts) and 0 < args.ts <= 1.0):
        raise ValueError(f"--ts must be in (0, 1] s, got {args.ts}")
    if args.out:
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            raise ValueError(f"--out {args.out} exists and is not a directory")
    n_ticks = int(round(args.duration / args.ts)) + 1
    summary, res = run_mission(args.name, ky=args.ky, kpsi=args.kpsi, kx=args.kx, kz=args.kz,
                               look_ahead=args.look_ahead, duration=args.duration, ts=args.ts, target=args.target,
                               link=args.link, models=args.models, progress=n_ticks > 20000 or not args.json)
    files = []
    if args.out:
        from hil_bridge.plots.mission_plots import plot_mission, write_csv
        os.makedirs(args.out, exist_ok=True)
        files.append(write_csv(res, os.path.join(args.out, "ticks.csv")))
        files += plot_mission(res, summary, args.out)
        with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=1)
        files.append(os.path.join(args.out, "summary.json"))
    if args.plot:
        from hil_bridge.plots.mission_plots import plot_mission_figure
        plot_mission_figure(res, summary, args.plot)
        files.append(args.plot)
    summary["files"] = files
    if args.json:
        print(json.dumps(summary))
        return 0
    r = summary["range_ft"]
    print(f"mission {summary['mission']} ({summary['target']}, link {summary['link']}, {summary['ticks']} ticks, "
          f"{summary['ticks_per_s']:.0f} ticks/s)")
    g = summary["gains"]
    print(f"  gains        Kx {g['kx']:g}  Ky {g['ky']:g}  K_psi {g['kpsi']:g}  Kz {g['kz']:g}  R0 {g['look_ahead_ft']:g} ft")
    print(f"  resolve      {summary['resolve_time_s']} s (range < 5 ft, then < 10 ft for 20 s)")
    fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    print(f"  range (ft)   mean {fmt(r['mean'])}  max {fmt(r['max'])}  p95 {fmt(r['p95'])}  after resolve: "
          f"mean {fmt(r['mean_after_resolve'])}  max {fmt(r['max_after_resolve'])}")
    d = summary["depth_err_ft"]
    print(f"  depth (ft)   mean {fmt(d['mean'])}  max after 60 s {fmt(d['max_after_60s'])}  "
          f"(outside depth changes {fmt(d['max_after_60s_steady'])})")
    sat = summary["saturation_fraction"]
    print("  saturated    " + "  ".join(f"{k} {100 * v:.0f} %" for k, v in sat.items()))
    for ch, th in summary["theta_final"].items():
        print(f"  theta {ch:7s}{[round(v, 4) for v in th]}")
    f = summary["faults"]
    print(f"  faults       {f['latched'] or 'none'}; gp bound hits {f['gp_bound_hits']}, sat freezes {f['sat_freezes']}")
    for fn in files:
        print(f"  wrote        {fn}")
    return 0
