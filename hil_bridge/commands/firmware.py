"""``hopfield-auv firmware``: the vehicle firmware node of the HIL bench (sensor frames in, actuator out)."""
from __future__ import annotations

from hil_bridge.commands._run import node_command

__all__ = ["add_parser", "run"]

add_parser, run = node_command("firmware", "hil_bridge.nodes.firmware_node:run_firmware_node")
