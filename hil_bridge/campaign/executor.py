"""The executor hook of a campaign: ``execute(spec, run_ids, batch_size, progress) -> rows``.

:func:`execute_serial` runs the batches one after the other in this process. A distributed executor
(``hil_bridge/campaign/dask_exec.py``) has the same signature and calls the same task,
:func:`hil_bridge.campaign.case.run_batch`, per batch; rows are keyed by run id, so the order in which
batches complete does not matter.
"""
from __future__ import annotations

from hil_bridge.campaign.case import run_batch

__all__ = ["batches", "execute_serial"]


def batches(run_ids, batch_size: int) -> list:
    """``run_ids`` cut into lists of at most ``batch_size``."""
    ids = [int(i) for i in run_ids]
    return [ids[k:k + batch_size] for k in range(0, len(ids), batch_size)]


def execute_serial(spec, run_ids, batch_size: int = 8, progress=None) -> list:
    """Every run of ``run_ids`` in this process; ``progress(done, total)`` after each batch."""
    rows = []
    ids = list(run_ids)
    for b in batches(ids, batch_size):
        rows += run_batch(spec, b)
        if progress is not None:
            progress(len(rows), len(ids))
    return rows
