"""Hopfield network and RLS estimators against closed forms."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import linalg

from firmware_py.estimators import hopfield, rls
from firmware_py.estimators.expm import ExpmWork, expm_into

T2 = np.array([[-1.0, 0.1], [0.1, -2.0]])
C2 = np.array([1.0, 0.5])
TRUE2 = -np.linalg.solve(T2, C2)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.floats(1e-3, 1e6), st.integers(0, 2 ** 31 - 1))
def test_expm_matches_scipy(n, scale, seed):
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(n, n))
    a = -(g @ g.T) * scale / n            # negative semi-definite, as the Hopfield T
    a = np.pad(a, ((0, 1), (0, 1)))
    a[:n, n] = rng.normal(size=n) * scale
    out = np.zeros_like(a)
    expm_into(a, out, ExpmWork(n + 1))
    ref = linalg.expm(a)
    # squaring amplifies rounding, and scaling-and-squaring is accurate normwise, not per element: against the
    # largest entry, 1.4e-7 was seen at a norm of 2e5 (n = 6), so the bound is normwise 1e-6
    np.testing.assert_allclose(out, ref, rtol=1e-7, atol=1e-6 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("integrator,neuron,tol", [
    ("exact", "linear", 1e-12), ("exact", "saturation", 1e-12), ("rk4", "linear", 1e-9),
    ("euler", "linear", 1e-6), ("implicit", "saturation", 1e-9), ("rkf45", "tanh", 1e-5),
])
def test_two_neuron_network_settles_at_minus_t_inverse_c(integrator, neuron, tol):
    net = hopfield.standalone((0.1, 0.1), integrator=integrator, neuron=neuron, substeps=20,
                              maxval=10.0 if neuron != "linear" else math.inf, ts_s=0.1)
    for _ in range(300):
        hopfield.update(net, T2, C2)
    np.testing.assert_allclose(net.theta, TRUE2 if neuron != "tanh" else TRUE2, atol=tol if neuron != "tanh" else 2e-2)


def test_exact_matches_closed_form_trajectory():
    net = hopfield.standalone((0.1, 0.1), lam=2.0, ts_s=0.05)
    t = 0.0
    v0 = np.array([0.1, 0.1])
    for _ in range(40):
        hopfield.update(net, T2, C2)
        t += 0.05
        # V(t) = e^{lam T t} (V0 - V*) + V*
        want = linalg.expm(2.0 * T2 * t) @ (v0 - TRUE2) + TRUE2
        np.testing.assert_allclose(net.theta, want, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("neuron,integrator", [("linear", "exact"), ("tanh", "rkf45"), ("sigmoid", "rkf45"),
                                               ("saturation", "rk4")])
def test_energy_never_increases_while_t_c_held(neuron, integrator):
    net = hopfield.standalone((0.05, 0.05), neuron=neuron, integrator=integrator, maxval=3.0 if neuron != "linear" else math.inf,
                              ts_s=0.05, substeps=10)
    e_prev = hopfield.energy(net, T2, C2)
    for _ in range(200):
        hopfield.update(net, T2, C2)
        e = hopfield.energy(net, T2, C2)
        assert e <= e_prev + 1e-12
        e_prev = e


def test_sigmoid_equilibrium_is_least_squares_when_inside_its_range():
    net = hopfield.standalone((0.1, 0.1), neuron="sigmoid", integrator="rkf45", maxval=5.0, ts_s=0.5)
    for _ in range(200):
        hopfield.update(net, T2, C2)
    np.testing.assert_allclose(net.theta, TRUE2, atol=1e-4)


def test_stability_check_reports_explicit_instability():
    net = hopfield.standalone((0.1, 0.1), integrator="euler", substeps=1, lam=30.0, ts_s=0.1)
    hopfield.update(net, T2, C2)
    assert net.stab_max == pytest.approx(30.0 * 3.0 * 0.1)    # lam tr(-T) h
    assert net.stab_violations == 1


def test_rls_solves_least_squares_exactly():
    rng = np.random.default_rng(1)
    theta = np.array([0.5, -2.0, 3.0])
    from types import SimpleNamespace
    image = SimpleNamespace(n_params=3, theta0=np.zeros(3), rls_forget=1.0, spec=SimpleNamespace(rls_p0=1e8))
    st_ = rls.init(image)
    phis = rng.normal(size=(200, 3))
    xs = phis @ theta + rng.normal(scale=0.01, size=200)
    for phi, x in zip(phis, xs):
        rls.update(st_, None, None, phi, float(x))
    ls = np.linalg.lstsq(phis, xs, rcond=None)[0]
    np.testing.assert_allclose(st_.theta, ls, rtol=1e-5, atol=1e-6)


def test_gp_bound_keeps_sign_and_magnitude():
    net = hopfield.standalone((0.0, 0.0, 0.3), neuron="tanh", integrator="rkf45", maxval=4.0)
    assert hopfield.apply_gp_bound(net, 1.0, -1.0)
    assert net.theta[-1] == -1.0
    assert math.tanh(net.u[-1] / 4.0) * 4.0 == pytest.approx(-1.0)
    assert not hopfield.apply_gp_bound(net, 1.0, -1.0)
