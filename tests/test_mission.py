"""Mission store validation, the in-process runner and the thesis missions (ch. IV.D.4)."""
import json
import math

import numpy as np
import pytest

from firmware_py import vehicle as V
from firmware_py.vehicle.mission import MissionError, MissionStore, validate_waypoints
from hil_bridge.cli import main
from hil_bridge.runner import InProcessLink
from hil_bridge.scenarios.missions import resolve_time, run_mission


def test_thesis_tables_as_data():
    s = V.thesis_schedule()
    assert len(s) == 8 and s[1] == (75.0, math.pi / 20, 0.5, 2.0) and s[6] == (200.0, math.pi / 50, 0.0, 2.0)
    w = V.thesis_waypoints()
    assert len(w) == 5 and w[0] == (0.0, 20.0, 20.0, 20.0) and w[-1] == (250.0, -60.0, -80.0, 20.0)


@pytest.mark.parametrize("wps, msg", [
    ([(0, 0, 0, 0), (5, 1, 1, 1), (5, 2, 2, 2)], "waypoint 2: t_s = 5 s is not after waypoint 1"),
    ([(0, 0, 0, 0), (10, 1, 1, 1), (7, 2, 2, 2)], "waypoint 2"),
    ([(0, 0, 0, 0), (10, float("nan"), 1, 1)], "waypoint 1: x_ft = nan is not a finite number"),
    ([(0, 0, 0, 0), (10, 1, float("inf"), 1)], "waypoint 1: y_ft"),
    ([(0, 0, 0, 0)], "at least 2 waypoints"),
    ([(0, 0, 0), (1, 1, 1)], "waypoint 0: expected 4 values"),
    ([(-1, 0, 0, 0), (1, 1, 1, 1)], "waypoint 0: t_s = -1 s must be >= 0"),
])
def test_bad_waypoints_are_rejected_with_a_message_naming_the_item(wps, msg):
    with pytest.raises(MissionError, match=msg.replace("(", r"\(")):
        validate_waypoints(wps)


def test_mission_store_keeps_its_contents_on_a_bad_upload_and_checks_current():
    m = MissionStore.waypoints(V.thesis_waypoints())
    with pytest.raises(MissionError):
        m.set_waypoints([(0, 0, 0, 0), (0, 1, 1, 1)])
    assert m.items == V.thesis_waypoints()
    assert m.set_current(3) == (True, "") and m.current == 3
    assert m.set_current(5)[0] is False and m.set_current(1.5)[0] is False
    with pytest.raises(MissionError, match="schedule row 1"):
        MissionStore.schedule([(0, 0, 0, 2), (0, 0, 0, 2)])


def test_resolve_time_definition():
    t = np.arange(0, 100, 1.0)
    r = np.where(t < 30, 20.0, 4.0)
    r[40] = 11.0                          # breaks the 20 s stay-below-10 window started at 30
    assert resolve_time(t, r) == 41.0
    assert resolve_time(t, np.full(100, 6.0)) is None


def test_runner_is_deterministic_and_lockstep():
    a, ra = run_mission("schedule", duration=20.0, models="thesis")
    b, rb = run_mission("schedule", duration=20.0, models="thesis")
    assert np.array_equal(ra.telemetry, rb.telemetry) and np.array_equal(ra.state, rb.state)
    # firmware step k saw the sensors of tick k: telemetry posture equals the measured posture of that tick
    assert np.array_equal(ra.telem("x_ft")[1:], ra.sensors[1:, 6])
    # the plant applied the firmware's tick-k outputs (within the actuator limits they are identical)
    assert np.allclose(ra.applied, ra.actuators)


def test_dropped_frames_in_flight_trip_the_watchdog_and_recover():
    link = InProcessLink(drop_sensor_ticks=range(100, 103))
    s, r = run_mission("schedule", duration=30.0, models="thesis", link_obj=link,
                       commands=[(120, "arm", None), (120, "mode", "MISSION")])
    mode = r.telem("mode")
    assert mode[99] == V.Mode.MISSION and mode[101] == V.Mode.MISSION and mode[102] == V.Mode.FAILSAFE
    assert np.array_equal(r.actuators[102], [0, 0, 0, 0, 110.0])
    assert mode[112] == V.Mode.STANDBY               # 10 good frames (WD_RECOV_TICKS) later
    assert mode[121] == V.Mode.MISSION                 # re-armed and re-started by the operator
    assert s["faults"]["watchdog_trips"] == 1


@pytest.fixture(scope="module")
def schedule_improved():
    return run_mission("schedule")[0]


def test_schedule_mission_resolves_within_45_s(schedule_improved):
    s = schedule_improved
    assert s["resolve_time_s"] is not None and s["resolve_time_s"] <= 45.0
    assert s["range_ft"]["max_before_resolve"] == pytest.approx(28.3, abs=0.6)    # the initial 28 ft


def test_schedule_depth_error_after_60_s_outside_depth_changes(schedule_improved):
    assert schedule_improved["depth_err_ft"]["max_after_60s_steady"] < 2.0


def test_theta_stays_finite_and_bounded(schedule_improved):
    for ch, th in schedule_improved["theta_final"].items():
        assert all(math.isfinite(v) for v in th), ch
    bound = {"course": 50.0, "depth": 50.0, "surge": 1e4}
    for ch, m in schedule_improved["theta_max_abs"].items():
        assert m is not None and m < bound[ch], (ch, m)
    assert schedule_improved["faults"]["latched"] == []


def test_f32_target_flies_the_mission_close_to_f64():
    a, _ = run_mission("schedule", duration=60.0, models="thesis")
    b, _ = run_mission("schedule", duration=60.0, models="thesis", target="f32")
    assert b["target"] == "f32"
    assert b["resolve_time_s"] == pytest.approx(a["resolve_time_s"], abs=3.0)
    assert b["range_ft"]["mean"] == pytest.approx(a["range_ft"]["mean"], abs=1.0)


def test_cli_json_keys(capsys):
    rc = main(["mission", "waypoints", "--mavlink", "none", "--duration", "60", "--models", "thesis", "--json", "--look-ahead", "6"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("mission", "target", "link", "ticks", "range_ft", "resolve_time_s", "depth_err_ft",
              "saturation_fraction", "theta_final", "faults"):
        assert k in s
    for k in ("mean", "max", "p95", "mean_after_resolve", "max_after_resolve"):
        assert k in s["range_ft"]
    assert set(s["depth_err_ft"]) >= {"mean", "max_after_60s"}
    assert s["mission"] == "waypoints" and s["link"] == "inproc" and s["ticks"] == 601 and s["completed"] is True
    assert s["gains"]["look_ahead_ft"] == 6.0


@pytest.mark.parametrize("argv, text", [
    (["mission", "schedule", "--ky", "7"], "--ky"),
    (["mission", "schedule", "--ts", "0"], "--ts"),
    (["mission", "schedule", "--duration", "-3"], "--duration"),
])
def test_cli_bad_input_one_line_exit_2(argv, text, capsys):
    with pytest.raises(SystemExit) as e:
        rc = main(argv)
        raise SystemExit(rc)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0] and text in err[0]


def test_cli_out_dir_writes_csv_and_figures(tmp_path, capsys):
    rc = main(["mission", "schedule", "--mavlink", "none", "--duration", "60", "--models", "thesis", "--out", str(tmp_path)])
    assert rc == 0
    for f in ("ticks.csv", "xy.png", "depth.png", "range.png", "theta.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    header = (tmp_path / "ticks.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "fw_range_ft" in header
