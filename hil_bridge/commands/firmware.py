"""``hopfield-auv firmware``: the vehicle firmware node of the HIL bench (sensor frames in, actuator out)."""
from __future__ import annotations

from hil_bridge.commands._args import FIRMWARE_TYPES
from hil_bridge.commands._node import node_command

__all__ = ["add_parser", "run"]

add_parser, run = node_command("firmware", FIRMWARE_TYPES, "hil_bridge.nodes.firmware_node:run_firmware_node")
