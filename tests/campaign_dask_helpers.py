"""A small real campaign function for the Dask executor's tests: each run a short in-process waypoint mission
with path-follower gains drawn from the run's own random stream (``SeedSequence(seed)`` child ``run_id``), so
its row depends only on (spec, run_id). Module level, so that Dask workers import it by name."""
import os
import time

import numpy as np


def _log(spec, what, batch):
    """A line ``what pid first last`` in the spec's log file (None: no log): the test learns from it which
    worker process started which batch."""
    path = spec.get("log")
    if path:
        with open(path, "a") as f:
            f.write(f"{what} {os.getpid()} {batch[0]} {batch[-1]} {time.monotonic():.3f}\n")


def mission_batch(spec, batch):
    """Rows of the runs of ``batch``: draws and metrics of a ``spec["duration_s"]`` s waypoint mission.

    ``spec["models"]``, the initial channel models (a dict), spares each worker process the identification
    of its own (seconds per process); default ``"identified"``.
    """
    from hil_bridge.scenarios.missions import run_mission

    _log(spec, "start", batch)
    rows = []
    for rid in batch:
        rng = np.random.default_rng(np.random.SeedSequence(spec["seed"], spawn_key=(rid,)))
        ky = float(rng.uniform(0.3, 0.9))
        kpsi = float(rng.uniform(0.4, 0.9))
        s, _ = run_mission("waypoints", ky=ky, kpsi=kpsi, duration=spec["duration_s"],
                           models=spec.get("models", "identified"))
        rows.append({"run_id": rid, "ky": ky, "kpsi": kpsi, "range_mean_ft": s["range_ft"]["mean"],
                     "theta_course_h1": s["theta_final"]["course"][0],
                     "range_max_ft": s["range_ft"]["max"], "depth_err_mean_ft": s["depth_err_ft"]["mean"],
                     "cross_track_mean_ft": s["cross_track_ft"]["mean"]})
    _log(spec, "end", batch)
    return rows


def failing_batch(spec, batch):
    """A campaign function that raises on one run (the executor's error path)."""
    if spec["bad"] in batch:
        raise ArithmeticError(f"run {spec['bad']} diverged")
    return [{"run_id": r} for r in batch]


def foreign_batch(spec, batch):
    """A campaign function that returns a row of a run not in its batch."""
    return [{"run_id": r + 1000} for r in batch]


def twice_batch(spec, batch):
    """A campaign function that returns each row twice (the second copy must be dropped)."""
    return [{"run_id": r, "copy": c} for r in batch for c in (0, 1)]


def nonce_batch(spec, batch):
    """Rows with a fresh random nonce each time the batch runs: two campaigns that shared a task would
    share the nonces."""
    import uuid

    time.sleep(spec.get("sleep_s", 0.0))
    return [{"run_id": r, "nonce": uuid.uuid4().hex} for r in batch]


def crashing_batch(spec, batch):
    """A campaign function whose batch kills the process that runs it (as a crash in a C build would)."""
    if spec["bad"] in batch:
        os._exit(70)
    return [{"run_id": r} for r in batch]
