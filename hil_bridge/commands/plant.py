"""``hopfield-auv plant``: the AUV plant node of the HIL bench (sensor frames out, actuator frames in)."""
from __future__ import annotations

from hil_bridge.commands._run import node_command

__all__ = ["add_parser", "run"]

add_parser, run = node_command("plant", "hil_bridge.nodes.plant_node:run_plant_node")
