"""Shadow measurement: how far the f32 firmware's actuators are from f64's, in wire steps, on the same frames.

f64 flies the 300 s waypoint mission over the wire (:class:`~hil_bridge.links.quantized.QuantizedInprocLink`); a
second firmware (``f32`` by default) gets the same sensor frames, decoded its way, and its actuators are encoded
for the wire and compared with f64's but never applied, so the plant does not diverge. Measured (2026-12-18), f32,
ticks 0-500: mean |difference| per wire step 0.26 (rudders), 3.5 (planes), 25 (shaft, step 1e-3 rpm); the wire
values differ in 27 %, 49 % and 24 % of the ticks: the f32 channels differ from f64 by several wire steps on
identical inputs (the shell does not: its error posture alone is 1e-5 ft). ``python
benchmarks/bench_f32_wire_shadow.py [target]``; the shadow of ``f64`` gives 0 (the harness's check).
"""
import sys

import numpy as np

from firmware_py import vehicle
from hil_bridge.can.codec import quantize
from hil_bridge.links.quantized import QuantizedInprocLink
from hil_bridge.scenarios.config import MISSION_COMMANDS
from hil_bridge.scenarios.missions import mission_setup, run_mission

#: wire steps of the actuators (DBC): four surfaces (rad), shaft (rpm)
STEP = np.array([1e-6] * 4 + [1e-3])


class Shadow(QuantizedInprocLink):
    """The wire for f64 plus a shadow firmware of ``target`` stepped on the same frames."""

    def __init__(self, target="f32"):
        super().__init__(target="f64")
        _, _, self.fw = mission_setup("waypoints", 0.1, target)
        self.sreal = "single" if target == "f32" else "double"
        self.sq = np.zeros(14)
        self.act = np.zeros(5)
        self.cmds = {}
        for k, n, v in MISSION_COMMANDS:
            self.cmds.setdefault(int(k), []).append((n, v))
        self.differ, self.dact = [], []

    def send_sensors(self, tick, sensors):
        super().send_sensors(tick, sensors)
        quantize("sensor", sensors, out=self.sq, rx_real=self.sreal)
        for n, v in self.cmds.get(tick, ()):
            vehicle.command(self.fw, n, v)
        vehicle.step(self.fw, self.sq, True, self.act)

    def send_actuators(self, tick, act):
        super().send_actuators(tick, act)
        a = np.array(quantize("actuator", self.act, tx_real=self.sreal))
        b = np.array(quantize("actuator", act, tx_real="double"))
        self.differ.append(a != b)
        self.dact.append(np.abs(self.act - act) / STEP)


def main(target="f32"):
    lk = Shadow(target)
    run_mission("waypoints", duration=300.0, ts=0.1, target="f64", link_obj=lk)
    d, f = np.array(lk.dact), np.array(lk.differ)
    for lo, hi in [(0, 500), (0, 2000), (2000, 3001)]:
        print(f"ticks {lo}-{hi}: mean |{target} - f64| in wire steps (rudder, bow rudder, planes, bow planes, shaft)",
              np.round(d[lo:hi].mean(0), 3), " share of ticks the wire values differ", np.round(f[lo:hi].mean(0), 3))


if __name__ == "__main__":
    main(*sys.argv[1:2])
