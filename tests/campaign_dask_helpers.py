"""Campaign functions for the Dask executor's tests: the real campaign task with a batch log (which worker
started and ended which batch), and small ones that fail, crash or misbehave. Module level, so that Dask workers
import them by name."""
import os
import time



def _log(spec, what, batch):
    """A line ``what pid first last`` in the spec's log file (None: no log): the test learns from it which
    worker process started which batch."""
    path = spec.get("log")
    if path:
        with open(path, "a") as f:
            f.write(f"{what} {os.getpid()} {batch[0]} {batch[-1]} {time.monotonic():.3f}\n")


def mission_batch(spec, batch):
    """Rows of the runs of ``batch``: the real campaign task (:func:`hil_bridge.campaign.case.run_batch`) of
    ``spec["campaign"]``, between two lines of the batch log."""
    from hil_bridge.campaign.case import run_batch

    _log(spec, "start", batch)
    rows = run_batch(spec["campaign"], list(batch))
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
