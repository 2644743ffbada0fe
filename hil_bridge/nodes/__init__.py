"""HIL bench nodes: plant and firmware processes on a CAN bus, and the orchestrator that runs both.

- :func:`hil_bridge.nodes.orchestrator.run_mission_can`: the main job (hub, both processes, run directory);
- :func:`hil_bridge.nodes.plant_node.run_plant_node`, :func:`hil_bridge.nodes.firmware_node.run_firmware_node`:
  the node loops (``hopfield-auv plant`` / ``hopfield-auv firmware``);
- :mod:`hil_bridge.nodes.common`: the node configuration (a MissionConfig plus the node's own bounds) and the
  run-directory files; :mod:`hil_bridge.nodes.gcs_host`: the vehicle's ground-station endpoint between ticks.
"""
