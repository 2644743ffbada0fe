"""Lockstep over the CAN hub on the fx32 target reproduces the in-process fx32 run bit for bit (issue 6)."""
import numpy as np
import pytest

from hil_bridge.links import QuantizedInprocLink
from hil_bridge.nodes.orchestrator import load_run, run_mission_can
from hil_bridge.scenarios.missions import run_mission

pytestmark = pytest.mark.process


@pytest.mark.parametrize("frames", ["classic", "fd"])
def test_fx32_lockstep_over_hub_matches_inprocess_bit_for_bit(tmp_path, frames):
    out = str(tmp_path / "run")
    s = run_mission_can("waypoints", duration=60.0, ts=0.1, out_dir=out, target="fx32", progress=False, plots=False,
                        can_frames=frames)
    # the in-process link with the fx32 firmware's own wire conversions (codec.wire_real: integer only, "fixed")
    ref_summary, ref = run_mission("waypoints", duration=60.0, ts=0.1, target="fx32",
                                   link_obj=QuantizedInprocLink(target="fx32"))
    res, _, _ = load_run(out)
    assert s["exit_status"] == 0, s["link"]["nodes"]
    assert res.ticks == ref.ticks == 601
    assert np.array_equal(res.actuators, ref.actuators)
    assert np.array_equal(res.state, ref.state)
    assert np.array_equal(res.telemetry, ref.telemetry)
    assert s["faults"]["overflow_count"] == ref_summary["faults"]["overflow_count"] == 0
