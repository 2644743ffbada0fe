"""Range analysis: known signals get the expected formats and volt scales, and the
proposed format round-trips the reference run (f64 vs fixed path) without overflow."""
import json

import numpy as np
import pytest

import fixedpoint as fx
from fixedpoint import QFormat
from test_fixedpoint_oracle import quantize


def test_known_signals_get_expected_formats():
    t = np.linspace(0.0, 20.0, 4001)
    sig = {"depth_ft": 3.0 * np.sin(t),          # |x| <= 3 -> 2x margin = 6 -> int bits 4 (sign incl.)
           "zero": np.zeros(100),
           "rpm": np.linspace(110.0, 750.0, 50),   # 1500 needs 12 int bits
           "tiny": np.array([1e-4, -5e-5]),
           "with_nan": np.array([0.25, np.nan, -0.5, np.inf])}
    r = fx.analyze_ranges(sig, word_bits=16, margin=2.0)
    assert str(r["depth_ft"].fmt) == "s16.12"
    assert str(r["zero"].fmt) == "s16.15"
    assert str(r["rpm"].fmt) == "s16.4"
    assert str(r["tiny"].fmt) == "s16.27"
    assert str(r["with_nan"].fmt) == "s16.14" and r["with_nan"].n_nonfinite == 2
    assert r["rpm"].min == 110.0 and r["rpm"].max == 750.0 and r["with_nan"].n_samples == 4
    r32 = fx.analyze_ranges(sig, word_bits={"depth_ft": 32, "zero": 8, "rpm": 32, "tiny": 16,
                                            "with_nan": 16})
    assert str(r32["depth_ft"].fmt) == "s32.28" and str(r32["zero"].fmt) == "s8.7"
    assert str(fx.analyze_ranges({"rpm": sig["rpm"]}, signed=None)["rpm"].fmt) == "u16.5"


@pytest.mark.parametrize("amax", [1e-9, 0.3, 1.0, 2.0, 3.0, 1000.0, 7.5e6])
@pytest.mark.parametrize("w", [8, 16, 32, 48])
@pytest.mark.parametrize("margin", [1.0, 2.0, 4.0])
def test_proposed_format_is_minimal_cover(amax, w, margin):
    f = fx.propose_format(amax, w, margin)
    assert f.max_value >= margin * amax
    tighter = QFormat(True, w, f.frac_bits + 1)
    assert tighter.max_value < margin * amax


def test_proposed_format_round_trips_reference_run():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0, 0.05, 5000))
    r = fx.analyze_ranges({"x": x}, word_bits=16, margin=2.0)["x"]
    c = fx.new_counter()
    back = fx.to_float(quantize(x, r.fmt, "nearest", counter=c), r.fmt)
    assert int(c[0]) == 0
    assert np.max(np.abs(back - x)) <= r.fmt.lsb / 2


def test_analog_scales_and_json():
    t = np.linspace(0.0, 10.0, 1001)
    sig = {"u": 3.0 * np.sin(t), "z": np.zeros(4)}
    a = fx.analog_scales(sig, v_rail=10.0, margin=2.0)
    assert a["u"].volts_per_unit == pytest.approx(10.0 / (2.0 * np.max(np.abs(sig["u"]))), rel=1e-15)
    assert a["u"].full_scale * a["u"].volts_per_unit == pytest.approx(10.0, rel=1e-15)
    assert a["z"].volts_per_unit == 1.0
    # from SignalRange results (same margin) -> same scale
    r = fx.analyze_ranges(sig, word_bits=16, margin=2.0)
    assert fx.analog_scales(r)["u"] == a["u"]
    d = json.loads(json.dumps({"ranges": fx.to_json_dict(r), "analog": fx.to_json_dict(a)}))
    assert d["ranges"]["u"]["format"]["name"] == "s16.12"
    assert QFormat.from_dict(d["ranges"]["u"]["format"]) == r["u"].fmt
    assert d["analog"]["u"]["v_rail"] == 10.0
