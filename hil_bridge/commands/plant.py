"""``hopfield-auv plant``: the AUV plant node of the HIL bench (sensor frames out, actuator frames in)."""
from __future__ import annotations

from hil_bridge.commands._args import PLANT_TYPES
from hil_bridge.commands._node import node_command

__all__ = ["add_parser", "run"]

add_parser, run = node_command("plant", PLANT_TYPES, "hil_bridge.nodes.plant_node:run_plant_node")
