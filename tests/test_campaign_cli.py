"""A small campaign end to end through the command: files, rows equal to run_case, summary, replay."""
import json
import math
import os

import pytest

from hil_bridge.campaign.case import run_case
from hil_bridge.campaign.results import wilson_interval
from hil_bridge.campaign.spec import default_spec
from hil_bridge.cli import main

pd = pytest.importorskip("pandas")

ARGS = ["--runs", "4", "--seed", "3", "--duration", "30"]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    rc = main(["campaign", *ARGS, "--out", str(out), "--json"])
    assert rc == 0
    return out


def test_files_and_table(campaign):
    for f in ("runs.parquet", "runs.csv", "summary.json", "metrics.png", "drivers.png", "tracks.png"):
        assert (campaign / f).stat().st_size > 0, f
    pq = pd.read_parquet(campaign / "runs.parquet")
    csv = pd.read_csv(campaign / "runs.csv", keep_default_na=False, na_values=[""])
    assert list(pq["run_id"]) == [0, 1, 2, 3] and list(csv.columns) == list(pq.columns)
    for c in ("range_mean_ft", "divergence_max_ft", "added_mass_factor"):
        assert (csv[c] - pq[c]).abs().max() < 1e-12 * max(1.0, pq[c].abs().max())


def test_rows_equal_run_case_of_each_run(campaign):
    pq = pd.read_parquet(campaign / "runs.parquet")
    spec = default_spec(runs=4, seed=3, duration_s=30.0)
    for i in (0, 3):
        row, _ = run_case(spec, i)
        got = pq.iloc[i].to_dict()
        diff = [k for k in got if not _same(got[k], row[k] if not hasattr(row[k], "item") else row[k].item())]
        assert diff == [], diff
        assert not any(k.startswith("_") for k in got)


def test_summary_counts_and_wilson_bounds(campaign):
    s = json.loads((campaign / "summary.json").read_text())
    pq = pd.read_parquet(campaign / "runs.parquet")
    k, n = int(pq["failed"].sum()), len(pq)
    assert (s["runs"], s["failed"]) == (n, k)
    z = 1.959963984540054
    p = k / n
    r = z * math.sqrt(z * z + 4 * n * p * (1 - p))
    lo = 0.0 if k == 0 else (2 * n * p + z * z - r) / (2 * (n + z * z))
    hi = 1.0 if k == n else (2 * n * p + z * z + r) / (2 * (n + z * z))
    assert s["failure_rate_ci95"] == pytest.approx([lo, hi], abs=1e-12)
    assert list(wilson_interval(k, n)) == s["failure_rate_ci95"]
    m = s["metrics"]["range_mean_ft"]
    assert m["count"] == 4 and m["p50"] == pytest.approx(pq["range_mean_ft"].median(), rel=1e-12)
    assert m["max"] == pq["range_mean_ft"].max()
    assert set(s["drivers_spearman"]) <= set(pq.columns)


def test_replay_writes_the_run_directory_and_equals_the_row(campaign, tmp_path, capsys):
    out = tmp_path / "case2"
    rc = main(["campaign", *ARGS, "--replay", "2", "--out", str(out), "--json"])
    assert rc == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for f in ("ticks.csv", "summary.json", "xy.png"):
        assert (out / f).exists(), f
    row = pd.read_parquet(campaign / "runs.parquet").iloc[2].to_dict()
    for k, v in row.items():
        g, v = got[k], v.item() if hasattr(v, "item") else v
        assert (g is None and isinstance(v, float) and math.isnan(v)) or _same(g, v), k
    ticks = pd.read_csv(out / "ticks.csv")
    assert len(ticks) == 301 and os.path.getsize(out / "summary.json") > 0
