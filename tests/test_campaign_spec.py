"""Campaign spec: the TOML file, the distributions, the failure definition and every bad-input path."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.campaign.spec import (COEF_GROUPS, PARAMETERS, CampaignSpecError, default_spec, load_spec,
                                      parse_dist, parse_spec)
from hil_bridge.cli import main


def test_the_committed_default_file_is_the_default_dispersion():
    a = load_spec("campaigns/dispersed.toml")
    b = default_spec(runs=1000, seed=1)
    assert a.dispersion == b.dispersion and a.failure == b.failure and a.runs == 1000


def test_distributions_parse_to_their_numbers():
    d = parse_dist("added_mass_factor", {"normal": 20, "unit": "%"})
    assert d.kind == "normal" and d.mean == 1.0 and d.sigma == pytest.approx(0.2, rel=1e-15)
    d = parse_dist("zG_ft", {"normal": 0.01, "mean": 0.09})
    assert (d.sigma, d.mean) == (0.01, 0.09)
    assert parse_dist("current_speed_fps", {"uniform": [0.1, 0.3]}).low == 0.1
    assert parse_dist("noise_x_ft", 0.5).value == 0.5
    assert parse_dist("param_PF_R0", {"fixed": 6}).value == 6.0
    c = parse_dist("estimator", {"choice": ["hopfield", "fixed"], "weights": [3, 1]})
    assert c.values == ("hopfield", "fixed") and c.weights == (0.75, 0.25)


def test_to_dict_parses_back_to_the_same_spec():
    a = parse_spec({"campaign": {"runs": 3}, "dispersion": {
        "zG_ft": {"normal": 0.01}, "added_mass_factor": {"normal": 5, "unit": "%"}, "x0_ft": {"uniform": [-5, 5]},
        "estimator": {"choice": ["hopfield", "fixed"], "weights": [1, 3]}, "noise_x_ft": 0.0}})
    d = a.to_dict()
    b = parse_spec({"campaign": {k: d[k] for k in ("runs", "seed", "mission", "duration_s", "ts_s", "target",
                                                   "estimator", "models", "batch_size", "rls_p0")},
                    "dispersion": d["dispersion"], "failure": d["failure"]})
    assert b == a


def test_groups_split_the_coefficients_without_overlap():
    names = [n for g in COEF_GROUPS.values() for n in g]
    assert len(names) == len(set(names))
    assert "Zwdot" in COEF_GROUPS["added_mass"] and "Zw" in COEF_GROUPS["linear_damping"]
    assert "Ndr" in COEF_GROUPS["control_derivatives"] and "Zwdot" not in COEF_GROUPS["control_derivatives"]


BAD = [
    ({"dispersion": {"hull_length_ft": 1.0}}, "dispersion.hull_length_ft"),
    ({"dispersion": {"zG_ft": {"gamma": 1.0}}}, "dispersion.zG_ft"),
    ({"dispersion": {"zG_ft": {"normal": 0.1, "uniform": [0, 1]}}}, "dispersion.zG_ft"),
    ({"dispersion": {"zG_ft": {"normal": 0.1, "units": "%"}}}, "dispersion.zG_ft"),
    ({"dispersion": {"zG_ft": {"normal": -0.1}}}, "sigma must be >= 0"),
    ({"dispersion": {"zG_ft": {"normal": 0.1, "unit": "ft"}}}, "dispersion.zG_ft"),
    ({"dispersion": {"current_speed_fps": {"uniform": [0.3, 0.1]}}}, "empty"),
    ({"dispersion": {"current_speed_fps": {"uniform": [-1.0, 0.1]}}}, "dispersion.current_speed_fps"),
    ({"dispersion": {"current_speed_fps": {"uniform": [0.0, "a"]}}}, "dispersion.current_speed_fps"),
    ({"dispersion": {"surface_tau_s": -0.1}}, "dispersion.surface_tau_s"),
    ({"dispersion": {"surface_rate_rps": {"normal": 10, "unit": "%"}}}, "dispersion.surface_rate_rps"),
    ({"dispersion": {"bias_x_ft": {"normal": 10, "unit": "%"}}}, "zero nominal"),
    ({"dispersion": {"param_PF_KX": 99.0}}, "dispersion.param_PF_KX"),
    ({"dispersion": {"target": {"choice": ["f64", "f17"]}}}, "dispersion.target"),
    ({"dispersion": {"target": {"normal": 1}}}, "dispersion.target"),
    ({"dispersion": {"estimator": {"choice": []}}}, "dispersion.estimator"),
    ({"dispersion": {"estimator": {"choice": ["hopfield", "lms"]}}}, "dispersion.estimator"),
    ({"dispersion": {"estimator": {"choice": ["hopfield", "rls"], "weights": [1]}}}, "weights"),
    ({"dispersion": {"noise_x_ft": float("nan")}}, "dispersion.noise_x_ft"),
    ({"campaign": {"target": "f17"}}, "campaign.target"),
    ({"campaign": {"target": "c-f32", "estimator": "rls"}}, "rls"),
    ({"campaign": {"runs": 0}}, "campaign.runs"),
    ({"campaign": {"runs": 2.5}}, "campaign.runs"),
    ({"campaign": {"mission": "loiter"}}, "campaign.mission"),
    ({"campaign": {"ts_s": 2.0}}, "campaign.ts_s"),
    ({"campaign": {"walltime": 3}}, "campaign.walltime"),
    ({"campaign": {"rls_p0": 0}}, "campaign.rls_p0"),
    ({"failure": {"range_after_resolve_max_ft": -1}}, "failure.range_after_resolve_max_ft"),
    ({"failure": {"wobble": True}}, "failure.wobble"),
    ({"failure": {"failsafe": "yes"}}, "failure.failsafe"),
    ({"plant": {}}, "plant"),
]


@pytest.mark.parametrize("doc,key", BAD, ids=[k for _, k in BAD])
def test_bad_spec_is_one_line_naming_the_key(doc, key):
    with pytest.raises(CampaignSpecError) as e:
        parse_spec(doc)
    msg = str(e.value)
    assert key in msg and "\n" not in msg, msg


def _toml(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("text,key", [
    ('[dispersion]\nhull_length_ft = 1.0\n', "dispersion.hull_length_ft"),
    ('[dispersion]\nzG_ft = {normal = -1}\n', "dispersion.zG_ft"),
    ('[dispersion]\ncurrent_speed_fps = {uniform = [0.5, 0.1]}\n', "dispersion.current_speed_fps"),
    ('[campaign]\ntarget = "f17"\n', "campaign.target"),
    ('[campaign\n', "not valid TOML"),
])
def test_cli_bad_spec_exits_2_with_one_line_before_any_run(tmp_path, capsys, text, key):
    rc = main(["campaign", _toml(tmp_path, text), "--runs", "2", "--duration", "5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and lines[0].startswith("hopfield-auv: error:"), err
    assert "Traceback" not in err and not (tmp_path / "o" / "runs.csv").exists()


@pytest.mark.parametrize("argv,key", [
    (["--runs", "0"], "--runs"),
    (["--estimator", "lms"], "--estimator"),
    (["--target", "f17"], "--target"),
    (["--mission", "loiter"], "--mission"),
    (["no-such-spec.toml"], "no such file"),
    (["--replay", "7", "--runs", "3"], "--replay"),
    (["--replay", "1", "--runs", "3"], "--replay needs --out"),
    (["--target", "c-f32", "--estimator", "rls"], "rls"),
    (["--workers", "-1"], "--workers"),
    (["--scheduler", "tcp://127.0.0.1:1"], "tcp://127.0.0.1:1"),
    (["--scheduler", "no-port"], "--scheduler"),
])
def test_cli_bad_flags_exit_2_one_line(tmp_path, capsys, argv, key):
    rc = main(["campaign", *argv, "--duration", "5"] + (["--out", str(tmp_path)] if "--out" not in key else []))
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and key in err, err


@settings(max_examples=60, deadline=None)
@given(sigma=st.floats(0, 5), mean=st.floats(0, 1), seed=st.integers(0, 2 ** 32))
def test_normal_draws_stay_in_the_parameters_bounds(sigma, mean, seed):
    d = parse_dist("zG_ft", {"normal": sigma, "mean": mean})
    v = d.draw(np.random.default_rng(seed))
    info = PARAMETERS["zG_ft"]
    assert info.lo <= v <= info.hi and math.isfinite(v)


@settings(max_examples=60, deadline=None)
@given(lo=st.floats(0, 5), w=st.floats(0, 5), seed=st.integers(0, 2 ** 32))
def test_uniform_draws_stay_in_the_range(lo, w, seed):
    hi = min(5.0, lo + w)
    v = parse_dist("current_speed_fps", {"uniform": [lo, hi]}).draw(np.random.default_rng(seed))
    assert lo <= v <= hi
