"""Campaign draws: run i's values come from its own stream, whatever else is drawn."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.campaign.draws import draw_run, draw_runs, run_stream, sensor_seed
from hil_bridge.campaign.spec import DEFAULT_DISPERSION, default_spec, parse_spec


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 63 - 1), n=st.integers(1, 40), data=st.data())
def test_run_stream_is_the_spawned_child(seed, n, data):
    i = data.draw(st.integers(0, n - 1))
    a = np.random.SeedSequence(seed).spawn(n)[i].generate_state(4)
    assert np.array_equal(run_stream(seed, i).generate_state(4), a)


def test_run_alone_equals_run_of_the_full_draw():
    spec = default_spec(runs=50, seed=7)
    full = draw_runs(spec)
    for i in (0, 13, 49):
        assert draw_run(spec, i) == full[i]
    assert draw_runs(spec, [49, 13]) == [full[49], full[13]]       # order of the ids does not matter


def test_different_seeds_and_runs_differ():
    a, b = default_spec(runs=10, seed=1), default_spec(runs=10, seed=2)
    ra, rb = draw_run(a, 3), draw_run(b, 3)
    assert ra["added_mass_factor"] != rb["added_mass_factor"]
    assert draw_run(a, 3)["added_mass_factor"] != draw_run(a, 4)["added_mass_factor"]
    assert sensor_seed(a, 3) != sensor_seed(a, 4) and sensor_seed(a, 3) != sensor_seed(b, 3)


def test_parameters_draw_independently_of_each_other():
    base = {"added_mass_factor": {"normal": 10.0, "unit": "%"}}
    more = {"zG_ft": {"normal": 0.01}, **base}
    a = parse_spec({"campaign": {"runs": 5, "seed": 3}, "dispersion": base})
    b = parse_spec({"campaign": {"runs": 5, "seed": 3}, "dispersion": more})
    for i in range(5):
        assert draw_run(a, i)["added_mass_factor"] == draw_run(b, i)["added_mass_factor"]


def test_normal_percent_sample_moments():
    # 2000 runs of the default 10 % sigma: the sample mean is within 4 standard errors of 1, the sample
    # standard deviation within 4 of its standard error sigma / sqrt(2 n)
    spec = default_spec(runs=2000, seed=11)
    v = np.array([r["linear_damping_factor"] for r in draw_runs(spec)])
    n, sigma = len(v), 0.1
    assert abs(v.mean() - 1.0) < 4 * sigma / np.sqrt(n)
    assert abs(v.std(ddof=1) - sigma) < 4 * sigma / np.sqrt(2 * n)
    u = np.array([r["current_speed_fps"] for r in draw_runs(spec)])
    assert 0.0 <= u.min() and u.max() <= 0.3 and abs(u.mean() - 0.15) < 4 * 0.3 / np.sqrt(12 * n)
    assert DEFAULT_DISPERSION["noise_x_ft"] == 0.5 and all(r["noise_x_ft"] == 0.5 for r in draw_runs(spec, [0, 1]))
