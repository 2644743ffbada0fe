"""The batched lockstep runner against run_lockstep of single missions with each run's parameters."""
import numpy as np
import pytest

from firmware_py import vehicle
from hil_bridge.campaign.batch_runner import PlantSettings, RunRecord, run_batch, scalar_plant
from hil_bridge.runner import make_plant, run_lockstep
from hil_bridge.scenarios.config import MISSION_COMMANDS
from hil_bridge.scenarios.missions import mission_metrics, mission_setup
from tests.batch_helpers import dispersed_current, dispersed_limits, dispersed_params

TS_S = 0.1
TICKS = 301          # 30 s


@pytest.fixture(scope="module")
def images():
    """One vehicle image per target (the design step is shared by every run of a campaign)."""
    return {t: mission_setup("waypoints", TS_S, t)[1] for t in ("f64", "c-f32")}


def _settings(seed=15):
    rng = np.random.default_rng(seed)
    return [
        PlantSettings(),                                               # make_plant's nominal plant
        PlantSettings(params=dispersed_params(rng), limits=dispersed_limits(rng), current_ned_fps=dispersed_current(rng),
                      noise_std={"x_ft": 0.3, "y_ft": 0.3, "psi_rad": 0.005, "zdot_fps": 0.01}, seed=101,
                      pos0_ft=(3.0, -2.0, 1.0), psi0_rad=0.2),
        PlantSettings(params=dispersed_params(rng), limits=dispersed_limits(rng), current_ned_fps=dispersed_current(rng),
                      bias={"z_ft": 0.5, "u_fps": -0.05}, noise_std={"q_rps": 0.002}, seed=np.random.SeedSequence(9)),
    ]


@pytest.mark.parametrize("target", ["f64", "c-f32"])
def test_batch_run_equals_single_runs(images, target):
    image = images[target]
    sets = _settings()
    batch = run_batch(sets, [vehicle.init(image) for _ in sets], TICKS, commands=MISSION_COMMANDS, record="full")
    slim = run_batch(sets, [vehicle.init(image) for _ in sets], TICKS, commands=MISSION_COMMANDS)
    for i, s in enumerate(sets):
        plant, sensors = scalar_plant(s)
        ref = run_lockstep(plant, sensors, vehicle.init(image), ticks=TICKS, commands=list(MISSION_COMMANDS))
        got = batch[i]
        np.testing.assert_array_equal(got.actuators, ref.actuators)      # bit for bit
        np.testing.assert_array_equal(got.applied, ref.applied)
        assert np.abs(got.state[:, 6:9] - ref.state[:, 6:9]).max() <= 1e-12
        np.testing.assert_allclose(got.state, ref.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.sensors, ref.sensors, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got.telemetry, ref.telemetry)
        assert got.info["commands"] == ref.info["commands"]
        # the light record gives the single run's metrics
        ref.info["params"] = got.info["params"]
        r0 = got.info["params"]["PF_R0"]
        assert isinstance(slim[i], RunRecord)
        assert mission_metrics(slim[i], r0) == mission_metrics(ref, r0)
        np.testing.assert_array_equal(slim[i].track_ft, ref.state[:, 6:9])
    # the runs differ (each run its own plant), and the first is make_plant's
    assert np.ptp([b.state[-1, 7] for b in batch]) > 0.5
    plant, sensors = make_plant(2.0)
    ref0 = run_lockstep(plant, sensors, vehicle.init(image), ticks=TICKS, commands=list(MISSION_COMMANDS))
    np.testing.assert_array_equal(batch[0].actuators, ref0.actuators)


def test_run_batch_bad_input(images):
    image = images["c-f32"]
    with pytest.raises(ValueError, match="2 plant settings but 1 firmware states"):
        run_batch([PlantSettings()] * 2, [vehicle.init(image)], 10)
    with pytest.raises(ValueError, match="one h_max_s"):
        run_batch([PlantSettings(), PlantSettings(h_max_s=0.02)], [vehicle.init(image) for _ in range(2)], 10)
    with pytest.raises(ValueError, match="record must be"):
        run_batch([PlantSettings()], [vehicle.init(image)], 10, record="all")


def test_per_run_parameter_tables(images):
    """Runs of one batch may fly different gains: a copy of the image's table per run (no rebuild for the
    path-follower gains) equals the single mission whose image was built with that gain."""
    from hil_bridge.scenarios.missions import mission_params

    image = images["c-f32"]
    gains = [("PF_R0", 4.0), ("PF_KY", 0.2)]
    fws = []
    for name, val in gains:
        table = mission_setup("waypoints", TS_S, "c-f32")[0].copy()
        ok, why = table.set(name, val)
        assert ok, why
        fws.append(vehicle.init(image, params=table))
        assert vehicle.rebuild_request(fws[-1]) == ()
    sets = [PlantSettings(), PlantSettings()]
    got = run_batch(sets, fws, TICKS, commands=MISSION_COMMANDS, record="full")
    for (name, val), g in zip(gains, got):
        _, _, fw = mission_setup("waypoints", TS_S, "c-f32", params=mission_params(**{name: val}))
        plant, sensors = make_plant(2.0)
        ref = run_lockstep(plant, sensors, fw, ticks=TICKS, commands=list(MISSION_COMMANDS))
        np.testing.assert_array_equal(g.actuators, ref.actuators)
        assert g.info["params"][name] == val
    assert not np.array_equal(got[0].actuators, got[1].actuators)
