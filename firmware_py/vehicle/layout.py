"""Vehicle firmware layout: the sensor, actuator and telemetry vectors and the Mode and Fault enums.

Shared by the Python step, the application layer, the C vehicle shell (its header is generated from these) and
the links. A leaf: it imports nothing of ``firmware_py``, so every room may import it without a cycle.
"""
from __future__ import annotations

import enum

__all__ = ["SENSOR_FIELDS", "ACTUATOR_FIELDS", "TELEMETRY_FIELDS", "TELEMETRY_UNITS", "TELEMETRY_INDEX", "Mode",
           "Fault"]

#: sensor vector order (as :data:`sim_plant.sensors.SENSOR_FIELDS`, which the firmware may not import; a test
#: holds the two equal)
SENSOR_FIELDS = ("u_fps", "v_fps", "w_fps", "p_rps", "q_rps", "r_rps", "x_ft", "y_ft", "z_ft", "phi_rad",
                 "theta_rad", "psi_rad", "zdot_fps", "psidot_rps")
#: actuator vector order
ACTUATOR_FIELDS = ("stern_rudder_rad", "bow_rudder_rad", "stern_planes_rad", "bow_planes_rad", "shaft_rpm")


class Mode(enum.IntEnum):
    """Vehicle modes."""

    BOOT = 0
    STANDBY = 1
    MISSION = 2
    FAILSAFE = 3


class Fault(enum.IntFlag):
    """Fault bits (``state.faults_active`` force FAILSAFE; ``state.faults_latched`` keep history)."""

    NONE = 0
    SENSOR_LOSS = 1        # WD_STALE_TICKS ticks without a usable frame (active)
    SENSOR_STALE = 2       # a tick without a fresh frame (latched only)
    SENSOR_NONFINITE = 4   # a frame with NaN/inf (latched only)
    SENSOR_RANGE = 8       # a frame outside the SNS_* limits (latched only)
    TEST = 16              # failsafe_test command (active until reset)
    CHANNEL = 32           # a DAC channel produced a non-finite control (active until reset)
    SENSOR_JUMP = 64       # a frame whose change from the last good one breaks the per-tick physics bounds (latched only)
    LINK_CONFLICT = 128    # the link saw a second sender on one frame ID (active until reset; set by the node)


def _telemetry_table():
    # (name, unit) in telemetry order: the vehicle state, then 8 values per channel, the actuators, the counters
    t = [("tick", "1"), ("t_s", "s"), ("mission_t_s", "s"), ("mode", "enum"), ("armed", "bool"),
         ("faults_active", "bits"), ("faults_latched", "bits"), ("x_ft", "ft"), ("y_ft", "ft"), ("z_ft", "ft"),
         ("psi_rad", "rad"), ("u_fps", "ft/s"), ("ref_x_ft", "ft"), ("ref_y_ft", "ft"), ("ref_z_ft", "ft"),
         ("ref_psi_rad", "rad"), ("ref_u_fps", "ft/s"), ("ref_r_rps", "rad/s"), ("ref_zdot_fps", "ft/s"),
         ("err_x_ft", "ft"), ("err_y_ft", "ft"), ("err_psi_rad", "rad"), ("err_z_ft", "ft"), ("range_ft", "ft"),
         ("u_cmd_fps", "ft/s"), ("r_cmd_rps", "rad/s"), ("zdot_cmd_fps", "ft/s")]
    for ch, yu, uu in (("crs", "rad/s", "rad"), ("dep", "ft/s", "rad"), ("spd", "ft/s", "RPM")):
        t += [(f"{ch}_h1", "1"), (f"{ch}_k1", "1"), (f"{ch}_gp", "1"), (f"{ch}_y", yu), (f"{ch}_y_model", yu),
              (f"{ch}_track_err", yu), (f"{ch}_u_raw", uu), (f"{ch}_sat", "-1/0/1")]
    t += [("act_" + n, "RPM" if n == "shaft_rpm" else "rad") for n in ACTUATOR_FIELDS]
    t += [("adapting", "bool"), ("input_rejects", "count"), ("stale_ticks", "count"), ("watchdog_trips", "count"),
          ("gp_bound_hits", "count"), ("sat_freezes", "count"), ("overflow_count", "count"), ("mission_index", "1"),
          ("rebuild_pending", "bool"), ("param_version", "1")]
    return t


#: telemetry vector names (units in :data:`TELEMETRY_UNITS`)
TELEMETRY_FIELDS = tuple(n for n, _ in _telemetry_table())
TELEMETRY_UNITS = tuple(u for _, u in _telemetry_table())
TELEMETRY_INDEX = {n: i for i, n in enumerate(TELEMETRY_FIELDS)}
