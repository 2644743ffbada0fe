"""The f32 target's double-word weight filter (eq. 3-11) against a float64 recurrence of the same float32
increments: the pair hi + lo must carry ~2x float32's mantissa, plain float32 storage must not."""
import dataclasses

import numpy as np
from hypothesis import given, settings, strategies as st

from firmware_py import dac
from firmware_py.dac import channel as ch
from firmware_py.design import build_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_channel_image
from firmware_py.params import ParamTable


def _image():
    p = ParamTable()
    return build_channel_image(p, "surge", THESIS_MODELS["surge"], 0.1)


def _run(state, phis, xs):
    """Drive only the weight filter; returns (hi + lo in float64, float64 recurrence of the same increments)."""
    npar = state.npar
    ref = np.zeros(npar * npar + npar)
    d = float(state.tc_decay)
    err = 0.0
    for phi, x in zip(phis, xs):
        phi32 = phi.astype(np.float32)
        x32 = float(np.float32(x))
        ch._weight_filter_dw(state, phi32, x32)
        inc = state.tc_inc.astype(np.float64)           # the float32-rounded increment the target used
        ref = d * ref + inc
        got = state.tc_hi.astype(np.float64) + state.tc_lo.astype(np.float64)
        err = max(err, float(np.max(np.abs(got - ref)) / max(1e-300, np.max(np.abs(ref)))))
    return err


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 1e3), decay_pole=st.floats(0.05, 5.0))
def test_double_word_tc_matches_float64_recurrence(seed, scale, decay_pole):
    img = _image()
    spec = dataclasses.replace(img.spec, alpha_rad_s=decay_pole)
    img = build_image(spec)
    s32 = dac.init(img, dtype=np.float32, compensated_tc=True)
    rng = np.random.default_rng(seed)
    n = 400
    base = rng.normal(size=s32.npar)
    # nearly collinear regressors, as in closed loop: one strong direction plus small excitation
    phis = scale * (base[None, :] * rng.normal(1.0, 0.05, size=(n, 1)) + 1e-3 * rng.normal(size=(n, s32.npar)))
    xs = phis @ rng.normal(size=s32.npar)
    err = _run(s32, phis, xs)
    assert err < 2e-13, err          # float32 eps^2 ~ 3.6e-15 times the accumulation length (measured <= 1.6e-14)


def test_plain_float32_storage_is_what_the_pair_fixes():
    """The same drive with T and C rounded to float32 every tick: errors at float32 level (>= 1e-8)."""
    img = _image()
    s32 = dac.init(img, dtype=np.float32, compensated_tc=True)
    rng = np.random.default_rng(7)
    n = 400
    phis = rng.normal(size=(n, s32.npar)) * 3.0
    xs = phis @ rng.normal(size=s32.npar)
    d32, g32 = s32.tc_decay, s32.tc_gain
    plain = np.zeros(s32.npar * s32.npar + s32.npar, np.float32)
    ref = np.zeros_like(plain, dtype=np.float64)
    worst_plain = 0.0
    for phi, x in zip(phis, xs):
        phi32 = phi.astype(np.float32)
        inc = np.concatenate([np.outer(phi32, phi32).ravel() * -g32, phi32 * (g32 * np.float32(x))]).astype(np.float32)
        plain = (d32 * plain + inc).astype(np.float32)
        ref = float(d32) * ref + inc.astype(np.float64)
        worst_plain = max(worst_plain, float(np.max(np.abs(plain - ref)) / np.max(np.abs(ref))))
    err_pair = _run(s32, phis, xs)
    assert worst_plain > 1e-8 and err_pair < 1e-3 * worst_plain, (worst_plain, err_pair)
