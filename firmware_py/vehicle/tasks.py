"""Declared task table of the vehicle firmware: name, rate, time budget, overrun counters.

The firmware's work per base tick (period Ts) is split into tasks, as an MCU scheduler would run them:

==========  ============  ==========================================================================
task        rate          work
==========  ============  ==========================================================================
rx          every tick    verify and decode received frames (E2E checks), sensor freshness
control     every tick    :func:`firmware_py.vehicle.step` (watchdog, modes, path follower, 3 DAC)
tx          every tick    encode and send the actuator frames
telemetry   100 ms        status, counters and theta frames (the DBC cycle time)
==========  ============  ==========================================================================

Each task has a time budget as a fraction of its own period; the node measures the wall time around
each task and hands it to :func:`record` (the step code itself never reads a clock). A task whose
measured time exceeds its budget counts an overrun. ``record`` is allocation-free (preallocated
arrays, Python floats), so a node may call it every tick.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TaskSpec", "TASKS", "TaskTable", "init", "record", "due", "summary"]


@dataclass(frozen=True)
class TaskSpec:
    """One declared task.

    Attributes
    ----------
    name : str
    period_s : float or None
        Nominal period; None: every base tick.
    budget_frac : float
        Time budget as a fraction of the task's period.
    description : str
    """

    name: str
    period_s: float | None
    budget_frac: float
    description: str


#: the firmware's tasks (budgets sum to at most 0.8 of a base tick at the 100 ms telemetry rate)
TASKS = (
    TaskSpec("rx", None, 0.20, "verify and decode received frames, sensor freshness"),
    TaskSpec("control", None, 0.40, "vehicle step: watchdog, modes, path follower, three DAC channels"),
    TaskSpec("tx", None, 0.10, "encode and send the actuator frames"),
    TaskSpec("telemetry", 0.1, 0.05, "status, counters and theta frames"),
)


class TaskTable:
    """Counters of the declared tasks at one base tick ``ts_s`` (allocated once by :func:`init`).

    Attributes
    ----------
    names : tuple of str
    divider : numpy.ndarray
        int64, base ticks per task period.
    budget_s : numpy.ndarray
        Budget of each run (s).
    runs, overruns : numpy.ndarray
        int64 counters.
    last_s, max_s, total_s : numpy.ndarray
        Measured times (s).
    """

    def __init__(self, ts_s: float, specs=TASKS):
        ts = float(ts_s)
        if not ts > 0:
            raise ValueError(f"base tick must be positive, got {ts_s!r}")
        self.ts_s = ts
        self.specs = tuple(specs)
        self.names = tuple(s.name for s in self.specs)
        self.index = {n: i for i, n in enumerate(self.names)}
        n = len(self.specs)
        self.divider = np.array([1 if s.period_s is None else max(1, int(round(s.period_s / ts)))
                                 for s in self.specs], dtype=np.int64)
        self.budget_s = np.array([s.budget_frac * ts * d for s, d in zip(self.specs, self.divider)])
        self.runs = np.zeros(n, dtype=np.int64)
        self.overruns = np.zeros(n, dtype=np.int64)
        self.last_s = np.zeros(n)
        self.max_s = np.zeros(n)
        self.total_s = np.zeros(n)


def init(ts_s: float, specs=TASKS) -> TaskTable:
    """Allocate the task table for base tick ``ts_s`` (seconds)."""
    return TaskTable(ts_s, specs)


def due(table: TaskTable, task: int, tick: int) -> bool:
    """True if ``task`` (index) runs at base tick ``tick``."""
    return tick % int(table.divider[task]) == 0


def record(table: TaskTable, task: int, elapsed_s: float) -> bool:
    """Count one run of ``task`` (index) that took ``elapsed_s`` (measured by the node).

    Returns
    -------
    bool
        True if the run overran its budget.
    """
    e = float(elapsed_s)
    table.runs[task] += 1
    table.last_s[task] = e
    table.total_s[task] += e
    if e > table.max_s[task]:
        table.max_s[task] = e
    if e > table.budget_s[task]:
        table.overruns[task] += 1
        return True
    return False


def summary(table: TaskTable) -> dict:
    """``{task: {rate_hz, budget_ms, runs, overruns, max_ms, mean_ms}}`` (not for the hot path)."""
    out = {}
    for i, s in enumerate(table.specs):
        runs = int(table.runs[i])
        out[s.name] = {
            "rate_hz": 1.0 / (table.ts_s * int(table.divider[i])),
            "budget_ms": 1e3 * float(table.budget_s[i]),
            "runs": runs, "overruns": int(table.overruns[i]),
            "max_ms": 1e3 * float(table.max_s[i]),
            "mean_ms": 1e3 * float(table.total_s[i]) / runs if runs else 0.0,
        }
    return out
