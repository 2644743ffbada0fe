"""Links between the plant node and the firmware node (see :class:`hil_bridge.runner.Link`).

- :mod:`~hil_bridge.links.endpoint`: the node endpoints' base (:class:`PlantEndpoint`,
  :class:`FirmwareEndpoint`): start-up, the waits for the sensors/actuators of a tick with their
  deadlines, drain, the deferred log; a link adds only send/receive/classify;
- :class:`PlantCanEndpoint`, :class:`FirmwareCanEndpoint`: the two ends of the CAN link, one per node
  process, with the lockstep/realtime frame protocol of :mod:`hil_bridge.links.can_link`;
- :mod:`~hil_bridge.links.mavlink_link`: the two ends of the MAVLink HIL link (``--link mavlink``);
- :class:`QuantizedInprocLink`: in-process, with the values quantised exactly as one trip over CAN
  (the reference a lockstep CAN run must reproduce bit for bit);
- :class:`CanLink`: both CAN ends in one process behind the runner's Link protocol (two bus clients);
- :func:`frame_bits_worst`, :func:`bus_load`: worst-case bit counts and bus load.
"""
from .can_link import (CanLink, FirmwareCanEndpoint, PlantCanEndpoint, CLASSIC_FRAMES_PER_S,  # noqa: F401
                       bus_load, frame_bits_worst, status_every)
from .endpoint import BusLost, FirmwareEndpoint, PlantEndpoint  # noqa: F401
from .quantized import QuantizedInprocLink  # noqa: F401

__all__ = ["QuantizedInprocLink", "CanLink", "PlantEndpoint", "FirmwareEndpoint", "PlantCanEndpoint",
           "FirmwareCanEndpoint", "BusLost", "frame_bits_worst", "bus_load", "status_every", "CLASSIC_FRAMES_PER_S"]
