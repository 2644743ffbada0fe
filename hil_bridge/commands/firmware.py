"""``hopfield-auv firmware``: the vehicle firmware node of the HIL bench (sensor frames in, actuator out)."""
from __future__ import annotations

import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run"]


def add_parser(p) -> None:
    """Arguments of ``firmware`` (bus, mission, sync, target, tick, duration, run directory, timeouts)."""
    from hil_bridge.nodes.common import add_node_arguments
    add_node_arguments(p, "firmware")
    A.set_types(p, {**A.NODE_TYPES, **A.FIRMWARE_TYPES})     # every value checked while parsing


def run(args) -> int:
    """Run the firmware node until the plant stops the run or falls silent."""
    from hil_bridge.nodes.common import config_from_args
    from hil_bridge.nodes.firmware_node import run_firmware_node

    cfg = config_from_args(args, "firmware")
    status, result = run_firmware_node(cfg)
    sys.stderr.write(f"hopfield-auv firmware: {result['reason']}\n")
    if args.json:
        print(dumps(result))
    return status
