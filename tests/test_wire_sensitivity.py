"""The f64 reference's own sensitivity on the waypoint mission over the DBC wire quantisation.

Why tests/test_pil_acceptance.py's f32 accuracy criterion (<= 0.05 ft from f64 over the same wire) cannot be met by
numerics (benchmarks/bench_f32_wire.py): over the wire, one value rounded to the neighbouring wire step at one
tick (what a sub-ulp difference of the plant next to a rounding boundary does) moves f64 itself by more than that
bound at the waypoint-4 turn, while in-process (no wire) the same perturbation stays far below it. Measured
(2026-12-18): y 1e-3 ft at tick 300: 0.116 ft over the wire, 0.026 ft in-process; a double ulp of y: 0 in both
(absorbed by the quantisation / by the contracting loop).
"""
import numpy as np

from firmware_py.vehicle import SENSOR_FIELDS
from hil_bridge.links.quantized import QuantizedInprocLink
from hil_bridge.runner import InProcessLink
from hil_bridge.scenarios.missions import run_mission

Y = SENSOR_FIELDS.index("y_ft")
KICK_TICK = 300
Y_STEP_FT = 1e-3            # the DBC resolution of y_ft


def _link(base, delta_ft):
    class Kicked(base):
        def send_sensors(self, tick, sensors):
            super().send_sensors(tick, sensors)
            if tick == KICK_TICK:
                self._s[Y] = delta_ft(self._s[Y])
    return Kicked(target="f64") if base is QuantizedInprocLink else Kicked()


def _div_ft(base, delta_ft):
    def fly(link):
        return run_mission("waypoints", duration=300.0, ts=0.1, target="f64", link_obj=link)[1].state[:, 6:9]
    ref = fly(QuantizedInprocLink(target="f64") if base is QuantizedInprocLink else InProcessLink())
    return float(np.sqrt(np.sum((fly(_link(base, delta_ft)) - ref) ** 2, axis=1)).max())


def test_one_wire_step_of_one_sensor_moves_f64_beyond_the_f32_bound_over_the_wire_only():
    step = lambda y: y + Y_STEP_FT  # noqa: E731
    wire, inproc = _div_ft(QuantizedInprocLink, step), _div_ft(InProcessLink, step)
    print(f"y + 1 wire step at tick {KICK_TICK}: over the wire {wire:.4f} ft, in-process {inproc:.4f} ft")
    assert wire > 0.05 > inproc and wire > 4 * inproc, (wire, inproc)


def test_one_double_ulp_of_one_sensor_is_absorbed_by_the_wire():
    assert _div_ft(QuantizedInprocLink, lambda y: np.nextafter(y, np.inf)) == 0.0
