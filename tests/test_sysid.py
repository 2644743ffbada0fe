"""System identification: SVF regressors against lsim, exact recovery of known models, AUV channel fits, CLI."""
import json
import math

import numpy as np
import pytest
from scipy import signal

from firmware_py.design import sysid
from hil_bridge import cli
from hil_bridge.scenarios import sysid_study

TS = 0.1


def _square(n, w, lo=-1.0, hi=1.0):
    t = np.arange(n) * TS
    return np.where(np.sin(w * t) >= 0.0, hi, lo), t


def test_svf_filter_matches_lsim():
    t = np.arange(3000) * TS
    x = np.sin(0.3 * t) + 0.2 * np.sin(1.1 * t)  # starts at 0, as identification data do
    f = sysid.svf_filter(x, TS, 3, 0.5, "foh")
    for k in range(4):
        num = np.zeros(k + 1)
        num[0] = 1.0
        _, yk, _ = signal.lsim((num, np.poly([-0.5] * 3)), x, t, interp=True)
        assert np.abs(yk - f[:, k]).max() < 1e-9


def test_simulate_tf_matches_lsim_zoh():
    u, t = _square(2000, 0.2)
    num, den = [0.3, 0.2], [1.0, 1.2, 0.5]
    _, y_ref, _ = signal.lsim((num, den), u, t, interp=False)
    assert np.abs(sysid.simulate_tf(num, den, u, TS) - y_ref).max() < 1e-10


@pytest.mark.parametrize("num, den, n, m", [
    ([0.25], [1.0, 0.4], 1, 0),
    ([-0.1, 0.3], [1.0, 0.9, 0.2], 2, 1),
    ([0.5, 0.1, 0.02], [1.0, 1.3, 0.6, 0.05], 3, 2),
])
def test_recovers_known_linear_model(num, den, n, m):
    u, t = _square(4000, 0.1)
    _, y, _ = signal.lsim((num, den), u, t, interp=False)  # zero-order-held input, independent simulator
    r = sysid.fit_model(u, y, TS, n, m, lam=0.5, refine=False)
    assert r["stable"]
    assert np.allclose(r["den"], den, rtol=2e-3, atol=2e-4)
    assert np.allclose(r["num"], num, rtol=2e-3, atol=2e-4)
    assert r["mean_abs_error"] < 1e-3 * np.abs(y).max()
    # the output-error refinement cannot make a near-exact fit worse
    r2 = sysid.fit_model(u, y, TS, n, m, lam=0.5, refine=True)
    assert r2["mean_abs_error"] <= r["mean_abs_error"] * (1 + 1e-9)


def test_unstable_model_has_infinite_error():
    u, _ = _square(500, 0.1)
    y = sysid.simulate_tf([1.0], [1.0, 0.5], u, TS)
    assert sysid._mae([1.0], [1.0, -0.1], u, y, TS) == math.inf
    assert not sysid.is_stable([1.0, 0.0, 1.0])  # marginal counts as unstable
    with pytest.raises(ValueError):
        sysid.identify(u, y[:-1], TS)
    with pytest.raises(ValueError):
        sysid.fit_svf(u, y, TS, 2, 2, 0.5)


def test_model_orders_table():
    assert sysid.model_orders(3) == [(1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (3, 2)]
    assert len(sysid.model_orders(5)) == 15


@pytest.fixture(scope="module")
def initial_models():
    return sysid_study.initial_channel_models(2.0)


def test_first_order_models_near_thesis(initial_models):
    for ch, (num, den) in initial_models.items():
        tnum, tden = sysid_study.THESIS_FIRST_ORDER[ch]
        dc, tdc = num[0] / den[1], tnum[0] / tden[1]
        print(f"{ch}: identified {num[0]:.5g}/(s+{den[1]:.5g}) DC {dc:.5g}; "
              f"thesis {tnum[0]:.5g}/(s+{tden[1]:.5g}) DC {tdc:.5g} ({100 * (dc / tdc - 1):+.1f} %)")
        assert dc == pytest.approx(tdc, rel=0.10)
        assert den[0] == 1.0 and den[1] > 0.0  # stable first-order pole


def test_initial_models_cached_and_copied(initial_models):
    again = sysid_study.initial_channel_models(2.0)
    assert again == initial_models
    again["course"][0][0] = 99.0
    assert sysid_study.initial_channel_models(2.0)["course"][0][0] != 99.0
    with pytest.raises(ValueError):
        sysid_study.initial_channel_models(-2.0)


def test_stern_only_course_gain_is_the_large_signal_gain():
    # with the stern rudder alone the +-0.4 rad square wave sees the nonlinear turn (0.0919/0.4 = 0.23)
    r = sysid_study.identify_channel("course", orders=[(1, 0)], refine=False, bow="none")
    assert r["first_order"]["dc_gain"] == pytest.approx(-0.0919 / 0.4, rel=0.05)


def test_data_are_deviations_from_trim():
    d = sysid_study.channel_data("surge", duration_s=50.0)
    assert d["u_trim"] == pytest.approx(436.643, rel=1e-5)
    assert d["y"][0] == 0.0
    assert d["u"][0] == pytest.approx(480.0 - d["u_trim"])
    assert set(np.round(d["u"] + d["u_trim"], 9)) <= {480.0, 260.0}
    with pytest.raises(ValueError):
        sysid_study.channel_data("roll")


def _cli_json(capsys, argv):
    rc = cli.main(argv)
    out = capsys.readouterr().out.strip().splitlines()
    return rc, json.loads(out[-1])


def test_cli_sysid_json_and_plot(capsys, tmp_path):
    png = tmp_path / "course.png"
    rc, js = _cli_json(capsys, ["sysid", "--channel", "course", "--no-refine", "--json", "--plot", str(png)])
    assert rc == 0
    assert png.stat().st_size > 10000
    c = js["course"]
    assert len(c["models"]) == 15
    assert {"N", "M", "num", "den", "mean_abs_error"} <= set(c["models"][0])
    assert set(c["first_order"]) == {"num", "den", "dc_gain"}
    # unstable least-squares fits are JSON null
    unstable = [mm for mm in c["models"] if not mm["stable"]]
    assert unstable and all(mm["mean_abs_error"] is None for mm in unstable)
    assert c["first_order"]["dc_gain"] == pytest.approx(-0.335, rel=0.10)


def test_cli_sysid_surge_refined(capsys):
    rc, js = _cli_json(capsys, ["sysid", "--channel", "surge", "--json"])
    assert rc == 0 and list(js) == ["surge", "settings"]
    fo = js["surge"]["first_order"]
    assert fo["dc_gain"] == pytest.approx(0.0045804, rel=0.05)


def test_cli_trim_json(capsys):
    rc, js = _cli_json(capsys, ["trim", "--speed", "2", "--json"])
    assert rc == 0
    assert js["trim_rpm"] == pytest.approx(436.643, rel=1e-5)
    assert js["course"]["dc_gain"] == pytest.approx(-0.3348, rel=0.02)
    assert js["depth"]["dc_gain"] == pytest.approx(2.080, rel=0.03)
    assert js["surge"]["dc_gain"] == pytest.approx(0.0045804, rel=0.01)
    tr = js["full_rudder_turn_rate_rad_s"]
    assert tr["stern_only"] == pytest.approx(-0.0919, rel=0.02)
    assert tr["bow_opposite"] < tr["stern_only"] < 0


def test_cli_bad_input(capsys):
    assert cli.main(["trim", "--speed", "9"]) == 2
    assert "error" in capsys.readouterr().err
    assert cli.main(["sysid", "--channel", "roll"]) == 2      # main returns parse errors too
    assert cli.main(["sysid", "--channel", "surge", "--plot", "x.pdf"]) == 2
