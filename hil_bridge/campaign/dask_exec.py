"""The Dask executor of a campaign: batches of run ids as tasks, on a local cluster or an existing one.

A campaign is a function ``fn(spec, batch) -> list of row dicts`` (each row with its ``run_id``) whose rows
depend only on the spec and the run id. :func:`execute_dask` cuts the run ids into batches, sends the spec
once, submits one task per batch and gathers the rows as the batches complete, with a progress line on
stderr. A worker that dies costs no run and duplicates none: the scheduler reruns the batches it held
(``distributed.scheduler.allowed-failures`` times, 3 by default), a batch whose function raises is retried
``retries`` times, and rows are keyed by run id (a second row of a run is dropped, a missing run is an
error), so the result is the same list whatever the number of workers or machines.

Default cluster: a ``dask.distributed.LocalCluster`` on 127.0.0.1 (scheduler, nannies and workers; no
dashboard), one single-threaded worker process per core. ``scheduler="tcp://HOST:PORT"`` connects to an
existing cluster instead; its workers must be able to import ``fn`` (the project installed in their
environment), and its scheduler had better run at ``distributed.scheduler.worker-saturation: 1.0``
(``DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0``), as the local cluster does, so that a worker's
death is charged to its running batch only.

The local cluster's workers run with larger glibc malloc trim/mmap thresholds than Dask's default
(:data:`WORKER_MALLOC_THRESHOLD`); for an external cluster start its workers with
``MALLOC_TRIM_THRESHOLD_=268435456 MALLOC_MMAP_THRESHOLD_=268435456`` for the same speed.

Dask is imported when a campaign runs, so the rest of the CLI works without it.
"""
from __future__ import annotations

import logging
import math
import os
import re
import sys
import time
import uuid

__all__ = ["CampaignError", "CampaignRunError", "execute_dask", "make_batches", "check_scheduler_address",
           "check_scheduler", "default_workers"]


#: glibc malloc trim and mmap thresholds (bytes) of the local cluster's workers (see :func:`_connect`)
WORKER_MALLOC_THRESHOLD = 256 * 1024 * 1024


class CampaignError(ValueError):
    """Bad input to a campaign, found before any run starts: the message is one line naming the culprit
    (the CLI prints it and exits 2)."""


class CampaignRunError(RuntimeError):
    """A campaign that started could not complete: a batch failed after its retries, a run's row is missing
    or foreign, or the cluster lost all its workers."""


_ADDRESS = re.compile(r"^(?P<proto>tcp|tls)://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})$")


def check_scheduler_address(address: str) -> str:
    """The scheduler address in Dask's form ``tcp://HOST:PORT`` (``HOST:PORT`` gets ``tcp://``).

    Raises
    ------
    CampaignError
        The address is not ``[tcp|tls]://HOST:PORT`` with a port in 1..65535.
    """
    text = str(address).strip()
    if "://" not in text:
        text = "tcp://" + text
    m = _ADDRESS.match(text)
    if m is None or not 1 <= int(m.group("port")) <= 65535:
        raise CampaignError(f"--scheduler {address!r}: expected tcp://HOST:PORT with a port in 1..65535")
    return text


def make_batches(run_ids, batch_size: int) -> list:
    """The run ids cut into tuples of at most ``batch_size``, in the order given.

    Raises
    ------
    CampaignError
        ``batch_size`` below 1, a run id that is not a non-negative integer, or a run id given twice.
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise CampaignError(f"batch size {batch_size!r}: expected an integer >= 1")
    ids = []
    for r in run_ids:
        if isinstance(r, bool) or not hasattr(r, "__index__") or int(r) < 0:
            raise CampaignError(f"run id {r!r}: expected a non-negative integer")
        ids.append(int(r))
    if len(set(ids)) != len(ids):
        dup = sorted({r for r in ids if ids.count(r) > 1})[:5]
        raise CampaignError(f"run ids given twice: {dup}")
    return [tuple(ids[i:i + batch_size]) for i in range(0, len(ids), batch_size)]


def default_workers() -> int:
    """One worker per core this process may use (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                      # macOS, Windows
        return max(1, os.cpu_count() or 1)


def _spec_value(spec):
    """The spec as a task result: recomputed from the scheduler's copy if the worker holding it dies
    (scattered data would be lost with its worker)."""
    return spec


def _run_batch(fn, spec, batch):
    """One task: the rows of one batch of runs."""
    return list(fn(spec, list(batch)))


class _Progress:
    """``campaign: done/total runs, rate, ETA`` on stderr, at most every ``every_s`` seconds; silent from
    the first failed write on (a closed pipe must not stop the campaign)."""

    def __init__(self, total: int, enabled, every_s: float = 0.5):
        # A callable is the caller's own bar, ``progress(done, total)`` after each batch (the CLI's hook).
        self.call = enabled if callable(enabled) else None
        self.total, self.enabled, self.every_s = total, bool(enabled) and self.call is None, every_s
        self.t0 = time.monotonic()
        self.last = -math.inf
        self.done = -1

    def _write(self, text: str):
        if not self.enabled:
            return
        try:
            sys.stderr.write(text)
            sys.stderr.flush()
        except (OSError, ValueError):
            self.enabled = False

    def update(self, done: int, final: bool = False):
        if self.call is not None:
            if not final and done != self.done:
                self.done = done
                self.call(done, self.total)
            return
        now = time.monotonic()
        if final and done == self.done:         # the last line is already there: end it
            self._write("\n")
            return
        if not final and (now - self.last < self.every_s or done == self.done):
            return
        self.done, self.last = done, now
        el = now - self.t0
        rate = done / el if el > 0 else 0.0
        eta = f"{(self.total - done) / rate:.0f} s" if rate > 0 else "?"
        width = 30
        fill = int(width * done / self.total) if self.total else width
        self._write(f"\rcampaign: [{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} runs  "
                    f"{rate:.2f} runs/s  ETA {eta}  ({el:.0f} s)" + ("\n" if final else ""))


def _import_dask():
    try:
        import distributed
    except ImportError as exc:
        raise CampaignError(f"the campaign needs dask[distributed] ({exc}): "
                            "pip install 'hopfield-auv[campaign]'") from None
    return distributed


def check_scheduler(address: str, n_workers: int | None = None, timeout_s: float = 10.0) -> str:
    """Check that a Dask scheduler answers at ``address`` (and has ``n_workers`` workers, if given), for a
    command to call while it checks its input, before it starts anything; returns the normalized address.

    Raises
    ------
    CampaignError
        A malformed address, no scheduler there within ``timeout_s``, too few workers, no dask installed.
    """
    client, _ = _connect(_import_dask(), address, n_workers, timeout_s)
    client.close()
    return check_scheduler_address(address)


def _connect(distributed, scheduler, n_workers, connect_timeout_s):
    """(client, cluster or None): a Client on the given scheduler, or on a new local cluster."""
    if scheduler is not None:
        address = check_scheduler_address(scheduler)
        try:
            client = distributed.Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {address} "
                                f"within {connect_timeout_s:g} s ({type(exc).__name__})") from None
        if n_workers:
            try:
                client.wait_for_workers(n_workers, timeout=connect_timeout_s)
            except (OSError, TimeoutError):
                have = len(client.nthreads())
                client.close()
                raise CampaignError(f"the Dask scheduler at {address} has {have} worker(s), not the "
                                    f"{n_workers} asked, after {connect_timeout_s:g} s") from None
        return client, None
    n = n_workers or default_workers()
    import dask

    try:
        # Every server on loopback: the host is given to the scheduler, the nannies and the workers. No
        # dashboard, but the scheduler's HTTP server (health, metrics) starts anyway, on port 8787 unless
        # told: a free loopback port instead. The workers' HTTP servers take their host and port 0.
        # Worker saturation 1.0: a single-threaded worker holds one batch, not one running and one queued,
        # so a worker's death is charged to the batch that killed it only (the scheduler gives up on a task
        # after allowed-failures deaths during it: with 1.1 an innocent queued batch could be given up too).
        # The nannies start their workers with MALLOC_TRIM_THRESHOLD_=65536 (Dask's default, to hand memory
        # back early): the batched plant's per-tick arrays are then returned to the OS and faulted in again
        # every tick (measured: 11 M minor page faults, 36 s of system time in a 1 000-run campaign, 89 s
        # instead of 62 s); the glibc defaults' thresholds are raised instead.
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                              "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": WORKER_MALLOC_THRESHOLD,
                              "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_": WORKER_MALLOC_THRESHOLD}):
            cluster = distributed.LocalCluster(host="127.0.0.1", scheduler_port=0, processes=True,
                                               n_workers=n, threads_per_worker=1, dashboard_address=None,
                                               worker_dashboard_address=None, silence_logs=logging.ERROR,
                                               scheduler_kwargs={"dashboard": False,
                                                                 "dashboard_address": "127.0.0.1:0"})
    except OSError as exc:
        raise CampaignError(f"cannot start a local Dask cluster of {n} worker(s): {exc}") from None
    try:
        client = distributed.Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return client, cluster


def _batch_error(result, batch, retries) -> CampaignRunError:
    """The error of a batch that did not finish, from what ``as_completed`` gave for it: ``(type, exception,
    traceback)`` of an erred task, the ``CancelledError`` of a cancelled one; one line, the exception chained."""
    runs = f"batch of runs {batch[0]}..{batch[-1]}"
    if isinstance(result, BaseException):
        return CampaignRunError(f"{runs} was cancelled (the scheduler restarted or closed?): {result}")
    exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
    name = type(exc).__name__
    if name == "KilledWorker":          # the batch itself kills its workers (a crash in a C build, memory)
        err = CampaignRunError(f"{runs} killed every worker that ran it: {exc}")
    else:
        err = CampaignRunError(f"{runs} failed after {retries} retries: {name}: {exc}")
    if isinstance(exc, BaseException):
        err.__cause__ = exc
    return err


def execute_dask(fn, spec, run_ids, batch_size: int, scheduler: str | None = None,
                 n_workers: int | None = None, progress=True, *, retries: int = 2,
                 connect_timeout_s: float = 10.0, no_worker_timeout_s: float = 60.0,
                 on_rows=None) -> list:
    """Run a campaign's batches on Dask and return its rows sorted by run id.

    Parameters
    ----------
    fn : callable
        ``fn(spec, batch) -> list of dict``: the rows of the runs of ``batch`` (a list of run ids), each
        with its ``run_id``; importable on the workers (a module-level function) and deterministic in
        (spec, run_id).
    spec : object
        The campaign's picklable specification, sent to the cluster once.
    run_ids : iterable of int
        The runs to do (distinct, non-negative).
    batch_size : int
        Runs per task (>= 1).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler; None (default): a local cluster on 127.0.0.1.
    n_workers : int, optional
        Local cluster: its worker processes (default one per core). Existing scheduler: wait until it has
        at least this many workers (bounded by ``connect_timeout_s``); None: do not wait.
    progress : bool or callable
        True: a progress line on stderr (runs done / total, rate, ETA); a callable: ``progress(done, total)``
        after each completed batch instead (the CLI's own bar); False or None: silent.
    retries : int
        Reruns of a batch whose function raised (a worker's death is rerun by the scheduler anyway).
    connect_timeout_s : float
        Bound on reaching the scheduler (and on waiting for ``n_workers`` there).
    no_worker_timeout_s : float
        Give up when the cluster has had no worker for this long while batches are pending.
    on_rows : callable, optional
        ``on_rows(rows)`` with each completed batch's new rows, in completion order (incremental output).

    Returns
    -------
    list of dict
        One row per run id, sorted by run id.

    Raises
    ------
    CampaignError
        Before any run: bad batch size, run ids, workers or retries, a malformed or unreachable scheduler
        address, too few workers there, dask not installed. One line, naming the key or the address.
    CampaignRunError
        After the start: a batch failed after its retries (the batch's exception chained), a row of a run
        not in its batch, a missing run, or no worker left for ``no_worker_timeout_s``.
    """
    batches = make_batches(run_ids, batch_size)
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                  or n_workers < 1):
        raise CampaignError(f"workers {n_workers!r}: expected an integer >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise CampaignError(f"retries {retries!r}: expected an integer >= 0")
    if scheduler is not None:
        check_scheduler_address(scheduler)      # a malformed address fails before dask is imported
    distributed = _import_dask()
    wanted = {r for b in batches for r in b}
    rows_by_id: dict = {}
    bar = _Progress(len(wanted), progress)
    client, cluster = _connect(distributed, scheduler, n_workers, connect_timeout_s)
    futures = []
    try:
        # Keys unique to this call: the same spec in two campaigns (or twice in one session) never shares
        # a result; the batch's first run id in the key tells the batches apart in logs.
        token = uuid.uuid4().hex[:12]
        spec_f = client.submit(_spec_value, spec, key=f"campaign-spec-{token}", pure=False)
        for i, b in enumerate(batches):
            futures.append(client.submit(_run_batch, fn, spec_f, b, key=f"campaign-batch-{token}-{i}-r{b[0]}",
                                         retries=retries, pure=False))
        batch_of = {f.key: b for f, b in zip(futures, batches)}
        bar.update(0)
        ac = distributed.as_completed(futures, loop=client.loop, with_results=True, raise_errors=False)
        idle_since = time.monotonic()
        last_check = idle_since
        while not ac.is_empty():
            ready = ac.next_batch(block=False)
            if not ready:
                now = time.monotonic()
                if now - last_check >= 1.0:
                    last_check = now
                    if client.nthreads():
                        idle_since = now
                    elif now - idle_since >= no_worker_timeout_s:
                        raise CampaignRunError(f"no Dask worker for {no_worker_timeout_s:g} s with "
                                               f"{len(wanted) - len(rows_by_id)} runs left")
                time.sleep(0.05)
                continue
            idle_since = time.monotonic()       # rows came: the cluster had workers until now
            for fut, result in ready:
                batch = batch_of[fut.key]
                # The result tells success from failure: the future's status may have moved on since (a
                # finished batch whose worker died after the rows came is "lost" now, and is not rerun).
                if not isinstance(result, list):
                    raise _batch_error(result, batch, retries)
                new = []
                for row in result:
                    rid = row.get("run_id") if isinstance(row, dict) else None
                    if rid not in batch:
                        raise CampaignRunError(f"batch of runs {batch[0]}..{batch[-1]} returned a row of run "
                                               f"{rid!r}")
                    if rid in rows_by_id:       # a second row of a run (a batch that ran twice): dropped
                        continue
                    rows_by_id[rid] = row
                    new.append(row)
                fut.release()                   # the rows are here: free the worker's copy
                if on_rows is not None and new:
                    on_rows(new)
                bar.update(len(rows_by_id))
        bar.update(len(rows_by_id), final=True)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    missing = sorted(wanted - rows_by_id.keys())
    if missing:
        raise CampaignRunError(f"{len(missing)} run(s) without a row, first {missing[:5]}")
    return [rows_by_id[r] for r in sorted(rows_by_id)]
