"""Design tools: Butterworth, Diophantine (eq. 2-9/2-10), realization, image JSON."""
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from firmware_py.design import ChannelImage, ChannelSpec, DesignError, build_image, butterworth, find_hk
from firmware_py.design.diophantine import closed_loop_poles
from firmware_py.design.realization import controllable_canonical, discretize


def test_butterworth_known_values():
    np.testing.assert_allclose(butterworth(1, 0.2), [1, 0.2])
    np.testing.assert_allclose(butterworth(2, 1.0), [1, math.sqrt(2), 1], rtol=1e-12)
    np.testing.assert_allclose(butterworth(3, 2.0), [1, 4, 8, 8], rtol=1e-12)
    np.testing.assert_array_equal(butterworth(0, 5.0), [1.0])
    roots = np.roots(butterworth(5, 3.0))
    np.testing.assert_allclose(np.abs(roots), 3.0, rtol=1e-10)
    assert np.all(roots.real < 0)


@pytest.mark.parametrize("order,bw", [(-1, 1.0), (1.5, 1.0), (2, 0.0), (2, float("nan"))])
def test_butterworth_rejects(order, bw):
    with pytest.raises(ValueError):
        butterworth(order, bw)


def _random_plant(draw, n, m):
    poles = [draw(st.floats(-5.0, 5.0)) for _ in range(n)]        # p need not be stable
    zeros = [draw(st.floats(-5.0, -0.1)) for _ in range(m)]       # minimum phase
    r1 = draw(st.floats(0.2, 5.0)) * draw(st.sampled_from([-1.0, 1.0]))
    return np.poly(poles), r1 * np.poly(zeros) if m else np.array([r1])


@st.composite
def plants(draw):
    n = draw(st.integers(1, 5))
    m = draw(st.integers(0, n - 1))
    p, r = _random_plant(draw, n, m)
    w0 = draw(st.floats(0.3, 3.0))
    return p, r, butterworth(n - m, w0), butterworth(n, 4 * w0)


def _separated(p, r):
    # common or nearly common roots make the Sylvester matrix singular: skip those draws
    rp, rr = np.roots(p), np.roots(r)
    return rr.size == 0 or np.min(np.abs(rp[:, None] - rr[None, :])) > 0.05


@settings(max_examples=200, deadline=None)
@given(plants())
def test_diophantine_identity_and_closed_loop_poles(case):
    p, r, pstar, q = case
    assume(_separated(p, r))
    # multiple roots are ill-conditioned for np.roots (error ~ eps^(1/k)): keep the target roots distinct
    target = np.roots(np.polymul(np.polymul(pstar, q), r))
    gaps = np.abs(target[:, None] - target[None, :]) + np.eye(target.size) * 1e9
    assume(target.size < 2 or gaps.min() > 0.05)
    sol = find_hk(p, r, pstar, q)
    lhs = np.polyadd(np.polymul(sol.h, r), np.polymul(sol.k, p))
    rhs = np.polymul(q, np.polysub(p, np.polymul(pstar, r) / r[0]))
    size = max(lhs.size, rhs.size)
    lhs = np.concatenate([np.zeros(size - lhs.size), lhs])
    rhs = np.concatenate([np.zeros(size - rhs.size), rhs])
    scale = max(1.0, np.max(np.abs(rhs)))
    assert np.max(np.abs(lhs - rhs)) <= 1e-9 * scale
    assert sol.gp == pytest.approx(1 / r[0])
    # closed-loop poles of the designed controller on the true plant = roots of p* q r (eq. 2-11a)
    got = np.sort_complex(closed_loop_poles(p, r, sol, q))
    want = np.sort_complex(np.roots(np.polymul(np.polymul(pstar, q), r)))
    assert got.size == want.size
    # match each wanted root to the nearest found one (ordering of complex pairs is fragile)
    for w in want:
        assert np.min(np.abs(got - w)) <= 1e-6 * max(1.0, abs(w))


def test_diophantine_thesis_depth_model():
    sol = find_hk([1, 0.07, 0.04, 0], [-0.12], butterworth(3, 1), butterworth(3, 2))
    assert sol.gp == pytest.approx(-1 / 0.12)
    # the first-order AUV fit: course -0.1672/(s+0.499) with p* = s+0.2, q = s+0.8
    s1 = find_hk([1, 0.499], [-0.1672], [1, 0.2], [1, 0.8])
    # N=1: h r + k p = q (p - p* r/r1) -> h*(-0.1672) + k (s+0.499) = (s+0.8)(0.299)
    assert s1.k[0] == pytest.approx(0.299)
    assert s1.h[0] * -0.1672 + 0.299 * 0.499 == pytest.approx(0.8 * 0.299)


@pytest.mark.parametrize("args,match", [
    (([1, 1, 1], [1], [1, 1], [1, 2, 1]), "deg p\\*"),                  # deg p* != N-M
    (([1, 1, 1], [1], [1, 2, 1], [1, 2]), "deg q"),                    # deg q != N
    (([1, 1], [1, 1], [1], [1, 2]), "strictly proper"),                # M >= N
    (([2, 1], [1], [1, 1], [1, 2]), "monic"),                          # non-monic p
    (([1, 1], [1], [1, 1], [2, 2]), "monic"),                          # non-monic q
    (([1, 1], [1], [3, 1], [1, 2]), "monic"),                          # non-monic p*
    (([1, 1], [1], [1, 1], [1, -2]), "observer"),                      # unstable q
    (([1, 1], [1], [1, -1], [1, 2]), "reference model"),               # unstable p*
    (([1, 3, 2], [1, 1], [1, 1], [1, 2, 1]), "singular"),              # common root -1
    (([1, 3, 2], [1, -1], [1, 1], [1, 2, 1]), "non-minimum phase"),    # zero at +1
])
def test_diophantine_bad_inputs(args, match):
    with pytest.raises(DesignError, match=match):
        find_hk(*args)


def test_nonminimum_phase_allowed_explicitly():
    sol = find_hk([1, 3, 2], [1, -1], [1, 1], [1, 2, 1], allow_nonminimum_phase=True)
    assert np.all(np.isfinite(sol.theta))


def test_realization_matches_transfer_function_and_foh_is_exact_for_ramps():
    from scipy import linalg, signal
    den = np.polymul(butterworth(2, 1.0), butterworth(2, 4.0))
    a, b = controllable_canonical(den)
    # last state is w = 1/den(s) x: compare the transfer function of (A, B, e_last)
    c = np.zeros(a.shape[0]); c[-1] = 1.0
    num, den2 = signal.ss2tf(a, b.reshape(-1, 1), c.reshape(1, -1), [[0.0]])
    np.testing.assert_allclose(den2, den / den[0], rtol=1e-12)
    np.testing.assert_allclose(num.ravel(), [0, 0, 0, 0, 1.0], atol=1e-12)
    # FOH is exact for a ramp input: compare with a fine integration of dx/dt = Ax + B t
    ts = 0.1
    f = discretize(a, b, ts, "foh")
    x = np.zeros(4)
    for k in range(20):
        x = f.phi @ x + f.g_prev * (k * ts) + f.g_now * ((k + 1) * ts)
    aug = np.zeros((6, 6)); aug[:4, :4] = a; aug[:4, 4] = b; aug[4, 5] = 1.0
    z = linalg.expm(aug * 2.0) @ np.array([0, 0, 0, 0, 0, 1.0])
    np.testing.assert_allclose(x, z[:4], rtol=1e-9, atol=1e-13)


def _spec(**kw):
    base = dict(n_order=3, ref_bw_rad_s=1, obs_bw_rad_s=2, theta0=(0.1,) * 7, model_num=(-0.12,),
                model_den=(1, .07, .04, 0), gp_beta=0.2, ts_s=0.1)
    base.update(kw)
    return ChannelSpec(**base)


def test_image_json_round_trip_is_exact_and_step_is_bit_identical():
    from firmware_py import dac
    im = build_image(_spec(u_min=-50.0, u_max=50.0, lam=3.0))
    text = im.to_json()
    im2 = ChannelImage.from_json(text)
    assert im2.to_json() == text
    for name in ("f_phi", "q_phi", "f_gy_now", "theta0"):
        assert np.array_equal(getattr(im, name), getattr(im2, name))
    s1, s2 = dac.init(im), dac.init(im2)
    for k in range(300):
        y = math.sin(0.3 * k) + 0.1 * k ** 0.5
        v = 1.0 if (k // 50) % 2 == 0 else -1.0
        assert dac.step(s1, y, v) == dac.step(s2, y, v)
    assert np.array_equal(s1.theta, s2.theta)


def test_image_defaults_observer_to_four_times_reference():
    im = build_image(ChannelSpec(n_order=1, ref_bw_rad_s=0.2, theta0=(0.1, 0.1, 0.1)))
    np.testing.assert_allclose(im.q, [1.0, 0.8])
    assert json.loads(im.to_json())["spec"]["obs_bw_rad_s"] is None


@pytest.mark.parametrize("kw,match", [
    (dict(m_zeros=3), "below N"), (dict(lam=-1.0), "lambda"), (dict(neuron="relu"), "neuron"),
    (dict(integrator="exact", neuron="tanh", maxval=5.0), "exact"), (dict(theta0=(1.0, 2.0)), "theta0"),
    (dict(model_den=(1, 2)), "initial model"), (dict(u_min=1.0, u_max=0.0), "u_min"),
    (dict(neuron="sigmoid", integrator="rkf45"), "maxval"), (dict(ts_s=0.0), "sample time"),
])
def test_image_bad_specs(kw, match):
    with pytest.raises(DesignError, match=match):
        build_image(_spec(**kw))
