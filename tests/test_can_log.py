"""Candump logging: per-tick flush, lossless read-back, crash-complete files, cantools CLI decode."""
import re
import subprocess
import sys

import can
import numpy as np
import pytest

from hil_bridge.can.codec import DBC_PATH, GROUP_FIELDS, Reason, Transmitter, monitor_receiver
from hil_bridge.can.log import CandumpLog, LoggingBus


def _run_ticks(bus, n_ticks, log_check=None):
    txs = {g: Transmitter(g) for g in GROUP_FIELDS}
    sent = 0
    for k in range(n_ticks):
        for g, tx in txs.items():
            if g in ("status", "theta") and k % 5:
                continue  # 100 ms frames every 5th 20 ms tick
            vec = np.linspace(-0.3, 0.3, len(tx.fields)) + 0.001 * k
            for m in tx.encode(vec, k):
                bus.send(m)
                sent += 1
        bus.end_tick()
        if log_check is not None:
            log_check(sent)
    return sent


def test_logging_bus_flushes_per_tick_and_reads_back(tmp_path):
    path = tmp_path / "run.log"
    with can.Bus(interface="virtual", channel="log-test") as peer, \
            can.Bus(interface="virtual", channel="log-test") as raw:
        log = CandumpLog(path)
        bus = LoggingBus(raw, log)

        def check(sent):  # the file holds every frame so far before the log is closed
            with open(path) as f:
                assert sum(1 for _ in f) == sent

        sent = _run_ticks(bus, 20, check)
        got = []
        while (m := peer.recv(0.0)) is not None:
            got.append(m)
        log.close()
    assert len(got) == sent == 20 * 12 + 4 * 5
    back = list(can.LogReader(path))
    assert len(back) == sent
    rx = monitor_receiver()
    for a, b in zip(got, back):
        assert (a.arbitration_id, bytes(a.data), a.is_fd) == (b.arbitration_id, bytes(b.data), b.is_fd)
        assert not b.is_rx
        assert rx.feed(b) == Reason.ACCEPTED
    assert rx.accepted == sent


@pytest.mark.process
def test_log_complete_after_crash(tmp_path):
    path = tmp_path / "crash.log"
    code = f"""
import os, sys
sys.path.insert(0, {str(DBC_PATH.parents[2])!r})
import can, numpy as np
from hil_bridge.can.codec import Transmitter
from hil_bridge.can.log import CandumpLog, LoggingBus
bus = LoggingBus(can.Bus(interface="virtual", channel="crash"), CandumpLog({str(path)!r}))
tx = Transmitter("sensor")
for k in range(7):
    for m in tx.encode(np.zeros(14), k):
        bus.send(m)
    bus.end_tick()
for m in tx.encode(np.zeros(14), 7):
    bus.send(m)  # not flushed: may or may not reach the file
os._exit(1)  # crash: no close, no atexit
"""
    r = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert r.returncode == 1
    lines = path.read_text().splitlines()
    assert len(lines) >= 7 * 8
    assert all(re.fullmatch(r"\(\d+\.\d{6}\) can0 [0-9A-F]{3}#[0-9A-F]{16} T", ln)
               for ln in lines[:56])


@pytest.mark.process
def test_cantools_cli_decodes_every_frame(tmp_path):
    path = tmp_path / "cli.log"
    with can.Bus(interface="virtual", channel="cli-test") as raw, CandumpLog(path) as log:
        sent = _run_ticks(LoggingBus(raw, log), 10)
    r = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DBC_PATH)],
                       stdin=open(path), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Unknown" not in r.stdout and "ERROR" not in r.stdout.upper()
    names = re.findall(r"^\(\d+\.\d+\) \S+ [0-9A-F]+##?[0-9A-F]* T :: *\n?([A-Z_]+)\(",
                       r.stdout, flags=re.M)
    assert len(names) == sent
    assert {"HIL_SYNC", "SENS_UV", "SENS_X", "ACT_SHAFT", "FW_STATUS", "FW_COUNTERS",
            "THETA_COURSE", "THETA_SURGE"} <= set(names)
    assert "fw_mode: BOOT" in r.stdout
