"""MAVLink for the vehicle: ground-station endpoint, parameter and mission protocols, HIL link, file formats.

Modules (import what you need; pymavlink is only imported by the modules that talk MAVLink):

- :mod:`.geo`: local ft (x north, y east, z down) <-> WGS-84 lat/lon/alt about a configurable home;
- :mod:`.wpl`: QGC WPL 110 mission files and the mapping NAV_WAYPOINT item <-> :class:`Waypoint`;
- :mod:`.endpoint`: :class:`~.endpoint.VehicleEndpoint`, the vehicle side (telemetry streams, parameters,
  missions, commands, signing) hosted by the firmware node or the in-process runner;
- :mod:`.signing`: MAVLink 2 signing checked signature-first, timestamps persisted beside the key;
- :mod:`.modes`: the firmware modes in PX4's custom-mode layout, as stock ground stations name and set them;
- :mod:`.hil_link`: the plant <-> firmware messages over MAVLink (HIL_STATE_QUATERNION,
  HIL_ACTUATOR_CONTROLS) and the quantizing in-process twin;
- :mod:`.sim_vehicle`: the in-process runner with an endpoint at a realtime pace (tests, demos).
"""
import os as _os

_os.environ.setdefault("MAVLINK20", "1")   # before any pymavlink import below this package
