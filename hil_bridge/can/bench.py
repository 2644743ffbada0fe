"""Measure the CAN transport and the codec: ``python -m hil_bridge.can.bench`` prints JSON.

Round trip: this process sends a frame, a second process (``--serve``) echoes it, this process waits for
it; median/p99 over ``--n-rtt`` frames. Throughput: ``--n-burst`` frames sent back to back to the second
process, which counts them; rate = frames counted / (first send .. count reply). Codec: encode and
decode time per frame of the sensor group, against ``cantools`` encode/decode.

The serving process opens its bus from the environment (:meth:`BusConfig.env`), answers a READY frame
once open, echoes every frame except SINK (counted only) and STOP (replies COUNT with the number of
frames seen, then exits); it exits by itself after ``--max-seconds``.
"""

import argparse
import json
import os
import statistics
import struct
import subprocess
import sys
import time

import can
import numpy as np

from .bus import BusConfig, bus_session

__all__ = ["READY_ID", "SINK_ID", "STOP_ID", "COUNT_ID", "serve", "start_echo_process",
           "measure_transport", "measure_codec", "main"]

READY_ID, SINK_ID, STOP_ID, COUNT_ID = 0x7FC, 0x7FD, 0x7FE, 0x7FF


def serve(config, max_seconds=60.0):
    """Echo node (runs in the second process); returns frames seen.

    Parameters
    ----------
    config : BusConfig
        Bus to open.
    max_seconds : float, optional
        Lifetime bound.

    Returns
    -------
    int
        Frames received (STOP excluded).
    """
    t_end = time.monotonic() + max_seconds
    seen = 0
    with config.open() as bus:
        bus.send(can.Message(arbitration_id=READY_ID, is_extended_id=False, data=b"\x01"))
        while time.monotonic() < t_end:
            msg = bus.recv(0.5)
            if msg is None:
                continue
            if msg.arbitration_id == STOP_ID:
                bus.send(can.Message(arbitration_id=COUNT_ID, is_extended_id=False,
                                     data=struct.pack("<I", seen)))
                time.sleep(0.05)
                break
            seen += 1
            if msg.arbitration_id == READY_ID:  # peer asks again
                bus.send(can.Message(arbitration_id=READY_ID, is_extended_id=False, data=b"\x01"))
            elif msg.arbitration_id != SINK_ID:
                msg.is_rx = False
                bus.send(msg)
    return seen


def start_echo_process(config, max_seconds=60.0):
    """Start :func:`serve` in a new Python process that opens its bus from the environment.

    Parameters
    ----------
    config : BusConfig
        Bus for the echo process (passed through :meth:`BusConfig.env`).
    max_seconds : float, optional
        Lifetime bound of the echo process.

    Returns
    -------
    subprocess.Popen
    """
    env = dict(os.environ)
    env.update(config.env())
    return subprocess.Popen([sys.executable, "-m", "hil_bridge.can.bench", "--serve",
                             "--max-seconds", str(max_seconds)], env=env,
                            stdin=subprocess.DEVNULL)


def wait_ready(bus, timeout_s=20.0):
    """Wait (bounded) for the echo process's READY frame.

    Parameters
    ----------
    bus : can.BusABC
        Bus shared with the echo process.
    timeout_s : float, optional
        Upper bound on the wait.

    Returns
    -------
    bool
        True if READY came.
    """
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        msg = bus.recv(0.2)
        if msg is not None and msg.arbitration_id == READY_ID:
            return True
    return False


def stop_process(proc, timeout_s=10.0):
    """Wait for ``proc`` to end, else terminate and then kill it by PID.

    Parameters
    ----------
    proc : subprocess.Popen
        Process started by this process.
    timeout_s : float, optional
        Wait before terminating.

    Returns
    -------
    int
        Exit code.
    """
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.terminate()
        try:
            return proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait(5.0)


def measure_transport(config, n_rtt=2000, n_burst=20000, timeout_s=1.0):
    """Round-trip latency and one-way throughput between this process and an echo process.

    Parameters
    ----------
    config : BusConfig
        Bus both processes open.
    n_rtt : int, optional
        Round trips timed.
    n_burst : int, optional
        Frames in the throughput burst.
    timeout_s : float, optional
        Per-frame receive timeout.

    Returns
    -------
    dict
        ``rtt_median_ms``, ``rtt_p99_ms``, ``rtt_max_ms``, ``lost_rtt``, ``burst_frames_per_s``,
        ``burst_sent``, ``burst_counted``.
    """
    res = {"interface": config.interface, "channel": str(config.channel)}
    with config.open() as bus:
        proc = start_echo_process(config, max_seconds=60.0 + n_burst / 2000)
        try:
            if not wait_ready(bus):
                raise RuntimeError("echo process did not come up")
            rtts = []
            lost = 0
            msg = can.Message(arbitration_id=0x123, is_extended_id=False, data=bytearray(8))
            for i in range(n_rtt):
                msg.data[:4] = struct.pack("<I", i)
                t0 = time.perf_counter()
                bus.send(msg)
                while True:
                    r = bus.recv(timeout_s)
                    if r is None:
                        lost += 1
                        break
                    if r.arbitration_id == 0x123 and bytes(r.data[:4]) == bytes(msg.data[:4]):
                        rtts.append(time.perf_counter() - t0)
                        break
            rtts.sort()
            res.update(rtt_median_ms=1e3 * statistics.median(rtts),
                       rtt_p99_ms=1e3 * rtts[int(0.99 * (len(rtts) - 1))],
                       rtt_max_ms=1e3 * rtts[-1], lost_rtt=lost, n_rtt=n_rtt)
            sink = can.Message(arbitration_id=SINK_ID, is_extended_id=False, data=bytearray(8))
            t0 = time.perf_counter()
            for i in range(n_burst):
                bus.send(sink)
            bus.send(can.Message(arbitration_id=STOP_ID, is_extended_id=False, data=b""))
            counted = None
            t_end = time.monotonic() + 30.0
            while time.monotonic() < t_end:
                r = bus.recv(1.0)
                if r is not None and r.arbitration_id == COUNT_ID:
                    counted = struct.unpack("<I", bytes(r.data))[0] - n_rtt
                    break
            dt = time.perf_counter() - t0
            res.update(burst_sent=n_burst, burst_counted=counted,
                       burst_frames_per_s=(counted or 0) / dt)
        finally:
            res["echo_exit_code"] = stop_process(proc)
    return res


def measure_codec(n=5000):
    """Per-frame encode/decode time of the sensor group: this codec vs cantools.

    Parameters
    ----------
    n : int, optional
        Ticks timed (8 frames each).

    Returns
    -------
    dict
        Microseconds per frame.
    """
    from .codec import Transmitter, firmware_receiver, load_database
    tx = Transmitter("sensor")
    rx = firmware_receiver()
    y = np.linspace(-1.0, 1.0, 14)
    nf = len(tx)
    t0 = time.perf_counter()
    for k in range(n):
        tx.encode(y, k)
    enc = (time.perf_counter() - t0) / (n * nf)
    frames = []
    for k in range(n):
        frames.extend(can.Message(arbitration_id=m.arbitration_id, is_extended_id=False,
                                  data=bytes(m.data)) for m in tx.encode(y, k))
    t0 = time.perf_counter()
    for m in frames:
        rx.feed(m)
    dec = (time.perf_counter() - t0) / len(frames)
    assert rx.accepted == len(frames)
    db = load_database()
    msgs = [db.get_message_by_frame_id(lay.frame_id) for lay in tx.layouts]
    dicts = [m.decode(bytes(f.data)) for m, f in zip(msgs, frames[:nf])]
    t0 = time.perf_counter()
    for _ in range(n // 5):
        for m, d in zip(msgs, dicts):
            m.encode(d)
    ct_enc = (time.perf_counter() - t0) / (n // 5 * nf)
    t0 = time.perf_counter()
    for f in frames[: n // 5 * nf]:
        db.decode_message(f.arbitration_id, f.data)
    ct_dec = (time.perf_counter() - t0) / (n // 5 * nf)
    return {"encode_us_per_frame": enc * 1e6, "decode_verify_us_per_frame": dec * 1e6,
            "cantools_encode_us_per_frame": ct_enc * 1e6,
            "cantools_decode_us_per_frame": ct_dec * 1e6}


def main(argv=None):
    """Command line: measurements as JSON, or ``--serve`` for the echo process.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    p = argparse.ArgumentParser(prog="python -m hil_bridge.can.bench")
    p.add_argument("--serve", action="store_true", help="run the echo process (bus from env)")
    p.add_argument("--max-seconds", type=float, default=60.0)
    p.add_argument("--interface", default="auto")
    p.add_argument("--channel", default=None)
    p.add_argument("--n-rtt", type=int, default=2000)
    p.add_argument("--n-burst", type=int, default=20000)
    a = p.parse_args(argv)
    if a.serve:
        serve(BusConfig.from_env(), a.max_seconds)
        return 0
    out = {"codec": measure_codec()}
    with bus_session(a.interface, a.channel) as cfg:
        out["transport"] = measure_transport(cfg, a.n_rtt, a.n_burst)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
