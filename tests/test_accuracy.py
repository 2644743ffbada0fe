"""Accuracy scenario and command: analog network figure, CLI argument errors, JSON shape."""
import json

import numpy as np
import pytest

from hil_bridge.commands.accuracy import parse_word_lengths
from hil_bridge.scenarios import accuracy
from firmware_py.targets.analog import AnalogOptions


def test_analog_network_settles_within_5pct_of_the_equilibrium():
    t, th = accuracy.analog_network(duration=20.0, h=2e-3)
    true = np.array([1.0302, 0.3015])
    assert np.all(np.abs(th[-1] - true) <= 0.05 * true), th[-1]
    # AD534K-class errors (0.25 % gain, 1 mV offset before the x10 stage) and leakage move it, within 5 %
    _, th2 = accuracy.analog_network(AnalogOptions(mult_gain_err=0.0025, mult_offset_v=0.001, leak_per_s=1e-4),
                                     duration=20.0, h=2e-3)
    assert np.all(np.abs(th2[-1] - true) <= 0.05 * true), th2[-1]
    assert np.max(np.abs(th2[-1] - th[-1])) > 1e-4          # the errors do change the result


def test_word_lengths_parse():
    assert parse_word_lengths("12:16") == [12, 13, 14, 15, 16]
    assert parse_word_lengths("16,32") == [16, 32]
    for bad in ("4:8", "x", "12:40"):
        with pytest.raises(ValueError):
            parse_word_lengths(bad)


def test_cli_network_json(capsys):
    from hil_bridge.cli import main
    assert main(["accuracy", "--study", "network", "--targets", "f32,analog", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(rep) >= {"f64", "f32", "analog"}
    assert rep["analog"]["within_5pct"] is True


def test_cli_rejects_unknown_target(capsys):
    from hil_bridge.cli import main
    assert main(["accuracy", "--study", "network", "--targets", "fx99"]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_mission_json_and_plot(capsys, tmp_path):
    """The --mission path end to end (short run): every target and the word-length sweep in the last JSON line."""
    from hil_bridge.cli import main
    png = tmp_path / "acc.png"
    assert main(["accuracy", "--mission", "waypoints", "--targets", "f32,fx16,analog", "--word-lengths", "14:15",
                 "--duration", "60", "--json", "--plot", str(png)]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(rep) == {"f64", "f32", "fx16", "analog", "word_length_sweep"}
    for tg in ("f32", "fx16", "analog"):
        assert np.isfinite(rep[tg]["position_div_ft"]) and "overflow" in rep[tg] and "theta_rel_err_final" in rep[tg]
    a = rep["analog"]
    assert a["rail_hits"] == a["overflow_total"] and "unscaled" in a and "circuit" in a
    assert a["unscaled"]["rail_hits"] > a["rail_hits"]          # 1 V per unit rails far more than the scaled circuit
    assert [r["word_bits"] for r in rep["word_length_sweep"]["rows"]] == [14, 15]
    assert png.stat().st_size > 20_000


def test_cli_first_order_study_analog_json(capsys, tmp_path):
    from hil_bridge.cli import main
    png = tmp_path / "fo.png"
    assert main(["accuracy", "--study", "first-order", "--targets", "analog", "--duration", "40", "--json",
                 "--plot", str(png)]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    a = rep["analog"]
    assert a["unscaled"]["theta_saturated"] and not a["scaled"]["theta_saturated"]
    assert a["scaling_cost_s"] is not None and a["scaling_cost_s"] > 0
    assert png.stat().st_size > 20_000


def test_cli_rejects_bad_plot_name(capsys):
    from hil_bridge.cli import main
    assert main(["accuracy", "--study", "network", "--targets", "analog", "--plot", "x.pdf"]) == 2
    assert "png" in capsys.readouterr().err
