"""The nodes' CAN endpoints: :mod:`hil_bridge.links.can_link`'s, sending each tick's frame group in one write.

A group (HIL_SYNC + the sensor frames; the actuator frames; status + theta frames) goes to the bus with one
``send_many`` call when the bus has one (:class:`hil_bridge.can.remote.FastRemoteBus`: one ``sendall``
for the group), frame by frame otherwise (socketcan, virtual). Frames, order, counting and logging are
those of the base endpoints.
"""
from __future__ import annotations

import time

from hil_bridge.links.can_link import BusLost, FirmwareCanEndpoint, PlantCanEndpoint, cycle_ticks  # noqa: F401

__all__ = ["PlantEndpoint", "FirmwareEndpoint", "cycle_ticks"]


class _GroupSend:
    """Mixin: ``_send(msgs)`` with one ``bus.send_many`` when the bus offers it."""

    def _send(self, msgs):
        send_many = getattr(self.bus, "send_many", None)
        if send_many is None:
            return super()._send(msgs)
        try:
            send_many(msgs)
        except Exception as exc:  # hub gone: BrokenPipeError, ConnectionError, WebsocketClosed ...
            raise BusLost(f"bus send failed: {type(exc).__name__}: {exc}".strip().rstrip(":")) from None
        tr, log = self.traffic, self.log
        for m in msgs:
            tr.add(m)
            if log is not None:
                self._pending.append((self.clock(), False, m.arbitration_id, bytes(m.data), m.is_fd))


class PlantEndpoint(_GroupSend, PlantCanEndpoint):
    """:class:`~hil_bridge.links.can_link.PlantCanEndpoint`; HIL_SYNC and the sensor frames in one write."""

    def send_tick(self, tick: int, sensors, reset: bool = False, run: bool = True, send_sensors: bool = True,
                  mutate=None):
        """HIL_SYNC then the sensor frames of ``tick`` (one group; see the base class)."""
        self._sync[1] = 1.0 if reset else 0.0
        self._sync[2] = 1.0 if run else 0.0
        msgs = list(self.tx_sync.encode(self._sync, tick))
        if send_sensors:
            sens = self.tx_sensor.encode(sensors, tick)
            if mutate is not None:
                mutate(tick, sens)
            msgs += sens
        self._send(msgs)
        self.t_sensors_sent = time.perf_counter()


class FirmwareEndpoint(_GroupSend, FirmwareCanEndpoint):
    """:class:`~hil_bridge.links.can_link.FirmwareCanEndpoint` with :meth:`send_telemetry` (one group)."""

    def send_telemetry(self, tick: int, mode: int, fault_bits: int, overflow: int, theta=None):
        """The status frames and (``theta`` given) the three THETA_* frames of ``tick``, one write."""
        msgs = list(self._status_frames(tick, mode, fault_bits, overflow))
        if theta is not None:
            msgs += self.tx_theta.encode(theta, tick)
        self._send(msgs)

