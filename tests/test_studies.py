"""The four single-channel studies reproduce the thesis's numbers (issue 2 acceptance)."""
import numpy as np
import pytest

from hil_bridge.scenarios import studies as S


def test_network_settles_at_minus_t_inverse_c():
    s = S.run_network().summary
    np.testing.assert_allclose(s["theta_final"], [1.0302, 0.3015], atol=1e-4)
    np.testing.assert_allclose(s["theta_final"], s["theta_true"], atol=1e-7)
    assert s["energy_max_increase"] <= 1e-12


def test_network_rls_reaches_the_same_solution():
    s = S.run_network(estimator="rls").summary
    np.testing.assert_allclose(s["theta_final"], [1.0302, 0.3015], atol=1e-4)


def test_first_order_converges_within_one_percent():
    s = S.run_first_order().summary       # lambda 10, 200 s
    np.testing.assert_allclose(s["theta_final"], [0.13333, 0.66667], rtol=0.01)
    assert s["tracking_err_max_last"] < 0.05


def test_first_order_result_does_not_depend_on_the_integration_step():
    a = S.run_first_order(lam=10.0, duration=150.0, ts=0.01).summary["theta_final"]
    b = S.run_first_order(lam=10.0, duration=150.0, ts=0.005).summary["theta_final"]
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_first_order_rls_matches():
    s = S.run_first_order(estimator="rls").summary
    assert s["theta_rel_err_final"] < 0.01


@pytest.fixture(scope="module")
def linear_runs():
    return {
        "lam1": S.run_linear(lam=1.0).summary,
        "lam1e6": S.run_linear(lam=1e6).summary,
        "nobound": S.run_linear(no_gp_bound=True).summary,
        "rls": S.run_linear(estimator="rls").summary,
        "sat": S.run_linear(neuron="saturation", integrator="implicit", substeps=10).summary,
    }


def test_linear_study_matches_the_thesis(linear_runs):
    r = linear_runs
    assert r["lam1"]["converge_time_s"] is not None and r["lam1"]["converge_time_s"] <= 60
    assert r["lam1e6"]["converge_time_s"] is not None and r["lam1e6"]["converge_time_s"] <= 20
    assert r["lam1"]["max_abs_output"] >= 30 * r["lam1e6"]["max_abs_output"]
    # without the g_p bound the output never follows the model
    assert r["nobound"]["tracking_err_max_last"] >= 10 * r["lam1"]["tracking_err_max_last"]
    assert r["nobound"]["converge_time_s"] is None


def test_linear_rls_and_saturation_neuron_reach_the_same_theta(linear_runs):
    r = linear_runs
    ref = np.array(r["lam1"]["theta_final"])
    np.testing.assert_allclose(r["rls"]["theta_final"], ref, rtol=0.01)
    np.testing.assert_allclose(r["sat"]["theta_final"], ref, rtol=0.01)
    assert abs(r["sat"]["converge_time_s"] - r["lam1"]["converge_time_s"]) <= 0.01 * r["lam1"]["converge_time_s"] + 0.2


def test_explicit_substeps_report_their_instability():
    s = S.run_linear(neuron="saturation", integrator="rk4", substeps=10, duration=40.0).summary
    assert s["hopfield_stability_violations"] > 0


def test_pendulum_follows_the_model_and_stays_up():
    r = S.run_pendulum()
    s = r.summary
    assert s["tracking_err_max_last"] <= 0.02
    assert np.max(np.abs(r.series["y"])) < np.pi / 2
    rls = S.run_pendulum(estimator="rls").summary
    assert rls["tracking_err_max_last"] <= 0.02
    # on the nonlinear pendulum both estimators settle on the same theta (not the linearization's)
    np.testing.assert_allclose(rls["theta_final"], s["theta_final"], rtol=0.05)
