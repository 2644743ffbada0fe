"""The single campaign case: the nominal case is run_mission, dispersions reach the plant and firmware."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.campaign.case import (METRIC_COLUMNS, auv_params, build_firmware, failure_of,
                                      run_case)
from hil_bridge.campaign.draws import case_values, nominal_values
from hil_bridge.campaign.results import wilson_interval
from hil_bridge.campaign.spec import COEF_GROUPS, default_spec, parse_spec

DUR = {"duration_s": 30.0}


def test_nominal_case_is_run_mission_tick_for_tick():
    from hil_bridge.scenarios.missions import run_mission

    spec = parse_spec({"campaign": {**DUR, "runs": 1}})
    row, res = run_case(spec, 0)
    _, ref = run_mission("waypoints", duration=30.0)
    assert np.array_equal(res.state, ref.state) and np.array_equal(res.telemetry, ref.telemetry)
    assert row["divergence_max_ft"] == 0.0 and row["nonfinite"] is False
    assert [k for k in row if not k.startswith("_")] == ["run_id", *METRIC_COLUMNS]
    assert len(row["_track_x_ft"]) == 16 and row["_track_x_ft"][0] == res.state[0, 6]   # every 2 s of 30 s


def test_row_columns_are_run_id_draws_metrics():
    spec = default_spec(runs=2, duration_s=5.0)
    row, _ = run_case(spec, 1)
    assert [k for k in row if not k.startswith("_")] == ["run_id", *spec.dist_names(), *METRIC_COLUMNS]


def test_group_factor_scales_its_group_only():
    from sim_plant.auv import nps_auv

    spec = parse_spec({"campaign": DUR})
    v = case_values(spec, {"linear_damping_factor": 1.25, "coef_Zw_factor": 2.0, "crossflow_drag_factor": 0.5})
    p, n = auv_params(v), nps_auv()
    for c in n.coef:
        want = n.coef[c] * (1.25 if c in COEF_GROUPS["linear_damping"] else 1.0) * (2.0 if c == "Zw" else 1.0)
        assert p.coef[c] == pytest.approx(want, rel=1e-15, abs=0)
    assert p.Cdy == 0.5 * n.Cdy and p.Cdz == 0.5 * n.Cdz and p.m_slug == n.m_slug and p.W_lb == n.W_lb


def test_model_error_reaches_the_firmware_image():
    spec = parse_spec({"campaign": DUR})
    nom = build_firmware(spec, nominal_values(spec))[2].models
    v = case_values(spec, {"model_depth_gain_factor": 1.5, "model_course_pole_factor": 0.5})
    img = build_firmware(spec, v)[2].models
    assert img["depth"][0][0] == pytest.approx(1.5 * nom["depth"][0][0], rel=1e-15)
    assert img["course"][1][1] == pytest.approx(0.5 * nom["course"][1][1], rel=1e-15)
    assert img["surge"] == nom["surge"]


def _theta(res):
    return np.column_stack([res.telem(f"{p}_{k}") for p in ("crs", "dep", "spd") for k in ("h1", "k1", "gp")])


def test_fixed_estimator_never_adapts_and_rls_differs():
    doc = {"campaign": {**DUR, "runs": 1}, "dispersion": {"linear_damping_factor": 1.2}}
    rows = {}
    for est in ("fixed", "hopfield", "rls"):
        row, res = run_case(parse_spec({**doc, "campaign": {**doc["campaign"], "estimator": est}}), 0)
        rows[est] = (row, _theta(res))
    row, th = rows["fixed"]
    assert row["adapting_pct"] == 0.0 and np.all(th == th[0])         # theta stays theta0
    assert rows["hopfield"][0]["adapting_pct"] > 90.0 and not np.all(rows["hopfield"][1] == th[0])
    assert not np.array_equal(rows["rls"][1], rows["hopfield"][1]) and rows["rls"][0]["estimator"] == "rls"


def test_rls_p0_reaches_every_channel():
    spec = parse_spec({"campaign": {**DUR, "estimator": "rls", "rls_p0": 2.5}})
    fw = build_firmware(spec, nominal_values(spec))[3]
    for ch in (fw.crs, fw.dep, fw.spd):
        assert ch.image.spec.estimator == "rls" and ch.image.spec.rls_p0 == 2.5


def test_failure_definition():
    base = {"failsafe": False, "nonfinite": False, "resolved": True, "range_max_after_resolve_ft": 5.0,
            "cross_track_max_ft": 9.0}
    f = {"failsafe": True, "nonfinite": True, "unresolved": True, "range_after_resolve_max_ft": 20.0}
    assert failure_of(f, base) == (False, "")
    assert failure_of(f, {**base, "range_max_after_resolve_ft": 21.0}) == (True, "range_max_after_resolve_ft > 20")
    assert failure_of(f, {**base, "resolved": False, "range_max_after_resolve_ft": math.nan}) == (True, "unresolved")
    assert failure_of({**f, "unresolved": False}, {**base, "resolved": False}) == (False, "")
    assert failure_of({**f, "cross_track_max_ft": 8.0}, {**base, "failsafe": True})[1] == \
        "failsafe;cross_track_max_ft > 8"


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 5000), data=st.data())
def test_wilson_interval_closed_form(n, data):
    k = data.draw(st.integers(0, n))
    z = 1.959963984540054
    # the other closed form: (2 n p + z^2 -+ z sqrt(z^2 + 4 n p (1 - p))) / (2 (n + z^2))
    p = k / n
    r = z * math.sqrt(z * z + 4 * n * p * (1 - p))
    lo, hi = (2 * n * p + z * z - r) / (2 * (n + z * z)), (2 * n * p + z * z + r) / (2 * (n + z * z))
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(max(0.0, lo), abs=1e-12) and b == pytest.approx(min(1.0, hi), abs=1e-12)
    assert a <= p <= b


def test_wilson_interval_known_values():
    # 0 of 10: upper z^2 / (n + z^2); 5 of 10: 0.2366..0.7634 (tabulated)
    assert wilson_interval(0, 10) == (0.0, pytest.approx(3.841458820694124 / 13.841458820694124, abs=1e-12))
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)


def _nan_eq_rows(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            x, y = ra[k], rb[k]
            assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), (ra["run_id"], k, x, y)


def test_rows_do_not_depend_on_batching_order_or_process():
    import concurrent.futures as cf
    import multiprocessing as mp

    from hil_bridge.campaign.case import run_batch
    from hil_bridge.campaign.executor import execute_serial

    spec = default_spec(runs=4, seed=9, duration_s=8.0)
    ref = run_batch(spec, [0, 1, 2, 3])
    got = sorted(execute_serial(spec, [3, 0, 2, 1], batch_size=3), key=lambda r: r["run_id"])
    _nan_eq_rows(ref, got)
    # a fresh process (what a worker is): no state of this one (caches, generators) reaches the rows
    with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
        other = ex.submit(run_batch, spec, [2, 3]).result(timeout=120)
    _nan_eq_rows(ref[2:], other)
    from hil_bridge.campaign.results import rows_equal
    assert rows_equal(ref, got[::-1]) and rows_equal(ref[2:], other)
    bad = [dict(r) for r in ref]
    bad[1]["range_mean_ft"] += 1e-12
    assert not rows_equal(ref, bad) and not rows_equal(ref, ref[:3])


def test_nominal_cache_key_covers_every_field_that_changes_a_run():
    import dataclasses

    from hil_bridge.campaign.case import NOMINAL_FIELDS
    from hil_bridge.campaign.spec import CampaignSpec

    book = {"runs", "seed", "dispersion", "failure", "batch_size"}
    assert set(NOMINAL_FIELDS) == {f.name for f in dataclasses.fields(CampaignSpec)} - book


def test_plant_draws_reach_the_plant_and_sensors():
    from hil_bridge.campaign.case import build_plant
    from sim_plant.auv import nps_auv
    from sim_plant.trim import trim_rpm

    spec = parse_spec({"campaign": DUR})
    v = case_values(spec, {"mass_slug": 25.0, "buoyancy_lb": 800.0, "zG_ft": 0.1, "xB_ft": 0.02,
                           "surface_tau_s": 0.5, "rpm_rate_rpm_s": 50.0, "current_speed_fps": 0.2,
                           "current_towards_deg": 90.0, "x0_ft": 3.0, "y0_ft": -4.0, "z0_ft": 5.0, "psi0_deg": 30.0,
                           "noise_x_ft": 0.7, "bias_z_ft": 0.3})
    plant, sensors = build_plant(v, 1)
    p = plant.params
    assert (p.m_slug, p.W_lb, p.B_lb, p.zG_ft, p.xB_ft) == (25.0, 25.0 * nps_auv().g_fps2, 800.0, 0.1, 0.02)
    lim = plant.actuators.limits
    assert (lim.surface_tau_s, lim.rpm_rate_rpm_s, lim.rpm_tau_s) == (0.5, 50.0, 0.0)
    assert plant.actuators.actual[4] == pytest.approx(trim_rpm(p, 2.0), rel=1e-12)
    assert plant.current_ned_fps == pytest.approx((0.0, 0.2, 0.0), abs=1e-15)
    assert tuple(sensors.current_ned_fps) == plant.current_ned_fps
    assert list(plant.x[6:9]) == [3.0, -4.0, 5.0] and plant.x[11] == pytest.approx(math.radians(30.0), rel=1e-15)
    assert sensors.noise_std[6] == 0.7 and sensors.bias[8] == 0.3
