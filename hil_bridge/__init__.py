"""hil_bridge."""
