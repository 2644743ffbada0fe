"""``hopfield-auv image``: build a firmware image and write it as JSON, a C header, and/or the standalone C
firmware image (``--firmware DIR``: fw_image.h + fw_image.c for ``firmware_py/c/fw.h``)."""
from __future__ import annotations

import json
import sys

from hil_bridge.commands import _args as A

__all__ = ["add_parser", "run"]

_KINDS = ("waypoints", "schedule", "linear", "pendulum")


def add_parser(p) -> None:
    """Arguments of ``image``."""
    p.add_argument("name", choices=_KINDS,
                   help="vehicle firmware for a thesis mission, or the channel of a study (linear, pendulum)")
    p.add_argument("--ts", type=A.STEP_S, default=None,
                   help="sample time (s, 0.0001..1); default the mission's / study's")
    p.add_argument("--models", choices=("identified", "thesis"), default="identified",
                   help="initial AUV channel models (missions)")
    p.add_argument("--json", metavar="FILE", type=A.out_file(),
                   help="write the image as JSON (channel images round-trip exactly)")
    p.add_argument("--header", metavar="FILE.h", type=A.out_file(),
                   help="write a C99 header (exact hex-float constants)")
    p.add_argument("--firmware", metavar="DIR", type=A.out_dir,
                   help="write the standalone C firmware image fw_image.h + fw_image.c into DIR (missions; needs "
                        "--target of a C-shell build)")
    p.add_argument("--target", type=A.target, default=None,
                   help="the C build of --firmware: a target whose whole vehicle step is C (c_shell in the registry)")


def _study_image(name, ts):
    from firmware_py.design import ChannelSpec, build_image
    from sim_plant.linear_plants import InvertedPendulum, depth_model_tf
    if name == "linear":
        num, den = depth_model_tf(3.0)
        spec = ChannelSpec(n_order=3, ref_bw_rad_s=1.0, obs_bw_rad_s=2.0, theta0=(0.1,) * 7, model_num=tuple(num),
                           model_den=tuple(den), gp_beta=0.2, ts_s=ts or 0.1)
    else:
        num, den = InvertedPendulum().linearization()
        spec = ChannelSpec(n_order=2, ref_bw_rad_s=1.0, obs_bw_rad_s=4.0, theta0=(0.1,) * 5, model_num=tuple(num),
                           model_den=tuple(den), gp_beta=0.5, lam=16e10, ts_s=ts or 0.02, u_min=-30.0, u_max=30.0)
    return build_image(spec)


def _firmware(args) -> int:
    """``--firmware DIR --target T``: the standalone C image of the mission's C-shell vehicle state."""
    from firmware_py.targets.registry import TARGETS
    shells = ", ".join(t.name for t in TARGETS.values() if t.c_shell)
    if not args.firmware:
        raise ValueError("--target: only with --firmware DIR")
    if args.json or args.header:
        raise ValueError("--firmware: write --json/--header and --firmware in separate calls")
    if args.name not in ("waypoints", "schedule"):
        raise ValueError(f"--firmware: a firmware image is a vehicle's (waypoints or schedule), not {args.name!r}")
    if args.target is None or not args.target.c_shell:
        got = "none" if args.target is None else args.target.name
        raise ValueError(f"--target: --firmware needs a C-shell build ({shells}), got {got!r}")
    from firmware_py.design.fw_image import write_firmware_image
    from hil_bridge.scenarios.missions import mission_setup
    _, _, fw = mission_setup(args.name, args.ts or 0.1, args.target.name, args.models)
    try:
        paths = write_firmware_image(fw, args.firmware)
    except OSError as exc:
        raise ValueError(f"cannot write {args.firmware}: {exc.strerror}") from None
    for p in paths:
        sys.stdout.write(f"wrote {p}\n")
    return 0


def run(args) -> int:
    """Build the image; write the requested files."""
    from firmware_py.design.export_c import channel_header, vehicle_header
    if not (args.json or args.header or args.firmware):
        raise ValueError("give --json FILE, --header FILE.h and/or --firmware DIR")
    if args.firmware or args.target is not None:
        return _firmware(args)
    if args.name in ("linear", "pendulum"):
        image = _study_image(args.name, args.ts)
        text_json = image.to_json()
        text_h = channel_header(image, args.name)
    else:
        from hil_bridge.scenarios.missions import mission_setup
        _, image, _ = mission_setup(args.name, args.ts or 0.1, "f64", args.models)
        text_json = json.dumps({"ts_s": image.ts_s, "target": image.target, "mission_kind": image.mission_kind,
                                "segments": image.segments.tolist(), "params": image.params.to_dict(),
                                "channels": {ch: json.loads(ci.to_json()) for ch, ci in image.channels.items()}},
                               sort_keys=True, allow_nan=False)     # strict JSON; never a bare NaN
        text_h = vehicle_header(image, "auv")
    for path, text in ((args.json, text_json), (args.header, text_h)):
        if path:
            try:
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(text)
            except OSError as exc:
                raise ValueError(f"cannot write {path}: {exc.strerror}") from None
            sys.stdout.write(f"wrote {path}\n")
    return 0
