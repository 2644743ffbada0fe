"""The Dask executor of a campaign (issue 15 item 3): the same rows from one local worker, two local workers and
an external scheduler with two worker processes of which one is killed (SIGKILL) in the middle of a batch;
every server on loopback; bad batch sizes, run ids and scheduler addresses refused in one line before any run.

The campaign function (tests/campaign_dask_helpers.py) flies a short real waypoint mission per run with gains
drawn from the run's own stream, so its rows depend only on (spec, run id) and differ between runs.
"""
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

import pytest

pytest.importorskip("distributed")
import psutil  # noqa: E402  (a dependency of distributed)

from hil_bridge.campaign.dask_exec import (CampaignError, CampaignRunError, check_scheduler,  # noqa: E402
                                           check_scheduler_address, execute_dask, make_batches)

import campaign_dask_helpers as helpers  # noqa: E402
from hil_bridge.campaign.results import rows_equal  # noqa: E402

TESTS = pathlib.Path(__file__).resolve().parent
N_RUNS = 16
BATCH = 2
SPEC = {"seed": 20261217, "duration_s": 15.0}


@pytest.fixture(scope="module")
def spec():
    """A real campaign (the default dispersion, 15 s missions) for the real campaign task; the thesis channel
    models, so that no worker spends seconds identifying the plant's."""
    from hil_bridge.campaign.spec import default_spec

    return {"campaign": default_spec(runs=N_RUNS, seed=SPEC["seed"], duration_s=SPEC["duration_s"],
                                     models="thesis")}


# ---- no cluster --------------------------------------------------------------------------------------------

def test_batches_cover_the_run_ids_in_order():
    assert make_batches(range(7), 3) == [(0, 1, 2), (3, 4, 5), (6,)]
    assert make_batches([5, 2, 9], 10) == [(5, 2, 9)]
    assert make_batches([], 4) == []


@pytest.mark.parametrize("ids, size, key", [(range(3), 0, "batch size 0"), (range(3), 1.5, "batch size 1.5"),
                                            ([1, 2, 2], 1, "given twice"), ([0, -1], 1, "run id -1"),
                                            ([0, "3"], 1, "run id '3'"), ([True], 1, "run id True")])
def test_bad_batches_refused_in_one_line(ids, size, key):
    with pytest.raises(CampaignError, match=key) as e:
        make_batches(ids, size)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("address, expect", [("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
                                             ("127.0.0.1:8786", "tcp://127.0.0.1:8786"),
                                             ("tls://sched.example:9000", "tls://sched.example:9000"),
                                             ("tcp://[::1]:8786", "tcp://[::1]:8786")])
def test_scheduler_address_accepted(address, expect):
    assert check_scheduler_address(address) == expect


@pytest.mark.parametrize("address", ["tcp://127.0.0.1", "tcp://127.0.0.1:0", "tcp://127.0.0.1:70000",
                                     "udp://127.0.0.1:8786", "tcp://bad host:1", "inproc://x", ""])
def test_bad_scheduler_address_refused_before_any_run(address):
    calls = []
    with pytest.raises(CampaignError, match="--scheduler") as e:
        execute_dask(lambda spec, b: calls.append(b) or [], SPEC, range(4), 2, scheduler=address, progress=False)
    assert "\n" not in str(e.value) and calls == []


def _closed_port() -> int:
    """A loopback port nobody listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_one_line_naming_the_address():
    address = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.monotonic()
    with pytest.raises(CampaignError) as e:
        execute_dask(helpers.mission_batch, SPEC, range(4), 2, scheduler=address, progress=False,
                     connect_timeout_s=1.0)
    msg = str(e.value)
    assert address in msg and "\n" not in msg and "cannot reach" in msg
    assert time.monotonic() - t0 < 10.0          # bounded by the connect timeout, not dask's 30 s default


def test_check_scheduler_up_front(one_worker):
    """The command's early check: a live scheduler passes (and one worker is there), a closed port or too
    many workers asked fail in one line naming the address."""
    assert check_scheduler(one_worker, n_workers=1, timeout_s=5.0) == one_worker
    with pytest.raises(CampaignError, match="has 1 worker.*not the 3 asked") as e:
        check_scheduler(one_worker, n_workers=3, timeout_s=1.0)
    assert one_worker in str(e.value) and "\n" not in str(e.value)
    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(CampaignError, match=f"cannot reach the Dask scheduler at {address}"):
        check_scheduler(address, timeout_s=1.0)


@pytest.mark.parametrize("workers", [0, -2, 1.0, True])
def test_bad_worker_count_refused(workers):
    with pytest.raises(CampaignError, match="workers"):
        execute_dask(helpers.mission_batch, SPEC, range(4), 2, n_workers=workers, progress=False)


@pytest.mark.parametrize("retries", [-1, 0.5, None])
def test_bad_retries_refused(retries):
    with pytest.raises(CampaignError, match="retries"):
        execute_dask(helpers.mission_batch, SPEC, range(4), 2, retries=retries, progress=False)


# ---- one local worker (a cluster shared by the tests below) ------------------------------------------------

def _loopback_only(pids):
    """Every TCP socket in LISTEN state of these processes is on 127.0.0.1 (none on 0.0.0.0 or ::)."""
    listening = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="tcp"):
            if c.status == psutil.CONN_LISTEN:
                listening.append((pid, c.laddr.ip, c.laddr.port))
    assert listening and all(ip == "127.0.0.1" for _, ip, _ in listening), listening
    return listening


def _spawned_children():
    """Live children of this process that are dask worker processes (multiprocessing spawn)."""
    out = []
    for p in psutil.Process().children(recursive=True):
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE and "spawn_main" in " ".join(p.cmdline()):
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def _no_spawned_children_left(before=(), timeout_s=10.0):
    """No worker process started since ``before`` (pids) is left, within ``timeout_s``."""
    def new():
        return {p.pid for p in _spawned_children()} - set(before)
    deadline = time.monotonic() + timeout_s
    while new() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert new() == set()


@pytest.fixture(scope="module")
def one_worker():
    """Address of a local cluster with one single-threaded worker process, on loopback."""
    import logging

    import distributed

    with distributed.LocalCluster(host="127.0.0.1", scheduler_port=0, n_workers=1, threads_per_worker=1,
                                  processes=True, dashboard_address=None, silence_logs=logging.ERROR,
                                  scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"}) as c:
        yield c.scheduler_address
    _no_spawned_children_left()


@pytest.fixture(scope="module")
def reference_rows(one_worker, spec):
    """The campaign's rows from the one-worker cluster."""
    rows = execute_dask(helpers.mission_batch, spec, range(N_RUNS), BATCH, scheduler=one_worker, progress=False)
    assert [r["run_id"] for r in rows] == list(range(N_RUNS))
    # The runs differ (a row that does not depend on its run id would make the comparisons below empty).
    assert len({r["range_mean_ft"] for r in rows}) == N_RUNS
    return rows


@pytest.mark.slow
def test_rows_are_those_of_the_function_called_directly(reference_rows, spec):
    ids = [0, N_RUNS - 1]
    direct = helpers.mission_batch(spec, ids)
    assert rows_equal(direct, [reference_rows[i] for i in ids])
    # and the rows of the single cases, one at a time (the campaign's reference path)
    from hil_bridge.campaign.case import run_serial
    assert rows_equal(direct, run_serial(spec["campaign"], ids))


def test_failing_batch_is_an_error_naming_its_runs(one_worker):
    with pytest.raises(CampaignRunError, match=r"runs 4\.\.5 failed after 1 retries: ArithmeticError") as e:
        execute_dask(helpers.failing_batch, {"bad": 5}, range(8), 2, scheduler=one_worker, progress=False,
                     retries=1)
    assert isinstance(e.value.__cause__, ArithmeticError)


@pytest.mark.slow
def test_batch_that_kills_its_workers_is_an_error_naming_its_runs():
    """Each death of the worker (the local cluster's nanny starts a new one) reruns the batch, up to the
    scheduler's allowed failures (here 1): then an error naming that batch (not one queued beside it on the
    dying worker), not a hang."""
    import dask

    before = {p.pid for p in _spawned_children()}
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with pytest.raises(CampaignRunError, match=r"runs 10\.\.11 killed every worker that ran it"):
            execute_dask(helpers.crashing_batch, {"bad": 11}, range(16), 2, n_workers=1, progress=False)
    _no_spawned_children_left(before)


def test_foreign_row_is_an_error(one_worker):
    with pytest.raises(CampaignRunError, match="returned a row of run 100"):
        execute_dask(helpers.foreign_batch, {}, range(2), 2, scheduler=one_worker, progress=False)


def test_second_row_of_a_run_is_dropped_and_a_callable_progress_sees_each_batch(one_worker):
    seen = []
    rows = execute_dask(helpers.twice_batch, {}, [3, 1, 2, 0], 3, scheduler=one_worker,
                        progress=lambda done, total: seen.append((done, total)))
    assert rows == [{"run_id": r, "copy": 0} for r in range(4)]
    assert seen[0] == (0, 4) and seen[-1] == (4, 4) and sorted(seen) == seen and len(seen) == 3


def test_concurrent_campaigns_with_the_same_spec_share_no_task(one_worker):
    """Task keys are unique per call: two campaigns of the same function, spec and run ids on one scheduler
    at the same time (both in flight when each has its first batch, by a barrier) get rows of their own."""
    import threading

    barrier = threading.Barrier(2, timeout=20.0)
    out = {}

    def campaign(name):
        def first(rows, seen=[]):
            if not seen:
                seen.append(1)
                barrier.wait()
        out[name] = execute_dask(helpers.nonce_batch, {"sleep_s": 0.05}, range(4), 2, scheduler=one_worker,
                                 progress=False, on_rows=first)
    threads = [threading.Thread(target=campaign, args=(n,)) for n in "ab"]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30.0)
    assert [r["run_id"] for r in out["a"]] == [r["run_id"] for r in out["b"]] == list(range(4))
    assert not {r["nonce"] for r in out["a"]} & {r["nonce"] for r in out["b"]}


def test_cluster_without_workers_gives_up_in_bounded_time():
    import logging

    import distributed

    with distributed.LocalCluster(host="127.0.0.1", scheduler_port=0, n_workers=0, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR,
                                  scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"}) as c:
        t0 = time.monotonic()
        with pytest.raises(CampaignRunError, match=r"no Dask worker for 1.5 s with 4 runs left"):
            execute_dask(helpers.twice_batch, {}, range(4), 2, scheduler=c.scheduler_address, progress=False,
                         no_worker_timeout_s=1.5)
        assert time.monotonic() - t0 < 10.0


# ---- two local workers (the executor's own LocalCluster) ---------------------------------------------------

@pytest.mark.slow
def test_two_local_workers_same_rows_and_loopback_only(reference_rows, spec, capsys):
    seen = {}
    before = {p.pid for p in _spawned_children()}          # the one-worker cluster's process

    def look(rows):
        if not seen:                    # the cluster is up and working: its servers listen now
            kids = [p for p in _spawned_children() if p.pid not in before]
            seen["n"] = len(kids)
            seen["listen"] = _loopback_only([os.getpid()] + [p.pid for p in kids])
    rows = execute_dask(helpers.mission_batch, spec, range(N_RUNS), BATCH, n_workers=2, on_rows=look)
    assert rows_equal(rows, reference_rows)
    assert seen["n"] == 2
    err = capsys.readouterr().err
    assert f"{N_RUNS}/{N_RUNS} runs" in err and "runs/s" in err and "ETA" in err
    _no_spawned_children_left(before)


# ---- external scheduler, two worker processes, one killed mid-batch ----------------------------------------

def _log_lines(path):
    try:
        return [ln.split() for ln in pathlib.Path(path).read_text().splitlines() if ln.strip()]
    except FileNotFoundError:
        return []


def _open_batches(path, pid):
    """First run ids of the batches started by process ``pid`` and not ended there."""
    started, ended = set(), set()
    for what, p, first, _last, _t in _log_lines(path):
        if int(p) == pid:
            (started if what == "start" else ended).add(int(first))
    return started - ended


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + 10.0
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5.0)


@pytest.mark.slow
@pytest.mark.process
def test_external_cluster_worker_killed_mid_batch_costs_no_run(reference_rows, spec, tmp_path):
    sched_file = tmp_path / "scheduler.json"
    log = tmp_path / "batches.log"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS)] + [p for p in
                                                        os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    # The CLI's HTTP servers (health, metrics) start even with --no-dashboard, and their default address
    # (":8787", ":0") means every interface: pinned to loopback.
    loop = ["--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    # As the executor's own cluster and its docstring's advice: a worker holds one batch at a time.
    sched_env = dict(env, DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    procs = []
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(sched_file), "--idle-timeout", "120", *loop],
            env=sched_env, stdout=subprocess.DEVNULL, stderr=open(tmp_path / "scheduler.err", "w")))
        deadline = time.monotonic() + 30.0
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert procs[0].poll() is None, (tmp_path / "scheduler.err").read_text()
            assert time.monotonic() < deadline, "scheduler did not start in 30 s"
            time.sleep(0.1)
        time.sleep(0.1)                 # the file is written in one go; a short grace for the last bytes
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        # --no-nanny: the worker is the process started here, so a SIGKILL kills it for good (a nanny would
        # start a new one); --lifetime and --death-timeout bound it if this test dies first.
        for i in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1",
                 "--nworkers", "1", "--nthreads", "1", "--no-nanny", "--name", f"w{i}", "--lifetime", "120",
                 "--death-timeout", "30", "--local-directory", str(tmp_path / f"w{i}"), *loop],
                env=env, stdout=subprocess.DEVNULL, stderr=open(tmp_path / f"w{i}.err", "w")))
        victim, survivor = procs[2], procs[1]
        killed = {}

        def kill_one_mid_batch(rows):
            if killed:
                return
            killed["listen"] = _loopback_only([p.pid for p in procs])
            # Some batches are done; wait (bounded) until the victim is inside one, then kill it at once.
            deadline = time.monotonic() + 10.0
            while not _open_batches(log, victim.pid) and time.monotonic() < deadline:
                time.sleep(0.02)
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=5.0)
            # what it had started and not ended when it died (read after the kill: a batch that ended between
            # the look and the kill is not counted as lost)
            killed["open"] = _open_batches(log, victim.pid)

        rows = execute_dask(helpers.mission_batch, dict(spec, log=str(log)), range(N_RUNS), BATCH,
                            scheduler=address, n_workers=2, progress=False, connect_timeout_s=30.0,
                            on_rows=kill_one_mid_batch)
        assert victim.wait(timeout=5.0) == -signal.SIGKILL      # killed for real, not restarted
        assert killed["open"], "the killed worker was not inside a batch"
        assert rows_equal(rows, reference_rows)                           # all runs, each once, as from one worker
        # The batch the victim was running was rerun to completion by the other worker.
        for first in killed["open"]:
            assert ["end", str(survivor.pid), str(first)] in [ln[:3] for ln in _log_lines(log)]
        assert survivor.poll() is None and procs[0].poll() is None
    finally:
        _stop(procs)
    leftover = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert leftover == [], leftover
