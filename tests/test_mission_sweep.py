"""The following-range sweep of ch. IV.D.4 from the mission command."""
import json

import pytest

from hil_bridge.cli import main


def test_sweep_prints_one_row_per_r0_and_the_best(capsys, tmp_path):
    png = tmp_path / "r0.png"
    rc = main(["mission", "waypoints", "--mavlink", "none", "--duration", "40", "--sweep-look-ahead", "0:4:2",
               "--json", "--plot", str(png)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["r0_ft"] for r in d["rows"]] == [0.0, 2.0, 4.0]
    assert d["best_range_mean_r0_ft"] == min(d["rows"], key=lambda r: r["range_mean_ft"])["r0_ft"]
    # R0 = 0: the following point is the reference point itself
    assert d["rows"][0]["follow_err_mean_ft"] == pytest.approx(d["rows"][0]["range_mean_ft"])
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("arg", ["0:4", "4:0:2", "0:4:0", "a:b:c", "0:1000:1"])
def test_bad_sweep_is_one_line_exit_2(arg, capsys):
    assert main(["mission", "waypoints", "--mavlink", "none", "--sweep-look-ahead", arg]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sweep-look-ahead" in err[0]
