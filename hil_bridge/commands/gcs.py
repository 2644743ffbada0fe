"""``hopfield-auv gcs``: MAVLink ground-station monitor and command.

Without an action flag it shows the live terminal view (refreshing in place) until Ctrl-C or
``--duration``. Actions run in order and exit: ``--params`` lists every parameter, ``--set NAME=VALUE``
(repeatable) sets one, ``--upload FILE.waypoints|waypoints|schedule`` uploads a QGC WPL 110 file or a
built-in thesis mission (Table 4-5 / 4-4), ``--download FILE`` writes the vehicle's mission as QGC WPL,
``--arm``/``--disarm``, ``--mode STANDBY|MISSION``, ``--failsafe-test``, ``--save-params``. Add
``--monitor`` to watch afterwards.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from hil_bridge.commands import _args as A

__all__ = ["add_parser", "run"]


def _set_arg(text: str) -> tuple:
    """argparse type of --set: ``NAME=VALUE`` -> (NAME upper-case, VALUE as a finite float32-range number).

    The range of the parameter is the vehicle's to check (it answers a refusal); here only what cannot be
    sent: an empty or too long name (MAVLink param_id: 16 characters), a value that is not a finite REAL32.
    """
    name, sep, val = str(text).partition("=")
    name = name.strip().upper()
    try:
        v = float(val)
    except ValueError:
        v = None
    if not sep or not name or v is None:
        raise argparse.ArgumentTypeError(f"expects NAME=VALUE with a number, got {text!r}")
    if len(name) > 16:
        raise argparse.ArgumentTypeError(f"parameter names have at most 16 characters, got {text!r}")
    with np.errstate(over="ignore"):
        if not (math.isfinite(v) and np.isfinite(np.float32(v))):
            raise argparse.ArgumentTypeError(f"VALUE must be a finite number within float32 range, got {text!r}")
    return name, v


_set_arg.__name__ = "NAME=VALUE"


def add_parser(p) -> None:
    """Arguments of ``gcs``."""
    p.add_argument("--connect", default="udpin:127.0.0.1:14550", metavar="URL", type=A.mavlink_url(),
                   help="pymavlink connection (default udpin:127.0.0.1:14550)")
    p.add_argument("--signing-key", metavar="FILE", type=A.signing_key,
                   help="32-byte MAVLink 2 signing key (the vehicle's)")
    p.add_argument("--log", metavar="FILE.tlog", type=A.out_file(), help="record the received stream")
    p.add_argument("--home", metavar="LAT,LON[,ALT]", type=A.home, help="vehicle home point (default 36.6,-121.9,0)")
    p.add_argument("--plot", nargs="?", const="gcs_plot.png", metavar="FILE.png", type=A.out_file(".png"),
                   help="live plot (a window, or FILE.png rewritten every few seconds when headless)")
    p.add_argument("--duration", type=A.number(0.0, 1e6, lo_open=True, unit="s"), metavar="S",
                   help="stop the monitor after S seconds")
    p.add_argument("--timeout", type=A.number(0.0, 3600.0, lo_open=True, unit="s"), default=10.0, metavar="S",
                   help="wait for the vehicle (default 10 s)")
    p.add_argument("--params", action="store_true", help="list all parameters")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", type=_set_arg, help="set a parameter")
    p.add_argument("--upload", metavar="FILE|waypoints|schedule", type=A.wpl_or_builtin, help="upload a mission")
    p.add_argument("--download", metavar="FILE", type=A.out_file(), help="write the vehicle's mission as QGC WPL 110")
    p.add_argument("--arm", action="store_true", help="arm")
    p.add_argument("--disarm", action="store_true", help="disarm")
    p.add_argument("--mode", choices=("STANDBY", "MISSION"), help="set the vehicle mode")
    p.add_argument("--failsafe-test", action="store_true", help="trigger the failsafe test (DO_FLIGHTTERMINATION)")
    p.add_argument("--save-params", action="store_true", help="persist parameters (PREFLIGHT_STORAGE 1)")
    p.add_argument("--monitor", action="store_true", help="show the live view after the actions")


def _mission_items(spec, home):
    from firmware_py import vehicle
    from hil_bridge.mavlink.items import store_to_items
    from hil_bridge.mavlink.wpl import read_wpl
    if spec == "waypoints":
        return store_to_items(vehicle.MissionStore.waypoints(vehicle.thesis_waypoints()), home)
    if spec == "schedule":
        return store_to_items(vehicle.MissionStore.schedule(vehicle.thesis_schedule()), home)
    try:
        return read_wpl(spec)
    except OSError as exc:
        raise ValueError(f"--upload {spec}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"--upload {spec}: not a text file") from None


def run(args) -> int:
    """Connect, run the actions, monitor."""
    from hil_bridge.gcs.monitor import MISSION_RESULTS, GroundStation, run_monitor
    from hil_bridge.mavlink.endpoint import load_signing_key
    from hil_bridge.mavlink.geo import DEFAULT_HOME, parse_home

    sets = list(args.set)      # (NAME, value), checked by _set_arg
    home = parse_home(args.home) if args.home else DEFAULT_HOME
    key = None
    if args.signing_key:
        try:
            key = load_signing_key(args.signing_key)
        except OSError as exc:
            raise ValueError(f"--signing-key {args.signing_key}: {exc.strerror}") from None
    items = _mission_items(args.upload, home) if args.upload else None
    try:
        gs = GroundStation(args.connect, signing_key=key, log=args.log, home=home)
    except ConnectionError as exc:      # the socket: port in use, refused, no such address
        raise ValueError(f"--connect: {exc}") from None
    except OSError as exc:              # the tlog file
        raise ValueError(f"--log {args.log}: {exc.strerror or exc}") from None
    status = 0
    try:
        actions = bool(args.params or sets or items or args.download or args.arm or args.disarm or args.mode
                       or args.failsafe_test or args.save_params)
        if actions:
            if not gs.wait_vehicle(args.timeout):
                raise ValueError(f"no vehicle heartbeat on {args.connect} within {args.timeout:g} s")
        if args.params:
            for name, v in gs.list_params().items():
                print(f"{name:16s} {v:.7g}")
        for name, v in sets:
            ok, echo, why = gs.set_param(name, v)
            print(f"{name} = {echo if echo is not None else '-'}" + ("" if ok else f"  REFUSED: {why}"))
            status = status if ok else 1
        if items is not None:
            r = gs.upload(items)
            print(f"upload {len(items)} items: {MISSION_RESULTS.get(r, 'no answer')}")
            status = status if r == 0 else 1
        if args.download:
            from hil_bridge.mavlink.wpl import write_wpl
            got = gs.download()
            write_wpl(args.download, got)
            print(f"downloaded {len(got)} items to {args.download}")
        for flag, cmd, params in ((args.arm, 400, (1,)), (args.disarm, 400, (0,)),
                                  (args.mode == "STANDBY", 176, (1, 4, 3)), (args.mode == "MISSION", 176, (1, 4, 4)),
                                  (args.failsafe_test, 185, (1,)), (args.save_params, 245, (1,))):
            if flag:
                r = gs.command(cmd, *params)
                names = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED"}
                print(f"command {cmd}: {names.get(r, 'no answer')}")
                gs.update(0.2)
                if r != 0:
                    status = 1
                    if gs.texts:
                        print(f"  {gs.texts[-1]}")
        if not actions or args.monitor:
            run_monitor(gs, duration=args.duration, plot=args.plot)
    except (TimeoutError, ConnectionError) as exc:
        # the vehicle stopped answering mid-session: the run failed, the input was fine (exit 1)
        sys.stderr.write(f"hopfield-auv: error: {args.connect}: {(str(exc) or type(exc).__name__).splitlines()[0]}\n")
        status = 1
    finally:
        gs.close()
    sys.stdout.flush()
    return status
