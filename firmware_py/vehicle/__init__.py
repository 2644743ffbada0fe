"""Vehicle firmware: vectors and enums (:mod:`.layout`), the pure step (:mod:`.control`), the application layer
(:mod:`.firmware`: parameter pick-up, commands, rebuild requests), the mission store and the task table."""
from .firmware import (COMMANDS, VehicleState, apply_mission, command, init, install_channel_images, pull_params,
                       rebuild_request, reset, step)
from .layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, TELEMETRY_INDEX, TELEMETRY_UNITS, Fault, Mode
from .mission import (MissionError, MissionStore, ScheduleRow, Waypoint, thesis_schedule, thesis_waypoints,
                      validate_schedule, validate_waypoints)

__all__ = ["Mode", "Fault", "VehicleState", "init", "reset", "step", "command", "pull_params", "rebuild_request",
           "install_channel_images", "apply_mission", "TELEMETRY_FIELDS", "TELEMETRY_UNITS", "TELEMETRY_INDEX",
           "SENSOR_FIELDS", "ACTUATOR_FIELDS", "COMMANDS", "MissionError", "MissionStore", "ScheduleRow", "Waypoint",
           "thesis_schedule", "thesis_waypoints", "validate_schedule", "validate_waypoints"]
