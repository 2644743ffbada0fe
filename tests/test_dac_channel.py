"""DAC channel step code: regression identity, closed loop, faults, allocation."""
import math

import numpy as np
import pytest
from step_helpers import step_code_growth

from firmware_py import dac
from firmware_py.design import ChannelSpec, build_image, find_hk
from sim_plant.linear_plants import LinearPlant, first_order_plant


def _first_order_image(**kw):
    base = dict(n_order=1, ref_bw_rad_s=1.0, alpha_rad_s=0.5, lam=50.0, ts_s=0.05, theta0=(0.0, 0.0, 0.5),
                model_num=(7.5,), model_den=(1.0, 5.0), gp_beta=0.2)
    base.update(kw)
    return build_image(ChannelSpec(**base))


def test_regression_identity_holds_for_the_plant_whatever_the_control():
    """x = theta_true' phi (eq. 3-12) on a linear plant driven by an arbitrary input."""
    num, den = np.array([2.0, 1.0]), np.array([1.0, 3.0, 2.5])     # (2s+1)/(s^2+3s+2.5)
    im = build_image(ChannelSpec(n_order=2, m_zeros=1, ref_bw_rad_s=1.0, ts_s=0.01, theta0=(0,) * 5))
    theta_true = find_hk(den, num, im.pstar, im.q).theta
    plant = LinearPlant([[-3.0, -2.5], [1.0, 0.0]], [1.0, 0.0], [2.0, 1.0], [0.0, 0.0], 0.01)
    st = dac.init(im)
    worst = 0.0
    for k in range(3000):
        y = plant.output()
        dac.step(st, y, 0.0, adapt=False)
        u = math.sin(0.7 * k * 0.01) + 0.5 * math.sin(2.3 * k * 0.01)
        st.u = u                      # drive the plant with our own input (the filters see what was applied)
        plant.step(u)
        if k > 1500:                  # after the filters' initial transients
            worst = max(worst, abs(st.x - theta_true @ st.phi) / (abs(st.x) + 1e-3))
    assert worst < 2e-3              # FOH reconstruction of y: second order in Ts


@pytest.mark.parametrize("ts,max_err,settled_err", [(0.05, 0.08, 0.008), (0.01, 0.016, 0.0015)])
def test_closed_loop_with_true_parameters_follows_the_reference_model(ts, max_err, settled_err):
    """Sampled-data error of the continuous design shrinks with Ts (measured: 0.073/0.0078 at 0.05 s,
    0.0147/0.0014 at 0.01 s: first order in Ts, from holding u over the period)."""
    im = _first_order_image(theta0=None, lam=1.0, ts_s=ts)
    st = dac.init(im)
    plant = first_order_plant(ts_s=ts)
    per = int(round(10 / ts))
    err = settled = 0.0
    for k in range(10 * per):
        v = 1.0 if (k // per) % 2 == 0 else -1.0
        u = dac.step(st, plant.output(), v, adapt=False)
        plant.step(u)
        if k > per:
            err = max(err, abs(st.track_err))
        if k % per > per // 2:
            settled = max(settled, abs(st.track_err))
    assert err < max_err and settled < settled_err


def test_adaptation_converges_to_the_diophantine_solution():
    # the N=1 regressor is nearly collinear under a square wave (eig(T) spans 1 .. 1e-7): a large
    # lambda is what makes the weak direction converge (lambda 50 leaves theta far off)
    im = _first_order_image(lam=1e5)
    truth = find_hk([1.0, 5.0], [7.5], im.pstar, im.q).theta
    st = dac.init(im)
    plant = first_order_plant(ts_s=0.05)
    for k in range(4000):
        v = 1.0 if (k // 200) % 2 == 0 else -1.0
        plant.step(dac.step(st, plant.output(), v))
    np.testing.assert_allclose(st.theta, truth, rtol=0.02)


def test_bad_inputs_are_counted_and_the_output_held_and_saturated():
    im = _first_order_image(u_min=-1.0, u_max=1.0)
    st = dac.init(im)
    u0 = dac.step(st, 0.5, 1.0)
    for bad in (math.nan, math.inf, -math.inf):
        assert dac.step(st, bad, 1.0) == u0
        assert dac.step(st, 0.5, bad) == u0
    assert st.input_rejects == 6 and st.faults & dac.FAULT_INPUT
    for k in range(50):
        u = dac.step(st, -100.0, 1.0)
        assert -1.0 <= u <= 1.0 and math.isfinite(u)


def test_gp_bound_holds_every_tick():
    im = _first_order_image(theta0=(0.0, 0.0, 0.01), gp_beta=0.5)
    st = dac.init(im)
    plant = first_order_plant(ts_s=0.05)
    for k in range(500):
        plant.step(dac.step(st, plant.output(), 1.0 if k % 100 < 50 else -1.0))
        assert st.theta[-1] >= 0.5 / 7.5 - 1e-15


def test_sat_freeze_blocks_updates_that_push_deeper_into_saturation():
    im = _first_order_image(u_min=-0.2, u_max=0.2, sat_freeze=True)
    st = dac.init(im)
    plant = first_order_plant(ts_s=0.05)
    for k in range(400):
        plant.step(dac.step(st, plant.output(), 1.0))
    assert st.sat_freezes > 0


def test_float32_target_runs_in_float32():
    im = _first_order_image()
    st = dac.init(im, dtype=np.float32)
    plant = first_order_plant(ts_s=0.05)
    for k in range(200):
        plant.step(dac.step(st, plant.output(), 1.0))
    assert st.theta.dtype == np.float32 and st.t_mat.dtype == np.float32


@pytest.mark.parametrize("estimator,integrator", [("hopfield", "exact"), ("hopfield", "rk4"), ("hopfield", "implicit"),
                                                  ("rls", "exact")])
def test_step_allocates_nothing_after_warm_up(estimator, integrator):
    im = build_image(ChannelSpec(n_order=3, ref_bw_rad_s=1, obs_bw_rad_s=2, theta0=(0.1,) * 7, model_num=(-0.12,),
                                 model_den=(1, .07, .04, 0), gp_beta=0.2, ts_s=0.1, estimator=estimator,
                                 integrator=integrator, u_min=-5, u_max=5, sat_freeze=True))
    st = dac.init(im)
    ys = [math.sin(0.01 * k) for k in range(10_000)]
    for k in range(200):
        dac.step(st, ys[k], 1.0)

    def run():
        for k in range(10_000):
            dac.step(st, ys[k], 1.0 if k % 400 < 200 else -1.0)
    growth = step_code_growth(run)
    assert growth < 4096, f"net growth {growth} bytes"
