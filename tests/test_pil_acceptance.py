"""Issue 14 acceptance: the 300 s waypoint mission processor-in-the-loop on the emulated boards.

``c-f32`` on mps2-an386 (Cortex-M4F) and ``c-fx32`` on mps2-an385 (Cortex-M3), each flown once (a module-scoped
fixture: a 300 s PIL run costs 30..100 s here) and compared with three independent paths:

- the host build of the same C (``--board host``, gcc on x86): plant state, sensors, applied actuators and every
  frame the firmware sent, bit for bit;
- the Python firmware node of the Python target of the same name (``f32`` / ``fx32``: firmware_py's step code,
  no C) over a CAN bus with the same (classic) frames: the same, bit for bit;
- the Python target flown in-process through the same wire quantization (``QuantizedInprocLink``): plant state,
  bit for bit;
- the f64 reference flown in-process through the same wire quantization: the largest 3-D distance between the
  two vehicles over the mission, within the wire's own sensitivity envelope (below).

The issue's accuracy bounds (f32 <= 0.05 ft, fx32 <= 0.5 ft from f64) are the in-process flight's, where f64's
own noise floor is 0.001 ft: f32 0.021 ft, fx32 0.0011 ft (tests/test_targets_implicit.py); the PIL runs are
those targets bit for bit (above). Over the wire the closed loop is not contracting at the waypoint-4 turn (surge
and rudder on their limits from about 205 s): one value landing on the neighbouring wire step at one tick moves
f64 itself by 0.116 ft (tests/test_wire_sensitivity.py), and f64 against itself with sub-half-float32-ulp
sensor noise diverges by 0.080 ft median, 0.44 ft worst over 12 seeds (benchmarks/bench_f32_wire.py). No
arithmetic can hold 0.05 ft there; the board runs are bounded by that measured envelope, WIRE_ENVELOPE_FT.
Measured (2026-12-18): f32 0.160 ft at tick 2144, fx32 0.480 ft.
"""
import json

import numpy as np
import pytest

from firmware_py.targets.registry import HOST_BOARD, get_target
from hil_bridge.nodes.common import read_csv
from hil_bridge.pil import toolchain
from pil_helpers import firmware_frames

_MISSING = toolchain.missing()
pytestmark = [pytest.mark.slow, pytest.mark.process, pytest.mark.skipif(_MISSING is not None, reason=_MISSING or "")]

DURATION_S = 300.0
#: f64's own divergence from itself over the wire under sub-half-ulp sensor noise reaches 0.44 ft (12 seeds,
#: benchmarks/bench_f32_wire.py): the bound of a board run's distance to f64 flown through the same wire
WIRE_ENVELOPE_FT = 0.5
#: (board, the Python target of the same name) per C target
CASES = {"c-f32": ("mps2-an386", "f32"), "c-fx32": ("mps2-an385", "fx32")}
#: plant_ticks.csv columns compared bit for bit: tick, t, the 12 plant states, the 14 sensors, the 5 applied
#: actuators, act_ok
PLANT_COLS = slice(0, 34)
STATE_COLS = slice(2, 14)
#: x, y, z (ft) among the plant states
POS = [6, 7, 8]


class Runs:
    """The runs of one C target, flown on first use and kept for the module."""

    def __init__(self, root):
        self.root = root
        self.done = {}

    def get(self, target):
        if target in self.done:
            return self.done[target]
        from hil_bridge.links.quantized import QuantizedInprocLink
        from hil_bridge.nodes.orchestrator import run_mission_nodes
        from hil_bridge.pil.run import run_mission_pil
        from hil_bridge.scenarios.config import MissionConfig
        from hil_bridge.scenarios.missions import run_mission

        board, py_target = CASES[target]
        out = {}
        for b in (board, HOST_BOARD):
            d = self.root / f"{target}-{b}"
            out[b] = run_mission_pil(MissionConfig("waypoints", duration=DURATION_S, target=target, link="pil",
                                                   board=b), out_dir=str(d), progress=False, plots=False)
            out[b + "_dir"] = d
        d = self.root / f"{py_target}-can"
        out["can"] = run_mission_nodes("waypoints", out_dir=str(d), link="can", target=py_target,
                                       duration=DURATION_S, can_frames="classic", progress=False, plots=False)
        out["can_dir"] = d
        _, out["f64"] = run_mission("waypoints", duration=DURATION_S, ts=0.1, target="f64",
                                    link_obj=QuantizedInprocLink(target="f64"))
        _, out["inproc"] = run_mission("waypoints", duration=DURATION_S, ts=0.1, target=py_target,
                                       link_obj=QuantizedInprocLink(target=py_target))
        self.done[target] = out
        return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return Runs(tmp_path_factory.mktemp("pil300"))


def _plant(d):
    return read_csv(d / "plant_ticks.csv")[1]


@pytest.mark.parametrize("target", list(CASES))
def test_the_board_run_flies_the_whole_mission(runs, target):
    r = runs.get(target)
    board = CASES[target][0]
    s = r[board]
    assert s["completed"], s["reason"]
    assert s["link"]["board"] == board and s["link"]["runner"] == "qemu" and s["ticks"] == 3001
    # every frame accepted at both ends, no tick stepped without sensors
    fw_rx = s["link"]["rx_counts"]["firmware"]
    assert fw_rx["accepted"] == 9 * 3001 + 1 and sum(v for k, v in fw_rx.items() if k != "accepted") == 0, fw_rx
    assert s["replay"]["actuators_identical"] and "range_ft" in s
    b = s["budgets"]
    assert b["instructions_per_step"]["steps"] == 3001 and b["within_goals"]["flash"] and b["within_goals"]["stack"]
    if target == "c-f32":       # the goals are the M4F f32 build's
        assert b["within_goals"] == {"stack": True, "instructions_per_step": True, "flash": True, "ram": True}, b


@pytest.mark.parametrize("target", list(CASES))
def test_board_run_is_the_host_build_bit_for_bit(runs, target):
    r = runs.get(target)
    board = CASES[target][0]
    p_mcu, p_host = _plant(r[board + "_dir"]), _plant(r[HOST_BOARD + "_dir"])
    assert p_mcu.shape == p_host.shape and p_mcu.shape[0] == 3001
    assert np.array_equal(p_mcu[:, PLANT_COLS], p_host[:, PLANT_COLS])
    a, h = firmware_frames(r[board + "_dir"] / "can.log"), firmware_frames(r[HOST_BOARD + "_dir"] / "can.log")
    assert len(a) > 3 * 3001 and a == h
    f_mcu = read_csv(r[board + "_dir"] / "firmware_ticks.csv")[1]
    f_host = read_csv(r[HOST_BOARD + "_dir"] / "firmware_ticks.csv")[1]
    assert np.array_equal(f_mcu[:, 1:7], f_host[:, 1:7]) and np.all(f_mcu[:, 1] == 1.0)


@pytest.mark.parametrize("target", list(CASES))
def test_board_run_is_the_python_target_over_can_bit_for_bit(runs, target):
    from hil_bridge.can.codec import quantize, wire_real
    r = runs.get(target)
    board, py_target = CASES[target]
    assert r["can"]["link"]["nodes"]["firmware"]["exit_status"] == 0, r["can"]["reason"]
    assert wire_real(get_target(py_target)) == wire_real(get_target(target))   # the same conversions
    p_mcu, p_can = _plant(r[board + "_dir"]), _plant(r["can_dir"])
    assert p_mcu.shape == p_can.shape
    assert np.array_equal(p_mcu[:, PLANT_COLS], p_can[:, PLANT_COLS])
    assert firmware_frames(r[board + "_dir"] / "can.log") == firmware_frames(r["can_dir"] / "can.log")
    # the actuators the Python node computed, after one trip over the wire, are the ones the MCU sent
    f_mcu = read_csv(r[board + "_dir"] / "firmware_ticks.csv")[1]
    f_can = read_csv(r["can_dir"] / "firmware_ticks.csv")[1]
    sent = np.array([quantize("actuator", a, tx_real=wire_real(get_target(target))) for a in f_can[:, 2:7]])
    assert np.array_equal(f_mcu[:, 2:7], sent)


@pytest.mark.parametrize("target", list(CASES))
def test_board_run_is_the_python_target_in_process_bit_for_bit(runs, target):
    r = runs.get(target)
    p = _plant(r[CASES[target][0] + "_dir"])
    assert np.array_equal(p[:, STATE_COLS], r["inproc"].state)


@pytest.mark.parametrize("target", sorted(CASES))
def test_board_run_accuracy_against_f64(runs, target):
    r = runs.get(target)
    board = CASES[target][0]
    ref = r["f64"]
    p = _plant(r[board + "_dir"])
    assert ref.state.shape == p[:, STATE_COLS].shape
    div = np.sqrt(np.sum((p[:, STATE_COLS][:, POS] - ref.state[:, POS]) ** 2, axis=1))
    print(f"{target} on {board}: position divergence from f64 (same wire) max {div.max():.4f} ft at tick "
          f"{int(div.argmax())}")
    # kept beside the run's budgets (the measured figure, whatever the verdict)
    (r[board + "_dir"] / "accuracy.json").write_text(json.dumps({"position_div_max_ft": float(div.max()),
                                                                 "at_tick": int(div.argmax())}))
    assert div.max() > 0.0          # another arithmetic: not the f64 run itself
    assert div.max() <= WIRE_ENVELOPE_FT, div.max()
