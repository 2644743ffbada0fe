"""What ``hopfield-auv plant`` and ``hopfield-auv firmware`` share: one command shape for the two HIL nodes."""
from __future__ import annotations

import importlib
import sys

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["node_command"]


def node_command(node: str, types: dict, runner: str):
    """``(add_parser, run)`` of the node command ``node``.

    Parameters
    ----------
    node : {"plant", "firmware"}
    types : dict
        The node's own flag converters (:data:`~hil_bridge.commands._args.PLANT_TYPES`, ``FIRMWARE_TYPES``).
    runner : str
        ``"module:function"`` of the node loop, ``run(cfg) -> (status, result)`` (imported when run).
    """
    def add_parser(p) -> None:
        from hil_bridge.nodes.common import add_node_arguments
        add_node_arguments(p, node)
        A.set_types(p, {**A.NODE_TYPES, **types})     # every value checked while parsing

    def run(args) -> int:
        from hil_bridge.nodes.common import config_from_args

        mod, _, fn = runner.partition(":")
        status, result = getattr(importlib.import_module(mod), fn)(config_from_args(args, node))
        sys.stderr.write(f"hopfield-auv {node}: {result['reason']}\n")
        if args.json:
            print(dumps(result))
        return status

    add_parser.__doc__ = f"Arguments of ``{node}`` (bus, mission, sync, tick, duration, run directory, bounds)."
    run.__doc__ = f"Run the {node} node until the run ends; exit 0 when complete, 1 when it could not finish."
    return add_parser, run
