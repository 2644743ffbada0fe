"""``hopfield-auv trim``: trim and linearize the NPS AUV at a forward speed.

Prints the trim RPM, the three linear SISO transfer functions (rudder -> course rate, planes -> depth rate,
RPM -> surge; stern surfaces alone, as the reference's linear numbers) with their DC gains, and the steady
turn rate at full rudder from the nonlinear model (stern rudder 0.4 rad alone and with bow = -stern).
JSON (``--json``, last line): ``trim_rpm``, ``course``/``depth``/``surge`` ({num, den, dc_gain, poles}),
``full_rudder_turn_rate_rad_s`` ({stern_only, bow_opposite}), ``bow_opposite`` (the course and depth models
with bow = -stern) and ``full_rudder_turn`` (speed and attitude in the turns).
"""
from __future__ import annotations

import math

from hil_bridge.commands import _args as A
from hil_bridge.commands.sysid import SPEED_FPS
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run"]


def add_parser(p) -> None:
    """Arguments of ``trim``."""
    p.add_argument("--speed", type=SPEED_FPS, required=True, help="forward speed, ft/s (at most 3.4)")
    p.add_argument("--zg", type=A.number(0.0, 1.0, lo_open=True, unit="ft"), default=0.0864,
                   help="centre of gravity below buoyancy, ft (0.0864 thesis depth gain, 0.0806 pure scaling)")
    p.add_argument("--bow-rudder", choices=("mirror", "drag_only"), default="mirror",
                   help="bow-rudder yaw authority assumption (default mirror of the stern rudder)")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def _poly(c):
    n = len(c) - 1
    terms = []
    for i, v in enumerate(c):
        k = n - i
        terms.append(f"{v:.5g}" + ("" if k == 0 else (" s" if k == 1 else f" s^{k}")))
    return " + ".join(terms).replace("+ -", "- ")


def run(args) -> int:
    """Trim, linearize, steady turns; print a report (and JSON)."""
    from sim_plant.auv import nps_auv
    from sim_plant.trim import channel_transfer_functions, steady_turn

    params = nps_auv(zG_ft=args.zg, bow_rudder=args.bow_rudder)
    tf = channel_transfer_functions(params, args.speed)
    tfb = channel_transfer_functions(params, args.speed, bow="opposite")
    turn_s = steady_turn(params, args.speed, 0.4, bow="none")
    turn_b = steady_turn(params, args.speed, 0.4, bow="opposite")
    units = {"course": "rad/s per rad", "depth": "ft/s per rad", "surge": "ft/s per RPM"}
    print(f"trim at {args.speed:g} ft/s: {tf['trim_rpm']:.4f} RPM (zG {args.zg:g} ft, bow rudder {args.bow_rudder})")
    out = {"speed_fps": args.speed, "trim_rpm": tf["trim_rpm"]}
    for ch in ("course", "depth", "surge"):
        t = tf[ch]
        print(f"  {ch}: ({_poly(t['num'])}) / ({_poly(t['den'])});  DC {t['dc_gain']:.5g} {units[ch]}")
        out[ch] = {k: t[k] for k in ("num", "den", "dc_gain", "poles", "zeros")}
    out["bow_opposite"] = {}
    for ch in ("course", "depth"):
        t = tfb[ch]
        print(f"  {ch} with bow = -stern: DC {t['dc_gain']:.5g} {units[ch]}")
        out["bow_opposite"][ch] = {k: t[k] for k in ("num", "den", "dc_gain", "poles", "zeros")}
    print(f"  full rudder (0.4 rad) steady turn: stern alone {turn_s['turn_rate_rad_s']:.4f} rad/s "
          f"(u {turn_s['u_fps']:.3f} ft/s), bow = -stern {turn_b['turn_rate_rad_s']:.4f} rad/s "
          f"(u {turn_b['u_fps']:.3f} ft/s); thesis about pi/25 = {math.pi / 25:.4f}")
    out["full_rudder_turn_rate_rad_s"] = {"stern_only": turn_s["turn_rate_rad_s"],
                                          "bow_opposite": turn_b["turn_rate_rad_s"]}
    out["full_rudder_turn"] = {"stern_only": turn_s, "bow_opposite": turn_b}
    if args.json:
        print(dumps(out))
    return 0
