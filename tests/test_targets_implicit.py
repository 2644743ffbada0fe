"""Fixed-point implicit (backward-Euler, integer LDL') Hopfield step against the float64 implicit step."""
import numpy as np
import pytest
from step_helpers import drive, step_code_growth

from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_channel_image
from firmware_py.params import ParamTable
from firmware_py.targets import channel_module, record


def _channel(name):
    # the vehicle's channel images: implicit, 1 sub-step (ADP_INTEGRATOR = 1 by default); depth is stiff
    return build_channel_image(ParamTable(), name, THESIS_MODELS[name], 0.1)


def _inputs(name, n):
    t = np.arange(n) * 0.1
    if name == "surge":
        return 2.0 + 0.3 * np.sin(0.05 * t), 2.0 + 0.5 * np.sign(np.sin(0.03 * t) + 1e-12)
    return 0.05 * np.sin(0.3 * t) + 0.02 * np.sin(1.7 * t), 0.04 * np.sign(np.sin(0.05 * t) + 1e-12)


def _fixed_point(img, target, ys, vs):
    """(module, image) of a fixed-point target sized by a record run over the inputs, and that run's (u, theta)."""
    rst = record.init(build_target_image(img, "record", capacity=len(ys) + 100))
    u0, th0 = drive(record, rst, ys, vs)
    return channel_module(target), build_target_image(img, target, ranges=record.signals(rst)), u0, th0


@pytest.mark.parametrize("name", ["course", "depth", "surge"])
def test_fx32_implicit_tracks_the_f64_implicit_step(name):
    img = _channel(name)
    assert img.spec.integrator == "implicit"
    ys, vs = _inputs(name, 800)
    mod, timg, u0, th0 = _fixed_point(img, "fx32", ys, vs)
    assert timg.integrator == "implicit" and timg.substeps == 1
    st = mod.init(timg)
    u1, th1 = drive(mod, st, ys, vs)
    rel = np.max(np.linalg.norm(th1 - th0, axis=1) / np.linalg.norm(th0, axis=1))
    span = float(img.spec.u_max - img.spec.u_min)
    assert rel < 5e-4, rel          # measured: course, depth < 1e-5; surge 1.2e-4
    # measured (sat_freeze off, the default): course, depth < 1e-7 of the span; surge 1.0e-4 at tick 28 (the
    # start-up transient, theta far from converged), 2.6e-5 at the 99th percentile
    assert np.max(np.abs(u1 - u0)) <= 2e-4 * span
    assert st.overflow.total() == 0, st.overflow.as_dict()


def test_fx16_implicit_saturates_and_counts_instead_of_wrapping():
    img = _channel("depth")
    ys, vs = _inputs("depth", 300)
    mod, timg, _, _ = _fixed_point(img, "fx16", ys, vs)
    st = mod.init(timg)
    u, th = drive(mod, st, 30 * ys, 30 * vs)
    assert st.overflow.total() > 0
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= img.spec.u_max + 1e-12)
    assert np.all(np.abs(st.theta_raw) <= (1 << 15))


def test_fx_implicit_step_has_no_net_allocation():
    img = _channel("depth")
    ys, vs = _inputs("depth", 400)
    mod, timg, _, _ = _fixed_point(img, "fx32", ys, vs)
    st = mod.init(timg)
    for k in range(200):
        mod.step(st, float(ys[k % 400]), float(vs[k % 400]))

    def run():
        for k in range(5000):
            mod.step(st, float(ys[k % 400]), float(vs[k % 400]))
    growth = step_code_growth(run)
    assert growth < 4096, growth


@pytest.mark.slow
def test_waypoint_mission_f32_fx32_and_schedule_f32_within_tolerance():
    from hil_bridge.scenarios.accuracy import mission_accuracy
    wp = mission_accuracy("waypoints", targets=("f32", "fx32"))
    r = wp["fx32"]
    assert r["position_div_ft"] < 0.5                       # issue 5: fx32 within 0.5 ft (measured 0.0011)
    assert r["theta_rel_err_max"] < 0.01                    # and theta within 1 % (measured 1.3e-4)
    assert r["overflow_total"] == 0 and r["wraps"] == 0 and r["int64_clamps"] == 0
    assert wp["f32"]["position_div_ft"] < 0.05              # issue 5: f32 within 0.05 ft (measured 0.0163, float32 only)
    sc = mission_accuracy("schedule", targets=("f32",))
    assert sc["f32"]["position_div_ft"] < 0.05              # measured 0.0069
