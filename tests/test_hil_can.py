"""HIL over CAN, in one process: quantised link vs CAN link, bus-load bit counts, task table, node config."""
import math
import time

import numpy as np
import pytest

from firmware_py.vehicle import tasks
from hil_bridge.can.codec import quantize
from hil_bridge.links import CanLink, QuantizedInprocLink, bus_load, frame_bits_worst, status_every
from hil_bridge.nodes.common import NodeConfig, parse_injections, ticks_for
from hil_bridge.scenarios.missions import run_mission


def test_can_link_over_virtual_bus_equals_quantized_inproc_bit_for_bit():
    """Independent paths: frames encoded, sent through python-can, verified, decoded vs quantize()."""
    _, ref = run_mission("waypoints", duration=20.0, link_obj=QuantizedInprocLink())
    lk = CanLink.virtual()
    try:
        _, can_run = run_mission("waypoints", duration=20.0, link_obj=lk)
    finally:
        lk.close()
    assert can_run.ticks == ref.ticks == 201
    assert np.array_equal(can_run.actuators, ref.actuators)
    assert np.array_equal(can_run.state, ref.state)
    assert np.array_equal(can_run.applied, ref.applied)
    assert np.array_equal(can_run.telemetry, ref.telemetry)
    assert can_run.fresh.all()
    assert lk.firmware.rx.rejected == 0 and lk.plant.rx.rejected == 0
    assert lk.firmware.rx.accepted == 201 * 9  # HIL_SYNC + 8 sensor frames per tick
    # the firmware bound to the plant's session at its start; nothing conflicted
    assert lk.firmware.rx.session == lk.plant.session and lk.firmware.link_conflicts() == 0


def test_quantization_changes_the_run_so_the_reference_needs_it():
    _, plain = run_mission("waypoints", duration=20.0)
    _, quant = run_mission("waypoints", duration=20.0, link_obj=QuantizedInprocLink())
    d = np.abs(plain.actuators - quant.actuators)
    assert d.max() > 0                       # not bit-exact: the in-process reference must quantize too
    # but small: the wire's resolution moves the vehicle by far less than its sensor noise would
    # (the commands themselves can differ by more where a saturated rudder switches a tick earlier)
    pos = np.hypot(plain.state[:, 6] - quant.state[:, 6], plain.state[:, 7] - quant.state[:, 7])
    assert pos.max() < 0.05, pos.max()


def test_quantized_link_matches_codec_and_marks_nonfinite_not_fresh():
    lk = QuantizedInprocLink()
    s = np.linspace(-1.0, 1.0, 14)
    s[11] = 7.0  # psi beyond pi: wrapped as on the wire
    lk.send_sensors(3, s)
    fresh, got = lk.recv_sensors(3)
    assert fresh and np.array_equal(got, quantize("sensor", s))
    assert math.isclose(got[11], 7.0 - 2 * math.pi, abs_tol=1e-5)
    assert not lk.recv_sensors(4)[0]
    bad = s.copy()
    bad[0] = math.nan
    lk.send_sensors(5, bad)
    fresh, got = lk.recv_sensors(5)
    assert not fresh and np.array_equal(got, quantize("sensor", s))  # last good kept
    a = np.array([0.5, -0.1, 0.1234567, -0.2, 900.0])
    lk.send_actuators(5, a)
    assert np.array_equal(lk.recv_actuators(5), quantize("actuator", a))
    assert math.isclose(lk.recv_actuators(5)[0], 0.4) and math.isclose(lk.recv_actuators(5)[4], 800.0)  # saturated


def test_worst_case_frame_bits_and_bus_load():
    assert frame_bits_worst(8) == 135           # 1 Mbit/s -> 7 407 frames/s
    assert frame_bits_worst(0) == 55           # 44 + floor(33 / 4) + 3
    assert frame_bits_worst(20, is_fd=True) == 272
    # an FD frame costs at least its classic-equivalent payload share, less than 3 classic frames
    assert 2 * 135 <= frame_bits_worst(20, True) < 3 * 135
    # one second of the 50 Hz bench: 12 classic frames per tick + 2 status (classic) + 3 theta (FD) per 100 ms
    traffic = {"frames": 650, "classic_frames": 620, "fd_frames": 30, "bits_worst": 620 * 135 + 30 * 272}
    load = bus_load(traffic, 1.0)
    assert load["frames_per_s"] == 650
    assert math.isclose(load["classic_equiv_frames_per_s"], 620 + 30 * 272 / 135)
    assert math.isclose(load["classic_limit_frames_per_s"], 1e6 / 135)
    assert math.isclose(load["load_fraction_1mbit"], (620 * 135 + 30 * 272) / 1e6)
    assert status_every(0.1) == 1 and status_every(0.02) == 5 and status_every(0.0025) == 40


def test_node_frame_rates_follow_the_dbc_cycle_times():
    from hil_bridge.links.can_link import cycle_ticks
    # status 100 ms, theta 1000 ms (GenMsgCycleTime), in ticks of the run, at least every tick
    assert [cycle_ticks("status", ts) for ts in (0.1, 0.02, 0.0025, 0.5)] == [1, 5, 40, 1]
    assert [cycle_ticks("theta", ts) for ts in (0.1, 0.02, 0.0025, 1.0)] == [10, 50, 400, 1]
    assert cycle_ticks("actuator", 0.02) == 1 and cycle_ticks("sensor", 0.1) == 1


def test_task_table_counts_overruns_without_allocation():
    import tracemalloc

    t = tasks.init(0.02)
    i = t.index["control"]
    assert t.names == tuple(s.name for s in tasks.TASKS)
    assert math.isclose(t.budget_s[i], 0.4 * 0.02)
    assert int(t.divider[t.index["telemetry"]]) == 5
    assert tasks.due(t, t.index["telemetry"], 10) and not tasks.due(t, t.index["telemetry"], 11)
    tasks.record(t, i, 0.001)
    tracemalloc.start()
    snap0 = tracemalloc.take_snapshot()
    for k in range(1000):
        tasks.record(t, i, 0.009 if k % 10 == 0 else 0.001)
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in snap1.compare_to(snap0, "lineno") if "tasks.py" in str(s.traceback))
    assert grown <= 0
    assert int(t.runs[i]) == 1001 and int(t.overruns[i]) == 100
    s = tasks.summary(t)["control"]
    assert s["overruns"] == 100 and math.isclose(s["max_ms"], 9.0) and s["rate_hz"] == 50.0


def test_injection_specs_and_config_validation():
    assert parse_injections(["stop-sensors:20", "corrupt:5:3", "replay:7", "die:9"]) == {
        "stop-sensors": (20, None), "corrupt": (5, 3), "replay": (7, None), "die": (9, None)}
    for bad in (["explode:3"], ["die:x"], ["corrupt:-1"], ["stop-sensors:3:4"], ["die:1", "die:2"], ["replay:2:0"]):
        with pytest.raises(ValueError):
            parse_injections(bad)
    assert ticks_for(300.0, 0.1) == 3001
    with pytest.raises(ValueError, match="ts"):
        NodeConfig(ts=2.0).validate()
    with pytest.raises(ValueError, match="sync"):
        NodeConfig(sync="free").validate()
    with pytest.raises(ValueError, match="target"):
        NodeConfig(target="f16").validate()
    with pytest.raises(ValueError, match="word length"):
        NodeConfig(target="fx7").validate()
    NodeConfig(target="fx8").validate()           # any fixed-point word of 8..32 bits
    c = NodeConfig(sync="realtime", ts=0.02, time_scale=2.0).validate()
    assert c.timeouts() == (0.0075, 0.03, 0.01)


@pytest.mark.parametrize("node", ["plant", "firmware"])
def test_node_cli_bad_input_is_one_line_exit_2(node, capsys, monkeypatch, tmp_path):
    from hil_bridge import cli

    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)
    assert cli.main([node, "--ts", "-1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hopfield-auv: error: ") and "ts" in err[0]
    if node == "plant":
        assert cli.main([node, "--inject", "boom:1", "--out", str(tmp_path)]) == 2
        assert "inject" in capsys.readouterr().err


def test_late_firmware_skipping_ticks_is_not_a_silent_plant():
    """A firmware that fell behind (the plant already sent later ticks) skips the old ticks with zero-length waits:
    not fresh, but not 'silent' either, so the node does not end the run as 'plant lost'. A plant that sends
    nothing is silent."""
    lk = CanLink.virtual()
    try:
        sens = np.zeros(14)
        sens[0] = 2.0
        for k in range(6):                      # the plant runs ahead: ticks 0..5 on the bus
            lk.plant.send_tick(k, sens, reset=k == 0)
        fw = lk.firmware
        assert fw.wait_sensors(0, time.perf_counter(), 0.2, 0.2) and not fw.last_wait_silent
        fw.drain(0.05)                          # every frame of ticks 1..5 read: the plant is at tick 5
        assert fw.sync_tick == 5
        for k in (1, 2, 3, 4):                  # catching up: old ticks, nothing new accepted
            t0 = time.perf_counter()
            fresh = fw.wait_sensors(k, t0, 0.2, 0.2)
            assert time.perf_counter() - t0 < 0.05          # no waiting for a tick the plant left
            assert not fw.last_wait_silent, k
            assert fresh == fw.rx.complete("sensor", k)
        assert not fw.wait_sensors(6, time.perf_counter(), 0.05, 0.05)   # nothing sent for tick 6
        assert fw.last_wait_silent
    finally:
        lk.close()
