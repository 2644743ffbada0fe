"""Analog target: the ch. V first-order circuit (saturation unscaled, convergence scaled) and the N-th order
DAC channel circuit (against the f64 step code, sub-step convergence, scaling, rails, options, allocation)."""
import dataclasses
import math

import numpy as np
import pytest
from step_helpers import step_code_growth

from firmware_py.design import build_image
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_channel_image
from firmware_py.params import ParamTable
from firmware_py.targets import analog, channel_module
from hil_bridge.scenarios import accuracy


@pytest.fixture(scope="module")
def fo_study():
    return accuracy.first_order_study(duration=60.0)


def test_first_order_unscaled_hits_the_rails_and_fails(fo_study):
    r = fo_study["analog"]["unscaled"]
    hits = r["rail_hits"]
    # the T and C multipliers and the network integrators hit the +-10 V rails (thesis ch. V.B-C)
    assert hits.get("mT22", 0) > 0 and hits.get("mC2", 0) > 0, hits
    assert hits.get("theta1", 0) > 0 and hits.get("theta2", 0) > 0, hits
    assert r["theta_saturated"] and r["failed"]
    assert max(abs(v) for v in r["theta_final"]) >= 10.0 - 1e-9


def test_first_order_scaled_converges_and_scaling_costs_time(fo_study):
    a = fo_study["analog"]
    true = np.array([1 / 7.5, 5 / 7.5])
    for lab in ("rails_free", "scaled"):
        th = np.array(a[lab]["theta_final"])
        assert np.all(np.abs(th - true) <= 0.02 * true), (lab, th)
    assert a["scaled"]["rail_hits_total"] == 0
    assert 0.1 < a["loop_scale_v_per_unit"] < 0.5
    # T, C carry k**2: the network is slower (measured: 10.55 s rails-free, 24.9 s scaled)
    assert a["scaling_cost_s"] > 5.0
    # the SPICE source amplitude (5 V) alone stays inside the rails with ideal parts
    assert a["spice_source_5v_unscaled"]["rail_hits_total"] == 0


def _image(ch="course", ts=0.1, model=None):
    img = build_channel_image(ParamTable(), ch, model or THESIS_MODELS[ch], ts)
    return img if ts == 0.1 else build_image(dataclasses.replace(img.spec, ts_s=ts))


def _closed_loop(mod, st, ts, n, plant=(0.499, -0.1672), amp=0.05):
    """Channel on the first-order plant b/(s+a) (exact ZOH), square reference; returns (u, theta)."""
    a, b = plant
    ea = math.exp(-a * ts)
    gb = b * (1 - ea) / a
    y = 0.0
    th = np.zeros((n, len(st.theta)))
    us = np.zeros(n)
    for k in range(n):
        v = amp if math.sin(0.1 * k * ts) >= 0 else -amp
        u = mod.step(st, y, v)
        us[k], th[k] = u, st.theta
        y = ea * y + gb * u
    return us, th


# initial model off the plant, so that theta moves
_MODEL = ((-0.11937618388391762,), (1.0, 0.36690718794152466))


def test_one_substep_ideal_circuit_is_the_f64_implicit_step():
    img = _image(model=_MODEL)
    n = 1500
    u0, th0 = _closed_loop(channel_module("f64"), channel_module("f64").init(img), 0.1, n)
    st = analog.init(build_target_image(img, "analog", None, analog_options={"substeps": 1}))
    u1, th1 = _closed_loop(analog, st, 0.1, n)
    assert np.max(np.abs(th0[-1] - th0[0])) > 0.05            # the estimate does move
    assert np.max(np.abs(th1 - th0)) < 1e-9 and np.max(np.abs(u1 - u0)) < 1e-9
    assert st.overflow.total() == 0


def test_substeps_converge_and_stay_near_f64():
    img = _image(model=_MODEL)
    n = 1500
    _, th0 = _closed_loop(channel_module("f64"), channel_module("f64").init(img), 0.1, n)
    th = {}
    for ns in (5, 20, 80):
        st = analog.init(build_target_image(img, "analog", None, analog_options={"substeps": ns}))
        th[ns] = _closed_loop(analog, st, 0.1, n)[1]
    d1 = np.max(np.abs(th[5] - th[80]))
    d2 = np.max(np.abs(th[20] - th[80]))
    assert d2 < 0.5 * d1, (d1, d2)                            # first-order convergence in the sub-step
    rel = np.linalg.norm(th[80][-1] - th0[-1]) / np.linalg.norm(th0[-1])
    assert rel < 0.02, rel                                     # continuous network vs the sampled one


def _record_ranges(img, n=1500):
    from firmware_py.targets import record
    rst = record.init(build_target_image(img, "record", capacity=n + 10))
    _closed_loop(record, rst, 0.1, n)
    return record.signals(rst)


def test_scaling_keeps_the_equations_and_moves_the_rails():
    img = _image(model=_MODEL)
    logs = _record_ranges(img)
    st_u = analog.init(build_target_image(img, "analog", None))
    st_s = analog.init(build_target_image(img, "analog", logs))
    u1, th1 = _closed_loop(analog, st_u, 0.1, 1500)
    u2, th2 = _closed_loop(analog, st_s, 0.1, 1500)
    assert np.max(np.abs(th1 - th2)) < 1e-9 and np.max(np.abs(u1 - u2)) < 1e-9
    assert st_s.overflow.total() == 0
    lim = st_s.image.analog["limit"]
    assert np.all(lim["T"] < 10.0)                              # tiny T: amplified, rail well below 10 units
    # with an offset, the scaled circuit (large gains on small signals) has the smaller error in units
    o = {"mult_offset_v": 0.002}
    _, th3 = _closed_loop(analog, analog.init(build_target_image(img, "analog", None, analog_options=o)), 0.1, 1500)
    _, th4 = _closed_loop(analog, analog.init(build_target_image(img, "analog", logs, analog_options=o)), 0.1, 1500)
    e3, e4 = np.linalg.norm(th3[-1] - th1[-1]), np.linalg.norm(th4[-1] - th1[-1])
    assert e4 < e3, (e3, e4)


def test_rails_are_counted_outputs_bounded_and_bad_input_rejected():
    img = _image("surge")                     # theta[-1] ~ 14: beyond the 10 V rail at 1 V per unit
    st = analog.init(build_target_image(img, "analog", None))
    assert st.overflow.total() == 0
    u, _ = _closed_loop(analog, st, 0.1, 300, plant=(0.1566, 0.07173), amp=1.0)
    ovf = st.overflow.as_dict()
    assert ovf["theta"] > 0
    assert np.all(np.isfinite(u)) and np.all((u >= img.spec.u_min - 1e-12) & (u <= img.spec.u_max + 1e-12))
    assert np.all(np.abs(st.theta) <= 10.0 + 1e-12)
    before = st.u
    assert analog.step(st, math.nan, 0.0) == before and st.input_rejects == 1 and st.faults & analog.FAULT_INPUT
    analog.reset(st)
    assert st.overflow.total() == 0 and np.allclose(st.theta, img.theta0)


def test_design_errors():
    img = _image()
    with pytest.raises(ValueError):
        build_target_image(img, "analog", None, analog_options={"bogus": 1})
    with pytest.raises(ValueError):
        build_target_image(img, "analog", None, analog_options={"scaled": True})
    rls = build_image(dataclasses.replace(img.spec, estimator="rls"))
    with pytest.raises(ValueError):
        build_target_image(rls, "analog", None)


def test_analog_step_has_no_net_allocation():
    img = _image("depth")
    mod = channel_module("analog")
    st = mod.init(build_target_image(img, "analog", None))
    ys = 0.1 * np.sin(0.05 * np.arange(400))
    yl = [float(v) for v in ys]
    for k in range(200):
        mod.step(st, yl[k], 0.05)

    def run():
        for k in range(800):
            mod.step(st, yl[k % 400], 0.05)
    growth = step_code_growth(run)
    assert growth < 4096, growth
