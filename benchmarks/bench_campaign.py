"""Campaign speed: dispersed waypoint missions one at a time (``run_lockstep`` per mission) against the batched
runner (:func:`hil_bridge.campaign.batch_runner.run_batch`, one batched plant per batch), in the same run.

Every run has its own plant: the hydrodynamic coefficients, mass, zG, xB, inertias and cross-flow drag
scaled by 1 + U(-20 %, +20 %), sensor noise, a water current up to 0.5 ft/s. The one-at-a-time path flies
the first ``--single`` runs; the batched path flies all ``--runs`` in batches of ``--batch`` on ``--procs``
processes (the stand-in for the campaign's Dask workers: one process per core, one thread each) and
computes each run's :func:`~hil_bridge.scenarios.missions.mission_metrics` where it ran. The first
``--single`` runs of both paths are compared (actuators bit for bit). The batched wall time includes the set-up
(one vehicle image per process, a firmware state and a trim per run). The machine is shared: the load
average before and after is printed with the figures.

Goal (issue 15): 1 000 waypoint missions of 300 s on the c-f32 build in <= 60 s on a 2-core machine.

    python benchmarks/bench_campaign.py --runs 1000 --batch 500 --procs 2

Prints one JSON object.
"""
import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from firmware_py import vehicle
from firmware_py.targets.registry import get_target, target_names
from hil_bridge.campaign.batch_runner import PlantSettings, run_batch, scalar_plant
from hil_bridge.runner import run_lockstep
from hil_bridge.scenarios.config import MISSION_COMMANDS, ticks_for
from hil_bridge.scenarios.missions import mission_metrics, mission_setup
from sim_plant.auv import SDV_COEFFICIENTS, nps_auv

TS_S = 0.1
GOAL_RUNS, GOAL_S = 1000, 60.0


def dispersed(run_id: int, seed: int) -> PlantSettings:
    """Run ``run_id``'s plant from its own stream (SeedSequence(seed) spawned per run)."""
    ss = np.random.SeedSequence(seed, spawn_key=(run_id,))
    rng = np.random.default_rng(ss)
    base = nps_auv()
    f = lambda: 1.0 + rng.uniform(-0.2, 0.2)        # noqa: E731
    params = dataclasses.replace(base, coef={k: v * f() for k, v in SDV_COEFFICIENTS.items()},
                                 m_slug=base.m_slug * f(), zG_ft=base.zG_ft * f(), xB_ft=0.005 * rng.uniform(-1, 1),
                                 Iy=base.Iy * f(), Iz=base.Iz * f(), Cdy=base.Cdy * f(), Cdz=base.Cdz * f())
    speed, towards = rng.uniform(0.0, 0.5), rng.uniform(-np.pi, np.pi)
    return PlantSettings(params=params, current_ned_fps=(speed * np.cos(towards), speed * np.sin(towards), 0.0),
                         noise_std={"x_ft": 0.2, "y_ft": 0.2, "z_ft": 0.05, "psi_rad": 0.003, "zdot_fps": 0.01},
                         seed=ss.spawn(1)[0])


_IMAGE = {}


def _image(target):
    if target not in _IMAGE:
        _IMAGE[target] = mission_setup("waypoints", TS_S, target)[1]
    return _IMAGE[target]


def fly_batch(run_ids, seed, target, ticks):
    """One batch where it runs: set-up, the batched runner, each run's metrics. Returns (metrics, timing)."""
    w0, c0 = time.perf_counter(), time.process_time()
    image = _image(target)
    sets = [dispersed(i, seed) for i in run_ids]
    fws = [vehicle.init(image) for _ in run_ids]
    w1, c1 = time.perf_counter(), time.process_time()
    recs = run_batch(sets, fws, ticks, commands=MISSION_COMMANDS)
    w2, c2 = time.perf_counter(), time.process_time()
    out = []
    for rec in recs:
        m = mission_metrics(rec, rec.info["params"]["PF_R0"])
        out.append({"range_mean_ft": m["range_ft"]["mean"], "actuators_head": rec.actuators[:50].tolist()})
    w3, c3 = time.perf_counter(), time.process_time()
    return out, {"setup_s": w1 - w0, "run_s": w2 - w1, "metrics_s": w3 - w2,
                 "setup_cpu_s": c1 - c0, "run_cpu_s": c2 - c1, "metrics_cpu_s": c3 - c2}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=GOAL_RUNS)
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--procs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--single", type=int, default=4, help="runs flown one at a time (the comparison path)")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--target", default="c-f32", help=", ".join(target_names()))
    ap.add_argument("--seed", type=int, default=15)
    a = ap.parse_args(argv)
    target = get_target(a.target).name
    ticks = ticks_for(a.duration, TS_S)
    load0 = os.getloadavg()

    # one at a time: run_lockstep per mission, its plant from scalar_plant (the single-mission path)
    image = _image(target)
    w0, c0 = time.perf_counter(), time.process_time()
    single = []
    for i in range(min(a.single, a.runs)):
        plant, sensors = scalar_plant(dispersed(i, a.seed))
        res = run_lockstep(plant, sensors, vehicle.init(image), ticks=ticks, commands=list(MISSION_COMMANDS))
        single.append(res.actuators[:50])
    single_s, single_cpu_s = time.perf_counter() - w0, time.process_time() - c0

    # batched, on --procs processes
    ids = list(range(a.runs))
    batches = [ids[j:j + a.batch] for j in range(0, a.runs, a.batch)]
    w0 = time.perf_counter()
    if a.procs > 1:
        with ProcessPoolExecutor(a.procs) as ex:
            done = list(ex.map(fly_batch, batches, [a.seed] * len(batches), [target] * len(batches),
                               [ticks] * len(batches)))
    else:
        done = [fly_batch(b, a.seed, target, ticks) for b in batches]
    batch_s = time.perf_counter() - w0
    rows = [r for rs, _ in done for r in rs]
    same = all(np.array_equal(np.array(rows[i]["actuators_head"]), single[i]) for i in range(len(single)))
    timing = [t for _, t in done]
    n1 = len(single)
    out = {
        "target": target, "runs": a.runs, "batch": a.batch, "procs": a.procs, "ticks": ticks, "ts_s": TS_S,
        "one_at_a_time": {"missions": n1, "wall_s": round(single_s, 3),
                          "missions_per_s": round(n1 / single_s, 3) if n1 else None,
                          "us_per_vehicle_tick": round(single_s / max(n1, 1) / ticks * 1e6, 2),
                          "cpu_us_per_vehicle_tick": round(single_cpu_s / max(n1, 1) / ticks * 1e6, 2)},
        "batched": {"missions": a.runs, "wall_s": round(batch_s, 3), "missions_per_s": round(a.runs / batch_s, 2),
                    "core_us_per_vehicle_tick": round(sum(t["run_s"] for t in timing) / a.runs / ticks * 1e6, 2),
                    "setup_s": round(sum(t["setup_s"] for t in timing), 3),
                    "run_s": round(sum(t["run_s"] for t in timing), 3),
                    "metrics_s": round(sum(t["metrics_s"] for t in timing), 3),
                    "cpu_s": {k: round(sum(t[k + "_cpu_s"] for t in timing), 2) for k in ("setup", "run", "metrics")},
                    "cpu_us_per_vehicle_tick": round(sum(t["run_cpu_s"] for t in timing) / a.runs / ticks * 1e6, 2)},
        "speedup_per_mission": round((single_s / max(n1, 1)) / (batch_s / a.runs), 2) if n1 else None,
        "first_runs_identical": same,
        "goal": {"runs": GOAL_RUNS, "max_s": GOAL_S,
                 "projected_s": round(batch_s / a.runs * GOAL_RUNS * (300.0 / a.duration), 1),
                 "met": batch_s / a.runs * GOAL_RUNS * (300.0 / a.duration) <= GOAL_S},
        # what 1000 runs of 300 s take on --procs idle cores: the CPU seconds measured here / cores
        "idle_projection_cores": min(a.procs, os.cpu_count() or 1),
        "idle_machine_projection_s": {
            "run_only": round(sum(t["run_cpu_s"] + t["setup_cpu_s"] for t in timing) / min(a.procs, os.cpu_count() or 1)
                              * GOAL_RUNS / a.runs * (300.0 / a.duration), 1),
            "with_metrics": round(sum(t["run_cpu_s"] + t["setup_cpu_s"] + t["metrics_cpu_s"] for t in timing)
                                  / min(a.procs, os.cpu_count() or 1) * GOAL_RUNS / a.runs * (300.0 / a.duration), 1)},
        "loadavg_before": [round(v, 2) for v in load0], "loadavg_after": [round(v, 2) for v in os.getloadavg()],
        "cpus": os.cpu_count(),
    }
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
