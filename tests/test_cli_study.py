"""CLI: study command output contract and one-line errors."""
import json
import subprocess
import sys

import pytest


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "hil_bridge.cli", *args], capture_output=True, text=True, timeout=120)


def test_study_json_last_line_has_the_contract_keys(tmp_path):
    png = tmp_path / "net.png"
    r = _cli("study", "network", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("study", "theta_final", "theta_true", "converge_time_s", "max_abs_output", "tracking_err_max_last", "params"):
        assert key in d
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args", [
    ("study", "linear", "--lam", "-1"),
    ("study", "linear", "--integrator", "exact", "--neuron", "tanh", "--maxval", "5"),
    ("study", "network", "--no-gp-bound"),
    ("study", "bogus"),
    ("study", "linear", "--neuron", "tanh"),
    ("study", "linear", "--noise", "nan"),
    ("study", "linear", "--substeps", "0"),
    ("study", "network", "--plot", "net.pdf"),
])
def test_bad_input_is_one_line_exit_2(args):
    r = _cli(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    # the program's name, not "hopfield-auv study:" (argparse's default for a subcommand)
    assert len(lines) == 1 and lines[0].startswith("hopfield-auv: error: ")
    assert "Traceback" not in r.stderr and r.stdout == ""
