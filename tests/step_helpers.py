"""Helpers shared by the step-code tests: driving a channel module, measuring what the step code allocates."""
import tracemalloc

import numpy as np


def drive(mod, st, ys, vs):
    """Step a channel module over the inputs; (controls, theta per tick)."""
    th = np.zeros((len(ys), len(st.theta)))
    us = np.zeros(len(ys))
    for k, (y, v) in enumerate(zip(ys, vs)):
        us[k] = mod.step(st, float(y), float(v), True)
        th[k] = st.theta
    return us, th


def step_code_growth(run) -> int:
    """Net bytes the firmware's step code allocated while ``run()`` ran (positive growth only).

    Only allocations with a frame of ``firmware_py/`` in their traceback count (4 frames: an allocation inside
    numpy is attributed to the step code that called it): other threads left by earlier tests (hub clients,
    endpoints) and tracemalloc itself are not the step's.
    """
    tracemalloc.start(4)
    try:
        s0 = tracemalloc.take_snapshot()
        run()
        s1 = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    mine = (tracemalloc.Filter(True, "*/firmware_py/*", all_frames=True),)
    s0, s1 = s0.filter_traces(mine), s1.filter_traces(mine)
    return sum(s.size_diff for s in s1.compare_to(s0, "filename") if s.size_diff > 0)
