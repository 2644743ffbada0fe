"""``hopfield-auv mission schedule|waypoints``: fly the thesis's AUV missions (ch. IV.D.4).

Path-follower flags read their defaults and ranges from the parameter table
(:mod:`firmware_py.params`), the single source of truth shared with MAVLink.
"""
from __future__ import annotations

import math
import os
import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dump, dumps
from hil_bridge.commands._run import add_board_argument, add_gcs_arguments, add_run_arguments, add_target_argument
from hil_bridge.scenarios.config import LINKS, MISSIONS, MissionConfig, flag_params

__all__ = ["add_parser", "run"]


def add_parser(p) -> None:
    """Arguments of ``mission`` (added to an already-created subparser)."""
    p.add_argument("name", choices=MISSIONS, help="Table 4-4 schedule or Table 4-5 waypoints")
    for flag, d in flag_params().items():      # the parameters with a CLI flag (firmware_py.params)
        p.add_argument(flag, type=A.param_number(d.name), default=None, metavar="FT" if d.unit == "ft" else "K",
                       help=f"{d.description} ({d.unit}, {d.min:g}..{d.max:g}; default {d.default:g}, "
                            f"parameter {d.name})")
    p.add_argument("--link", choices=LINKS, default="inproc",
                   help="plant <-> firmware link: in one process, or two processes on a CAN bus or over MAVLink "
                        "HIL messages (UDP 127.0.0.1, a free port); pil: the C firmware as its own process (host "
                        "build, or the target's emulated MCU) on a serial line, --target c-f32 or c-fx32")
    add_run_arguments(p)
    add_target_argument(p)
    add_board_argument(p)
    p.add_argument("--models", choices=("identified", "thesis"), default="identified",
                   help="initial channel models: identified on the plant (bow = -stern) or the thesis's fits")
    add_gcs_arguments(p)
    p.add_argument("--sweep-look-ahead", metavar="A:B:STEP", default=None, type=_sweep_arg,
                   help="fly the mission once per following range R0 from A to B ft (ch. IV.D.4 sweep) and print the "
                        "table of mean range, follow and cross-track errors (in-process)")
    p.add_argument("--json", action="store_true", help="print one JSON summary as the last line")
    p.add_argument("--plot", metavar="FILE.png", type=A.out_file(".png"),
                   help="write the mission figure (Figures 4-12..4-16)")
    p.add_argument("--out", metavar="DIR", type=A.out_dir,
                   help="write ticks.csv, summary.json and the figures into DIR (created and checked first)")


def _run_nodes(args, cfg: MissionConfig) -> int:
    """Plant and firmware as two processes on a CAN bus, MAVLink HIL or the C firmware's serial line (pil)."""
    import tempfile

    from hil_bridge.nodes.orchestrator import run_mission_nodes

    out_dir = args.out or tempfile.mkdtemp(prefix=f"hopfield-auv-{cfg.mission}-")
    if cfg.link == "pil":            # the C firmware process and the plant node on its serial line
        from hil_bridge.pil.run import run_mission_pil
        summary = run_mission_pil(cfg, out_dir=out_dir, progress=not args.json)
    else:
        summary = run_mission_nodes(cfg, out_dir=out_dir, progress=not args.json)
    if args.plot:
        import shutil
        src = os.path.join(out_dir, "mission.png")
        if os.path.exists(src):
            shutil.copyfile(src, args.plot)
    if args.json:
        print(dumps(summary))
    elif cfg.link == "pil":
        b = summary.get("budget") or {}
        if "range_ft" in summary:      # path metrics from the checked replay (hil_bridge.pil.run.replay)
            _print_summary(summary, summary.get("files", []))
        lk = summary["link"]
        print(f"  pil          {lk.get('board')} ({lk.get('runner')}): {summary['reason']}")
        if summary.get("budgets"):
            for line in _budget_lines(summary["budgets"]):
                print(f"  budget       {line}")
        else:
            print(f"  firmware     {b.get('steps')} steps (instructions not counted on the host build)")
        print(f"  run dir      {out_dir}")
    elif "range_ft" not in summary:
        pass             # no tick flown (a node failed at start-up): only the one-line reason below
    else:
        _print_summary(summary, summary.get("files", []))
        lk = summary.get("link", {})
        load = lk.get("bus_load") or {}
        lat = lk.get("latency_ms") or {}
        nan = float("nan")
        rejected = sum(sum(v.values()) for v in (lk.get("rejected") or {}).values())
        if cfg.link in ("can", "pil"):
            traffic = (f"{load.get('frames_per_s', nan):.0f} frames/s of bus time, "
                       f"{100 * load.get('load_fraction_1mbit', nan):.1f} % of 1 Mbit/s")
        else:
            traffic = f"{lk.get('messages_per_s', nan):.0f} messages/s of mission time"
        bus = lk.get("bus")
        if isinstance(bus, dict):
            bus = " ".join(str(v) for v in (bus.get("interface"), bus.get("channel")) if v)
        print(f"  link         {lk.get('sync')} over {bus}: {traffic}; latency p50/p99 "
              f"{(lat.get('p50_ms') or nan):.2f}/{(lat.get('p99_ms') or nan):.2f} ms; rejected {rejected}; "
              f"missed deadlines {lk.get('missed_deadlines')}")
        g = lk.get("gcs") or {}
        if g.get("url"):
            print(f"  ground st.   {g['url']}: {(g.get('stats') or {}).get('tx', 0)} messages sent")
        print(f"  run dir      {out_dir}")
    # the exit status tells whether the mission was flown as asked (summary.json: completed, reason)
    if not summary.get("completed"):
        why = " ".join(str(summary.get("reason") or "see the run directory").split())   # one line
        sys.stderr.write(f"hopfield-auv: error: mission over {cfg.link} not completed: {why} (run dir {out_dir})\n")
        return 2 if summary.get("startup_failed") else 1
    return 0


def _budget_lines(bud) -> list:
    """The budgets of a board run (:func:`hil_bridge.pil.run.run_budgets`) as short lines, each with its goal."""
    ok = bud.get("within_goals", {})
    goals = bud.get("goals", {})
    mark = lambda key: "" if key not in ok else (" ok" if ok[key] else " OVER")  # noqa: E731
    out = [f"{bud.get('board')} ({bud.get('cpu')}), {bud.get('target')}"]
    if "flash_bytes" in bud:
        out.append(f"flash {bud['flash_bytes']} B (goal <= {goals.get('flash_bytes_max')}){mark('flash')}, RAM "
                   f"{bud['ram_bytes']} B (goal <= {goals.get('ram_bytes_max')}){mark('ram')}")
    st = bud.get("stack")
    if st:
        out.append(f"stack high water {st['high_water_bytes']} of {st['size_bytes']} B{mark('stack')}")
    ins = bud.get("instructions_per_step")
    if ins and ins.get("mean") is not None:
        g = goals.get("instructions_per_step_max")
        cpu = bud.get("cpu_share", {})
        out.append(f"instructions per step mean {ins['mean']:.0f} worst {ins['worst']} (resolution {ins['resolution']}"
                   f"; goal {'<= ' + str(g) if g else 'none for this build'}){mark('instructions_per_step')}; "
                   f"CPU share at {cpu.get('rate_hz', 0):g} Hz on {cpu.get('clock_hz', 0) / 1e6:g} MHz: mean "
                   f"{100 * cpu['mean']:.2f} %, worst {100 * cpu['worst']:.2f} % ({bud.get('unit')})")
    if bud.get("budget_error"):
        out.append(bud["budget_error"])
    return out


#: argparse type of --sweep-look-ahead: checked now, kept as text (``_run_sweep`` expands it)
_sweep_arg = A.checked_by(lambda text: _sweep_values(text), "A:B:STEP", drop="--sweep-look-ahead ")


def _sweep_values(text):
    try:
        a, b, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--sweep-look-ahead takes A:B:STEP in ft, got {text!r}") from None
    if not (0 <= a <= b and step > 0 and all(math.isfinite(v) for v in (a, b, step))):
        raise ValueError(f"--sweep-look-ahead needs 0 <= A <= B and STEP > 0, got {text!r}")
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    if n > 50:
        raise ValueError(f"--sweep-look-ahead {text} gives {n} runs; at most 50")
    return [a + i * step for i in range(n)]


def _run_sweep(args, cfg: MissionConfig) -> int:
    """One in-process run per following range R0; the table the thesis reports in ch. IV.D.4."""
    from hil_bridge.scenarios.missions import r0_sweep

    if cfg.link != "inproc" or args.look_ahead is not None:
        raise ValueError("--sweep-look-ahead runs in-process and sets --look-ahead itself")
    values = _sweep_values(args.sweep_look_ahead)
    # no ground-station endpoint and no parameter file in a sweep: only the flags' parameters
    rows = r0_sweep(values, kind=cfg.replace(mavlink="none", signing_key=None, home=None, param_file=None))
    best = min(rows, key=lambda r: r["range_mean_ft"])
    best_f = min(rows, key=lambda r: r["follow_err_mean_ft"])
    out = {"mission": args.name, "sweep": "look_ahead_ft", "rows": rows, "best_range_mean_r0_ft": best["r0_ft"],
           "best_follow_err_mean_r0_ft": best_f["r0_ft"]}
    if args.plot:
        from hil_bridge.plots.mission_plots import plot_r0_sweep
        plot_r0_sweep(rows, args.plot)
        out["files"] = [args.plot]
    if args.json:
        print(dumps(out))
        return 0
    print(f"{args.name}: following-range sweep ({len(rows)} runs of {args.duration:g} s)")
    print("   R0 ft   range mean   range max   follow err mean   cross-track mean")
    for r in rows:
        print(f"  {r['r0_ft']:6.1f}   {r['range_mean_ft']:10.2f}   {r['range_max_ft']:9.2f}   "
              f"{r['follow_err_mean_ft']:15.2f}   {r['cross_track_mean_ft']:16.2f}")
    print(f"  smallest mean range at R0 = {best['r0_ft']:g} ft; smallest mean error to the following point at "
          f"R0 = {best_f['r0_ft']:g} ft (thesis: 6 ft)")
    return 0


def run(args) -> int:
    """Fly the mission; print a short report or JSON."""
    from hil_bridge.scenarios.missions import run_mission

    # single values are checked by the argument types (commands/_args.py), the rest once here
    cfg = MissionConfig.from_args(args)
    if args.sweep_look_ahead is not None:
        return _run_sweep(args, cfg)
    if cfg.link != "inproc":
        return _run_nodes(args, cfg)
    if args.out and os.path.isdir(args.out):
        from hil_bridge.nodes.orchestrator import clear_run_files
        clear_run_files(args.out)        # no figure or CSV of an earlier run stays beside this run's
    n_ticks = cfg.ticks
    summary, res = run_mission(cfg, progress=n_ticks > 20000 or not args.json)
    from firmware_py.vehicle import Mode
    from hil_bridge.nodes.orchestrator import mission_completion
    completed, why = mission_completion(nodes_ok=True, final_mode=Mode(int(res.telem("mode")[-1])).name,
                                        resolve_time_s=summary.get("resolve_time_s"), ticks=res.ticks,
                                        ticks_planned=n_ticks)
    summary.update({"completed": completed, "reason": why})
    files = []
    if args.out:
        from hil_bridge.plots.mission_plots import plot_mission, write_csv
        os.makedirs(args.out, exist_ok=True)
        files.append(write_csv(res, os.path.join(args.out, "ticks.csv")))
        files += plot_mission(res, summary, args.out)
        with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as fh:
            dump(summary, fh, indent=1)
        files.append(os.path.join(args.out, "summary.json"))
    if args.plot:
        from hil_bridge.plots.mission_plots import plot_mission_figure
        plot_mission_figure(res, summary, args.plot)
        files.append(args.plot)
    summary["files"] = files
    if args.json:
        print(dumps(summary))
    else:
        _print_summary(summary, files)
        if summary.get("gcs"):
            print(f"  ground st.   {summary['gcs']['url']}: {summary['gcs']['stats'].get('tx', 0)} messages sent")
    if not summary["completed"]:
        sys.stderr.write(f"hopfield-auv: error: mission not completed: {summary['reason']}\n")
        return 1
    return 0


def _print_summary(summary, files) -> None:
    r = summary["range_ft"]
    link = summary["link"] if isinstance(summary["link"], str) else summary["link"].get("name", "can")
    print(f"mission {summary['mission']} ({summary['target']}, link {link}, {summary['ticks']} ticks, "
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
