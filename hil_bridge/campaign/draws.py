"""The draws of a campaign: run i's parameter values from its own random stream, alone.

Run i's stream is ``numpy.random.SeedSequence(seed, spawn_key=(i,))``, the i-th child of
``SeedSequence(seed).spawn(N)`` built directly, so a run is drawn without drawing the others and the
values do not depend on how many workers, batches or machines run the campaign. Below it:

- ``spawn_key=(i, 0, k)``: the draw of the dispersed parameter whose stream key is ``k`` (the CRC-32 of its
  name, :meth:`hil_bridge.campaign.spec.Dist.stream_key`), so adding or removing one parameter in a spec
  leaves the draws of the others unchanged;
- ``spawn_key=(i, 1)``: the seed of the run's sensor noise (:func:`sensor_seed`).

A row of draws is ``{"run_id": i, name: value, ...}`` with the parameter names of the spec (units in the
names); :func:`case_values` completes it with the nominal value of every parameter not dispersed.
"""
from __future__ import annotations

import numpy as np

from hil_bridge.campaign.spec import PARAMETERS, CampaignSpec

__all__ = ["run_stream", "draw_run", "draw_runs", "sensor_seed", "case_values", "nominal_values"]


def run_stream(seed: int, run_id: int) -> np.random.SeedSequence:
    """Run ``run_id``'s seed sequence: equal to ``SeedSequence(seed).spawn(N)[run_id]`` for any N > run_id."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(run_id),))


def draw_run(spec: CampaignSpec, run_id: int) -> dict:
    """The draws of one run: ``{"run_id": run_id, parameter: value}`` in spec order."""
    if not 0 <= int(run_id) < spec.runs:
        raise ValueError(f"run id must be in [0, {spec.runs - 1}], got {run_id!r}")
    row = {"run_id": int(run_id)}
    for d in spec.dispersion:
        ss = np.random.SeedSequence(int(spec.seed), spawn_key=(int(run_id), 0, d.stream_key()))
        row[d.name] = d.draw(np.random.default_rng(ss))
    return row


def draw_runs(spec: CampaignSpec, run_ids=None) -> list:
    """The draws of ``run_ids`` (default every run), one row each."""
    ids = range(spec.runs) if run_ids is None else run_ids
    return [draw_run(spec, i) for i in ids]


def sensor_seed(spec: CampaignSpec, run_id: int) -> int:
    """The integer seed of run ``run_id``'s sensor noise generator (its own stream, ``spawn_key=(i, 1)``)."""
    ss = np.random.SeedSequence(int(spec.seed), spawn_key=(int(run_id), 1))
    return int(ss.generate_state(1, np.uint64)[0])


def nominal_values(spec: CampaignSpec) -> dict:
    """Every parameter at its nominal value (target and estimator: the spec's defaults)."""
    out = {name: info.nominal for name, info in PARAMETERS.items()}
    out["target"] = spec.target
    out["estimator"] = spec.estimator
    return out


def case_values(spec: CampaignSpec, draws: dict) -> dict:
    """Every parameter of a run: the nominal values with the run's draws on top (``run_id`` dropped)."""
    out = nominal_values(spec)
    out.update({k: v for k, v in draws.items() if k != "run_id"})
    return out
