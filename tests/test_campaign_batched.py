"""The batched campaign path (one batched plant, one firmware state per run) gives the rows of the single case."""
import pytest

from hil_bridge.campaign.case import run_batch, run_serial
from hil_bridge.campaign.results import rows_equal
from hil_bridge.campaign.spec import default_spec


@pytest.mark.parametrize("target", ["f64", "c-f32"])
def test_batched_rows_equal_the_single_cases(target):
    spec = default_spec().replace(duration_s=30.0, runs=4, seed=3, target=target)
    batched = run_batch(spec, [0, 1, 2, 3])
    serial = run_serial(spec, [0, 1, 2, 3])
    assert [r["run_id"] for r in batched] == [0, 1, 2, 3]
    assert rows_equal(batched, serial)
    # the runs really differ (dispersed plants, own noise), so the equality is not one row four times
    assert len({round(r["range_mean_ft"], 9) for r in batched}) == 4


def test_batched_rows_do_not_depend_on_the_batch():
    spec = default_spec().replace(duration_s=20.0, runs=5, seed=4)
    whole = run_batch(spec, range(5))
    parts = run_batch(spec, [3, 1]) + run_batch(spec, [4, 0, 2])
    assert rows_equal(whole, parts)
