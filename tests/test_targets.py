"""Channel targets against the reference step code (independent paths, explicit tolerances)."""
import dataclasses
import math
import tracemalloc

import numpy as np
import pytest
from step_helpers import drive

from firmware_py import dac
from firmware_py.design import build_image
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import THESIS_MODELS, build_channel_image
from firmware_py.params import ParamTable
from firmware_py.targets import channel_module, get_target, record


def _course_image(integrator="exact", substeps=1):
    img = build_channel_image(ParamTable(), "course", THESIS_MODELS["course"], 0.1)
    return build_image(dataclasses.replace(img.spec, integrator=integrator, substeps=substeps))


def _inputs(n):
    t = np.arange(n) * 0.1
    return 0.05 * np.sin(0.3 * t) + 0.02 * np.sin(1.7 * t), 0.04 * np.sign(np.sin(0.05 * t) + 1e-12)


def test_get_target():
    t = get_target("fx16")
    assert (t.kind, t.word_bits) == ("fixed", 16)
    assert get_target("f32").kind == "float"
    for bad in ("fx7", "fx33", "f16", "x"):
        with pytest.raises(ValueError):
            get_target(bad)


def test_f32_target_is_the_reference_code_in_float32():
    img = _course_image()
    ys, vs = _inputs(300)
    mod = channel_module("f32")
    u1, th1 = drive(mod, mod.init(build_target_image(img, "f32")), ys, vs)
    st = dac.init(img, dtype=np.float32, compensated_tc=True)
    u2 = np.zeros(len(ys))
    f = np.float32
    for k, (y, v) in enumerate(zip(ys, vs)):
        # the f32 interface (cf32_step's): float arguments, and the outputs the shell shares held in float32
        dac.step(st, float(f(y)), float(f(v)))
        st.u, st.u_raw, st.y_model, st.track_err = (float(f(x)) for x in (st.u, st.u_raw, st.y_model, st.track_err))
        u2[k] = st.u
    assert np.array_equal(u1, u2)
    assert st.tc_hi.dtype == np.float32 and st.tc_lo.dtype == np.float32 and np.any(st.tc_lo != 0)
    u64, _ = drive(channel_module("f64"), channel_module("f64").init(img), ys, vs)
    assert np.max(np.abs(u1 - u64)) < 1e-4 * max(1.0, np.max(np.abs(u64)))


@pytest.mark.parametrize("w, tol, utol", [(32, 1e-5, 1e-5), (16, 5e-2, 0.1)])
def test_fixed_matches_f64_euler_same_substeps(w, tol, utol):
    """fxW vs the f64 step code with the same Euler sub-steps (isolates the arithmetic), course channel."""
    img = _course_image()
    ys, vs = _inputs(600)
    rst = record.init(build_target_image(img, "record", capacity=700))
    drive(record, rst, ys, vs)
    timg = build_target_image(img, f"fx{w}", ranges=record.signals(rst))
    assert timg.integrator == "euler"
    ref = _course_image("euler", timg.substeps)
    u0, th0 = drive(dac, dac.init(ref), ys, vs)
    mod = channel_module(f"fx{w}")
    st = mod.init(timg)
    u1, th1 = drive(mod, st, ys, vs)
    rel = np.max(np.linalg.norm(th1 - th0, axis=1) / np.linalg.norm(th0, axis=1))
    assert rel < tol, rel
    assert np.max(np.abs(u1 - u0)) <= utol
    assert st.overflow.total() == 0, st.overflow.as_dict()


def test_fixed_saturates_never_wraps():
    img = _course_image()
    ys, vs = _inputs(200)
    rst = record.init(build_target_image(img, "record", capacity=300))
    drive(record, rst, ys, vs)
    mod = channel_module("fx16")
    st = mod.init(build_target_image(img, "fx16", ranges=record.signals(rst)))
    u, _ = drive(mod, st, 50 * ys, 50 * vs)           # 50x the design range
    assert st.overflow.total() > 0
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.4 + 1e-12)
    hi = (1 << 15) - 1
    for a in (st.zy, st.zu, st.t_mat, st.c_vec, st.theta_raw):
        assert np.all(np.abs(a) <= hi + 1)
    assert mod.step(st, math.nan, 0.0) == st.u and st.input_rejects == 1


def _depth_target(target):
    img = build_channel_image(ParamTable(), "depth", THESIS_MODELS["depth"], 0.1)
    ys, vs = _inputs(400)
    rst = record.init(build_target_image(img, "record", capacity=500))
    drive(record, rst, ys, vs)
    mod = channel_module(target)
    st = mod.init(build_target_image(img, target, ranges=record.signals(rst)))
    yl, vl = [float(v) for v in ys], [float(v) for v in vs]
    for k in range(400):
        mod.step(st, yl[k], vl[k])
    return mod, st, yl, vl


@pytest.mark.slow
@pytest.mark.parametrize("target", ["f64", "f32", "fx32", "fx16", "analog"])
def test_no_net_allocation(target):
    """Every target (the vehicle's depth channel, implicit network): 10 000 steps under tracemalloc show no
    net growth in bytes, and 100 000 steps leave the count of live Python memory blocks unchanged (measured
    without tracing, which would make the 100 000 fixed-point and analog steps take many minutes)."""
    import gc
    import sys
    mod, st, yl, vl = _depth_target(target)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(10_000):
        mod.step(st, yl[k % 400], vl[k % 400])
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert after - before < 4096, (target, after - before)
    gc.collect()
    blocks0 = sys.getallocatedblocks()
    for k in range(100_000):
        mod.step(st, yl[k % 400], vl[k % 400])
    gc.collect()
    assert sys.getallocatedblocks() - blocks0 < 64, (target, sys.getallocatedblocks() - blocks0)
