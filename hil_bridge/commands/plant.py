"""``hopfield-auv plant``: the AUV plant node of the HIL bench (sensor frames out, actuator frames in)."""
from __future__ import annotations

import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run"]


def add_parser(p) -> None:
    """Arguments of ``plant`` (bus, mission, sync, time scale, tick, duration, run directory, faults)."""
    from hil_bridge.nodes.common import add_node_arguments
    add_node_arguments(p, "plant")
    A.set_types(p, {**A.NODE_TYPES, **A.PLANT_TYPES})     # every value checked while parsing


def run(args) -> int:
    """Run the plant node until the run ends; exit 0 when complete, 1 when it could not finish."""
    from hil_bridge.nodes.common import config_from_args
    from hil_bridge.nodes.plant_node import run_plant_node

    cfg = config_from_args(args, "plant")
    status, result = run_plant_node(cfg)
    sys.stderr.write(f"hopfield-auv plant: {result['reason']}\n")
    if args.json:
        print(dumps(result))
    return status
