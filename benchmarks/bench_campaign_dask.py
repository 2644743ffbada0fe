"""Benchmark: the Dask executor of a campaign (hil_bridge.campaign.dask_exec) on a local cluster.

Three measurements in the same run, on this machine:

* ``startup``: a 2-run campaign of empty rows, i.e. starting the LocalCluster (one process per worker),
  the round trip of two tasks and closing it;
* ``overhead``: ``--noop-runs`` empty rows in batches of ``--batch``: the executor's cost per batch and per
  run with no work in them (startup subtracted);
* ``missions``: ``--missions`` waypoint missions of ``--duration`` s with run-dependent path-follower gains,
  one after the other in this process and then on the cluster; the rows are checked equal and the speed-up
  reported, with the cluster's warm rate (from the first batch of each worker on: those pay the process
  start, the imports and the first set-up). The initial channel models are identified once here and sent
  with the spec.

Prints one JSON object (the load average too: the machine may be shared).

Run: ``python benchmarks/bench_campaign_dask.py [--workers 2] [--missions 8] [--duration 300]``
"""
import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from hil_bridge.campaign.dask_exec import default_workers, execute_dask


def noop_batch(spec, batch):
    """Empty rows: the executor's own cost."""
    return [{"run_id": r} for r in batch]


def mission_batch(spec, batch):
    """A waypoint mission per run, gains from the run's own stream."""
    from hil_bridge.scenarios.missions import run_mission

    rows = []
    for rid in batch:
        rng = np.random.default_rng(np.random.SeedSequence(spec["seed"], spawn_key=(rid,)))
        ky, kpsi = float(rng.uniform(0.3, 0.9)), float(rng.uniform(0.4, 0.9))
        s, _ = run_mission("waypoints", ky=ky, kpsi=kpsi, duration=spec["duration_s"], models=spec["models"])
        rows.append({"run_id": rid, "ky": ky, "kpsi": kpsi, "range_mean_ft": s["range_ft"]["mean"],
                     "cross_track_mean_ft": s["cross_track_ft"]["mean"]})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=default_workers())
    ap.add_argument("--noop-runs", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--missions", type=int, default=8)
    ap.add_argument("--mission-batch", type=int, default=1)
    ap.add_argument("--duration", type=float, default=300.0)
    a = ap.parse_args(argv)
    out = {"python": platform.python_version(), "cpus": os.cpu_count(), "workers": a.workers,
           "load_avg_before": os.getloadavg()}

    t0 = time.perf_counter()
    execute_dask(noop_batch, {}, range(2), 1, n_workers=a.workers, progress=False)
    startup_s = time.perf_counter() - t0
    out["startup_s"] = round(startup_s, 2)

    t0 = time.perf_counter()
    rows = execute_dask(noop_batch, {}, range(a.noop_runs), a.batch, n_workers=a.workers, progress=False)
    el = time.perf_counter() - t0
    assert [r["run_id"] for r in rows] == list(range(a.noop_runs))
    n_batches = -(-a.noop_runs // a.batch)
    out["overhead"] = {"runs": a.noop_runs, "batch": a.batch, "wall_s": round(el, 2),
                       "per_batch_ms": round(1e3 * max(0.0, el - startup_s) / n_batches, 2),
                       "per_run_ms": round(1e3 * max(0.0, el - startup_s) / a.noop_runs, 3)}

    from hil_bridge.scenarios.sysid_study import initial_channel_models
    spec = {"seed": 15, "duration_s": a.duration, "models": initial_channel_models(2.0, bow="opposite")}
    mission_batch(spec, [0])                  # warm this process as the workers warm themselves
    t0 = time.perf_counter()
    serial = mission_batch(spec, list(range(a.missions)))
    serial_s = time.perf_counter() - t0
    sys.stderr.write(f"bench: {a.missions} missions one after the other in {serial_s:.1f} s\n")
    arrivals = []                             # (time, rows) of each batch: the warm rate after the first
    t0 = time.perf_counter()
    dask_rows = execute_dask(mission_batch, spec, range(a.missions), a.mission_batch, n_workers=a.workers,
                             on_rows=lambda rows: arrivals.append((time.perf_counter(), len(rows))))
    dask_s = time.perf_counter() - t0
    # After the first batch of each worker (process start, imports, first set-up) the cluster is warm.
    k = min(a.workers, len(arrivals) - 1)
    warm = sum(n for _, n in arrivals[k:]) / (arrivals[-1][0] - arrivals[k - 1][0]) if k >= 1 else None
    out["missions"] = {"n": a.missions, "duration_s": a.duration, "batch": a.mission_batch,
                       "serial_wall_s": round(serial_s, 2), "serial_missions_per_s": round(a.missions / serial_s, 3),
                       "dask_wall_s": round(dask_s, 2), "dask_missions_per_s": round(a.missions / dask_s, 3),
                       "dask_wall_minus_startup_s": round(dask_s - startup_s, 2),
                       "dask_warm_missions_per_s": round(warm, 3) if warm else None,
                       "speedup": round(serial_s / dask_s, 2),
                       "speedup_without_startup": round(serial_s / max(1e-9, dask_s - startup_s), 2),
                       "rows_equal": dask_rows == serial}
    out["load_avg_after"] = os.getloadavg()
    print(json.dumps(out, indent=1))
    return 0 if out["missions"]["rows_equal"] else 1


if __name__ == "__main__":
    sys.exit(main())
