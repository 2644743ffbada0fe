"""Links between the plant node and the firmware node (see :class:`hil_bridge.runner.Link`).

- :class:`QuantizedInprocLink`: in-process, with the values quantised exactly as one trip over CAN
  (the reference a lockstep CAN run must reproduce bit for bit);
- :class:`PlantCanEndpoint`, :class:`FirmwareCanEndpoint`: the two ends of the CAN link, one per node
  process, with the lockstep/realtime frame protocol of :mod:`hil_bridge.links.can_link`;
- :class:`CanLink`: both ends in one process behind the runner's Link protocol (two bus clients);
- :func:`frame_bits_worst`, :func:`bus_load`: worst-case bit counts and bus load.
"""
from .can_link import (CanLink, FirmwareCanEndpoint, PlantCanEndpoint, BusLost, CLASSIC_FRAMES_PER_S,  # noqa: F401
                       bus_load, frame_bits_worst, status_every)
from .quantized import QuantizedInprocLink  # noqa: F401

__all__ = ["QuantizedInprocLink", "CanLink", "PlantCanEndpoint", "FirmwareCanEndpoint", "BusLost",
           "frame_bits_worst", "bus_load", "status_every", "CLASSIC_FRAMES_PER_S"]
