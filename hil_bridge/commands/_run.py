"""The flags of a mission run, defined once for ``mission``, ``plant`` and ``firmware``; the node command shape.

Every flag has its converter of :mod:`hil_bridge.commands._args` (checked while parsing);
:meth:`hil_bridge.scenarios.config.MissionConfig.from_args` reads them by their argparse names and checks
what needs two flags.
"""
from __future__ import annotations

import importlib
import sys

from firmware_py.targets.registry import TARGETS, board_names
from hil_bridge.can.codec import FRAME_SETS
from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps
from hil_bridge.nodes.common import DEFAULT_HIL_PORT, config_from_args, parse_injections
from hil_bridge.nodes.gcs_host import DEFAULT_GCS_URL
from hil_bridge.scenarios.config import MISSIONS, NODE_LINKS, PIL_LINK, SYNC_MODES, TARGET_HELP

__all__ = ["add_run_arguments", "add_target_argument", "add_board_argument", "add_gcs_arguments", "node_command"]

#: wall-clock bounds of the node waits (s)
_NODE_WAIT_S = A.number(0.0, 3600.0, lo_open=True, unit="s")
_NODE_TIMEOUT_S = A.number(0.0, 60.0, lo_open=True, unit="s")
#: one ``--inject`` spec, checked by :func:`hil_bridge.nodes.common.parse_injections`
_inject = A.checked_by(lambda spec: parse_injections([spec]), "fault spec", read=A.text("a fault spec"),
                       drop="--inject ")


def add_run_arguments(p) -> None:
    """``--duration``, ``--ts``, ``--sync``, ``--time-scale`` and the CAN bus flags (mission command, both nodes)."""
    p.add_argument("--duration", type=A.MISSION_S, default=300.0, metavar="S", help="mission length (s, default 300)")
    p.add_argument("--ts", type=A.STEP_S, default=0.1, metavar="S",
                   help="firmware and plant step (s, default 0.1, 0.0001..1)")
    p.add_argument("--sync", choices=SYNC_MODES, default="lockstep",
                   help="lockstep (deterministic) or realtime (wall-clock timers at Ts); --link can or mavlink")
    p.add_argument("--time-scale", type=A.TIME_SCALE, default=1.0, metavar="K",
                   help="realtime K times faster than the wall clock (default 1, 0.01..1000)")
    p.add_argument("--can-interface", metavar="NAME", type=A.text("an interface name"),
                   help="python-can interface (default: CAN_INTERFACE / python-can config, else auto)")
    p.add_argument("--can-channel", metavar="CH", type=A.text("a channel"),
                   help="python-can channel (e.g. ws://127.0.0.1:PORT/)")
    p.add_argument("--can-frames", choices=FRAME_SETS, default=None,
                   help="CAN frame set: fd (default: CAN FD frames of up to 24 bytes, 2 sensor, 1 actuator, 1 status) "
                        "or classic (8 sensor, 3 actuator, 2 status 8-byte frames); the same signals and scaling; "
                        "both nodes must use the same")
    p.add_argument("--can-auth", metavar="KEYFILE", default=None, type=A.can_auth_key,
                   help="authenticate every CAN frame (SecOC style: freshness counter + HMAC-SHA256 truncated to 8 "
                        "bytes, in CAN FD frames of 24..48 bytes) with the shared key in KEYFILE (32 bytes or 64 hex "
                        "digits); frames without a valid MAC are rejected (reason auth)")


def add_target_argument(p) -> None:
    """``--target`` (the mission command, the firmware node): a registry target, parsed here once."""
    p.add_argument("--target", default="f64", metavar="TARGET", type=A.target, help=TARGET_HELP)


def add_board_argument(p) -> None:
    """``--board`` (the mission command, ``--link pil``): where the C firmware runs; checked against the target by
    :class:`~hil_bridge.scenarios.config.MissionConfig` (:func:`firmware_py.targets.registry.check_board`)."""
    p.add_argument("--board", choices=board_names(), default=None,
                   help="--link pil: the emulated board (QEMU) the C firmware runs on, or host (the host build of the "
                        "same C); default the target's first board: "
                        + ", ".join(f"{t.name} {' | '.join(t.boards)}" for t in TARGETS.values() if t.boards))


def add_gcs_arguments(p) -> None:
    """``--mavlink``, ``--signing-key``, ``--home``, ``--param-file``: the vehicle's ground-station endpoint."""
    p.add_argument("--mavlink", metavar="URL", default=DEFAULT_GCS_URL, type=A.mavlink_url(allow_none=True),
                   help=f"ground-station endpoint (pymavlink URL, default {DEFAULT_GCS_URL}; none: off)")
    p.add_argument("--signing-key", metavar="FILE", default=None, type=A.signing_key,
                   help="MAVLink 2 signing key (32 bytes or 64 hex digits): sign, reject unsigned; "
                        "signing timestamps kept in FILE.timestamps")
    p.add_argument("--home", metavar="LAT,LON[,ALT]", default=None, type=A.home,
                   help="home point of the local frame (deg, deg, m; default 36.6,-121.9,0 Monterey Bay)")
    p.add_argument("--param-file", metavar="FILE", default=None, type=A.param_file,
                   help="parameter file: loaded at boot when it exists; MAV_CMD_PREFLIGHT_STORAGE saves to it")


def _add_node_arguments(p, node: str) -> None:
    """Arguments of ``hopfield-auv plant`` and ``hopfield-auv firmware``."""
    p.add_argument("mission", nargs="?", default="waypoints", choices=MISSIONS,
                   help="thesis mission (Table 4-4 schedule or Table 4-5 waypoints; default waypoints)")
    links = NODE_LINKS + ((PIL_LINK,) if node == "plant" else ())
    p.add_argument("--link", choices=links, default="can",
                   help="plant <-> firmware link: CAN bus (default) or MAVLink HIL messages on UDP 127.0.0.1"
                        + ("; pil: the C firmware's serial line (TCP 127.0.0.1:--hil-port)" if node == "plant" else ""))
    p.add_argument("--hil-port", type=A.port, default=DEFAULT_HIL_PORT, metavar="PORT",
                   help=f"UDP port of --link mavlink on 127.0.0.1 (default {DEFAULT_HIL_PORT})"
                        + ("; TCP port of the firmware's serial line with --link pil" if node == "plant" else ""))
    add_run_arguments(p)
    p.add_argument("--out", metavar="DIR", default=".", type=A.out_dir,
                   help="run directory for the node's files (default .)")
    p.add_argument("--start-timeout", type=_NODE_WAIT_S, default=30.0, metavar="S",
                   help="bound on the wait for the other node (s, default 30)")
    p.add_argument("--json", action="store_true", help="print the node's result JSON as the last line")
    if node == "plant":
        p.add_argument("--inject", action="append", default=[], metavar="SPEC", type=_inject,
                       help="fault on purpose: stop-sensors:N, corrupt:N[:COUNT], replay:N[:COUNT], die:N "
                            "(tick N; repeatable)")
        p.add_argument("--actuator-timeout", type=_NODE_TIMEOUT_S, default=None, metavar="S",
                       help="lockstep bound on the wait for the actuator frames of a tick (s, default 2)")
        p.add_argument("--firmware-lost", type=_NODE_TIMEOUT_S, default=None, metavar="S",
                       help="realtime: end (status 1) after this long without any frame of the firmware "
                            "(s, default max(1 s, 10 periods)); lockstep uses --actuator-timeout")
        p.add_argument("--progress", action="store_true", help="progress on stderr")
        return
    add_target_argument(p)
    p.add_argument("--models", default="identified", metavar="identified|thesis|FILE.json", type=A.models,
                   help="initial channel models (identified on the plant, the thesis's fits, or a JSON file "
                        "{channel: [num, den]})")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", type=A.param_assignment,
                   help="parameter table override (repeatable)")
    p.add_argument("--tick-timeout", type=_NODE_TIMEOUT_S, default=None, metavar="S",
                   help="step without sensors after this long without HIL_SYNC (lockstep default 0.5 s, "
                        "realtime 3 periods)")
    p.add_argument("--sensor-wait", type=_NODE_TIMEOUT_S, default=None, metavar="S",
                   help="step without sensors this long after HIL_SYNC (lockstep default 0.25 s, realtime "
                        "0.75 period)")
    p.add_argument("--lost-ticks", type=A.integer(3, 1_000_000, why="the watchdog needs 3 ticks"), default=4,
                   metavar="N",
                   help="after a bus failure, step N ticks without sensors (FAILSAFE) before exiting (default 4)")
    p.add_argument("--plant-lost", type=_NODE_TIMEOUT_S, default=3.0, metavar="S",
                   help="end (status 1) after this long (wall clock) without any frame of the plant; until "
                        "then the vehicle holds FAILSAFE and recovers when the plant comes back (s, default 3)")
    add_gcs_arguments(p)


def node_command(node: str, runner: str):
    """``(add_parser, run)`` of the node command ``node`` (``"plant"`` or ``"firmware"``).

    ``runner`` is ``"module:function"`` of the node loop, ``function(cfg) -> (status, result)``, imported
    when the command runs.
    """
    def add_parser(p) -> None:
        _add_node_arguments(p, node)

    def run(args) -> int:
        mod, _, fn = runner.partition(":")
        status, result = getattr(importlib.import_module(mod), fn)(config_from_args(args, node))
        sys.stderr.write(f"hopfield-auv {node}: {result['reason']}\n")
        if args.json:
            print(dumps(result))
        return status

    add_parser.__doc__ = f"Arguments of ``{node}`` (bus, mission, sync, tick, duration, run directory, bounds)."
    run.__doc__ = f"Run the {node} node until the run ends; exit 0 when complete, 1 when it could not finish."
    return add_parser, run
