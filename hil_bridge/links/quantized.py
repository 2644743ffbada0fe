"""In-process link with the CAN wire's quantisation (the bit-exact reference of a lockstep CAN run).

Over CAN every sensor and actuator value is saturated to its DBC range, the Euler angles are wrapped to
[-pi, pi] and each value is rounded to its signal's resolution; :func:`hil_bridge.can.codec.quantize`
gives exactly the values a receiver decodes. This link applies it at both directions, so
``run_lockstep(..., link=QuantizedInprocLink())`` is what a lockstep run over CAN must reproduce.

A non-finite value would make the transmitter send a reserved raw value that every receiver rejects;
here a sensor vector with a non-finite quantised value is delivered as "not fresh", and an actuator
vector with one keeps the last good values of that field (the receiver keeps the last accepted frame).
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py.targets.registry import get_target
from hil_bridge.can.codec import quantize, wire_real
from hil_bridge.runner import InProcessLink

__all__ = ["QuantizedInprocLink"]


class QuantizedInprocLink(InProcessLink):
    """Arrays passed through :func:`~hil_bridge.can.codec.quantize` into preallocated buffers.

    Parameters
    ----------
    drop_sensor_ticks : iterable of int, optional
        Ticks whose sensor frame is lost (fault injection, as :class:`hil_bridge.runner.InProcessLink`).
    target : Target, optional
        The firmware's target: its conversions of the physical values (:func:`~hil_bridge.can.codec.wire_real`:
        the f32 targets decode sensors and encode actuators in float32, as their C build); default double.
    """

    name = "inproc-quantized"

    def __init__(self, drop_sensor_ticks=(), target=None):
        super().__init__(drop_sensor_ticks)
        self.real = "double" if target is None else wire_real(get_target(target))
        self._sq = np.zeros(14)
        self._aq = np.zeros(5)
        self._s_ok = False

    def send_sensors(self, tick, sensors):
        quantize("sensor", sensors, out=self._sq, rx_real=self.real)
        ok = True
        for i in range(14):
            if math.isnan(self._sq[i]):
                ok = False
        if ok:
            self._s[:] = self._sq
        self._s_ok = ok
        self._s_tick = tick
        self.sensor_frames += 1

    def recv_sensors(self, tick):
        fresh, s = super().recv_sensors(tick)
        return fresh and self._s_ok, s

    def send_actuators(self, tick, act):
        quantize("actuator", act, out=self._aq, tx_real=self.real)
        for i in range(5):
            if not math.isnan(self._aq[i]):
                self._a[i] = self._aq[i]
        self._a_tick = tick
        self.actuator_frames += 1
