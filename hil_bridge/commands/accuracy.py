"""``hopfield-auv accuracy``: run the f64 reference and each hardware target on one scenario and compare."""
from __future__ import annotations

import json
import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run", "parse_word_lengths"]


def parse_word_lengths(text: str) -> list:
    """'12:32' -> [12..32]; '16,24,32' -> [16, 24, 32] (each 8..32)."""
    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":"))
            ws = list(range(a, b + 1))
        else:
            ws = [int(v) for v in text.split(",") if v]
    except ValueError:
        raise ValueError(f"--word-lengths must be A:B or a comma list of integers, got {text!r}") from None
    if not ws or any(not 8 <= w <= 32 for w in ws):
        raise ValueError(f"--word-lengths must lie in 8..32 bits, got {text!r}")
    return ws


#: argparse type of --word-lengths: checked now, kept as text (``run`` expands it)
_word_lengths_arg = A.checked_by(parse_word_lengths, "word lengths", drop="--word-lengths ")


def add_parser(p) -> None:
    """Arguments of ``accuracy``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mission", choices=("waypoints", "schedule"), help="thesis AUV mission (default waypoints)")
    g.add_argument("--study", choices=("network", "first-order", "linear", "pendulum"), help="single-channel study")
    p.add_argument("--targets", default="f32,fx32,fx16,analog", type=A.targets,
                   help="comma list of f32, fxW (W 8..32), analog, c-f32, c-fx32 (the C builds)")
    p.add_argument("--word-lengths", type=_word_lengths_arg, help="sweep fixed-point word lengths, e.g. 12:32")
    p.add_argument("--duration", type=A.number(0.0, 1e5, lo_open=True, unit="s"), help="run length (s)")
    p.add_argument("--margin", type=A.number(1.0, 1e3), default=2.0, help="range-analysis headroom factor (1..1000)")
    p.add_argument("--integrator", choices=("implicit", "euler", "rk4"), default=None,
                   help="fixed-point Hopfield sub-steps (default: implicit for missions, the study's integrator else euler)")
    p.add_argument("--json", action="store_true", help="print one JSON object (keyed by target) as the last line")
    p.add_argument("--plot", metavar="FILE.png", type=A.out_file(".png"),
                   help="write the figure: mission: XY tracks, position divergence, "
                   "word-length sweep; study: theta vs time per target")


def run(args) -> int:
    """Run the comparison; print a table or JSON."""
    from firmware_py.targets.registry import get_target
    from hil_bridge.scenarios import accuracy

    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    for t in targets:
        get_target(t)
        if t == "f64":
            raise ValueError("f64 is the reference; list the targets to compare (f32, fx32, fx16, analog)")
    ws = parse_word_lengths(args.word_lengths) if args.word_lengths else None
    series = {} if args.plot else None

    def progress(name):
        if not args.json:
            sys.stderr.write(f"  running {name}\n")
    if args.study:
        kw = {"duration": args.duration} if args.duration else {}
        rep = accuracy.study_accuracy(args.study, targets, ws, margin=args.margin, integrator=args.integrator,
                                      series=series, **kw)
        head = f"study {args.study}"
        if args.plot:
            from hil_bridge.plots.accuracy_plots import plot_study_accuracy
            plot_study_accuracy(series, args.plot, title=f"accuracy: study {args.study}, theta per target",
                                theta_true=rep.get("f64", {}).get("theta_true"))
    else:
        kind = args.mission or "waypoints"
        rep = accuracy.mission_accuracy(kind, targets, ws, duration=args.duration or 300.0, margin=args.margin,
                                        integrator=args.integrator, progress=progress, series=series)
        head = f"mission {kind}"
        if args.plot:
            from hil_bridge.plots.accuracy_plots import plot_mission_accuracy
            plot_mission_accuracy(rep, series, args.plot)
    if args.json:
        print(dumps(rep))
        return 0
    print(f"accuracy, {head}")
    for tg, r in rep.items():
        if tg == "word_length_sweep":
            print(f"  word-length sweep: smallest within tolerance: {r.get('min_word_bits_within_tol')}")
            for row in r["rows"]:
                print(f"    {row}")
            continue
        if r.get("available") is False:
            print(f"  {tg:7s} n/a: {r['reason']}")
            continue
        if "rails_free" in r:           # first-order study on the analog circuit
            for lab in ("rails_free", "unscaled", "scaled", "spice_source_5v_unscaled"):
                x = r[lab]
                print(f"  analog {lab:25s} k={x['volts_per_unit']:.4g} V/unit theta={[round(v, 5) for v in x['theta_final']]} "
                      f"converge={x['converge_time_s']} s rail_hits={x['rail_hits_total']} theta_saturated={x['theta_saturated']}")
            print(f"  analog scaling cost: {r['scaling_cost_s']} s (scaled vs rails-free)")
            continue
        keys = ("position_div_ft", "theta_rel_err_max", "rail_hits", "u_err_max", "u_err_max_lsb12", "theta_rel_err_final",
                "overflow_total", "metrics", "theta_final")
        parts = [f"{k}={r[k]}" for k in keys if k in r and not isinstance(r[k], dict)]
        if "actuator_err" in r:
            parts.append("max LSB12 " + ", ".join(f"{a}={v['max_lsb12']:.2f}" for a, v in r["actuator_err"].items()))
        print(f"  {tg:7s} " + "; ".join(parts) if parts else f"  {tg:7s} {json.dumps(r)[:300]}")
    return 0
