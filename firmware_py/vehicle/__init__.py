"""Vehicle firmware: modes and watchdog, path follower, three DAC channels, mission store, telemetry."""
from .firmware import (ACTUATOR_FIELDS, COMMANDS, SENSOR_FIELDS, TELEMETRY_FIELDS, TELEMETRY_INDEX,
                       TELEMETRY_UNITS, Fault, Mode, VehicleState, apply_mission, apply_params, command, init,
                       reset, step)
from .mission import (MissionError, MissionStore, ScheduleRow, Waypoint, thesis_schedule, thesis_waypoints,
                      validate_schedule, validate_waypoints)

__all__ = ["Mode", "Fault", "VehicleState", "init", "reset", "step", "command", "apply_params", "apply_mission",
           "TELEMETRY_FIELDS", "TELEMETRY_UNITS", "TELEMETRY_INDEX", "SENSOR_FIELDS", "ACTUATOR_FIELDS",
           "COMMANDS", "MissionError", "MissionStore", "ScheduleRow", "Waypoint", "thesis_schedule",
           "thesis_waypoints", "validate_schedule", "validate_waypoints"]
