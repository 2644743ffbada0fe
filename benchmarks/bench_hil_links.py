"""Benchmark: lockstep throughput of the plant <-> firmware links, and the cost of the ground-station endpoint.

Waypoint mission, ``--duration`` s of mission time (default 300 s, 3001 ticks), lockstep, same machine:

* ``inproc`` / ``inproc_quantized_can`` / ``inproc_quantized_mavlink``: the in-process runner with the plain
  link and the two quantizing twins (ticks / wall s of the run);
* ``inproc_gcs``: the in-process run hosting the ground-station endpoint on a free UDP port with a reader
  (what ``hopfield-auv mission`` does by default), to compare with ``inproc``;
* ``can_2proc`` and ``mavlink_2proc``: :func:`hil_bridge.nodes.orchestrator.run_mission_nodes`, plant and
  firmware as two processes (CAN: python-can-remote hub on 127.0.0.1; MAVLink: UDP 127.0.0.1, free port),
  ticks/s on the plant's wall clock from the first to the last tick (process start-up excluded), plus the
  whole wall time; each checked bit-identical to its quantizing in-process twin.

``--repeat N`` runs each N times and reports every figure and the median (this machine is shared and
loaded: spread matters). Prints one JSON object. Run: ``python benchmarks/bench_hil_links.py [--repeat 3]``
"""
import argparse
import json
import os
import platform
import socket
import statistics
import sys
import tempfile
import threading
import time

import numpy as np


def _reader():
    """A UDP socket on a free port of 127.0.0.1 that drains what arrives (a minimal ground station)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.1)
    stop = threading.Event()
    got = [0]

    def run():
        while not stop.is_set():
            try:
                sock.recv(65536)
                got[0] += 1
            except socket.timeout:
                pass
            except OSError:
                break
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return sock.getsockname()[1], stop, th, sock, got


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="mission seconds (default 300)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each configuration (default 3)")
    args = ap.parse_args(argv)

    from hil_bridge.links import QuantizedInprocLink
    from hil_bridge.mavlink.hil_link import QuantizedMavlinkLink
    from hil_bridge.nodes.gcs_host import gcs_options
    from hil_bridge.nodes.orchestrator import load_run, run_mission_nodes
    from hil_bridge.scenarios.missions import run_mission

    d = args.duration
    runs = {k: [] for k in ("inproc", "inproc_gcs", "inproc_quantized_can", "inproc_quantized_mavlink",
                            "can_2proc", "mavlink_2proc")}
    extra = {"can_2proc": [], "mavlink_2proc": []}
    refs = {}
    port, stop, th, sock, got = _reader()
    out = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
           "loadavg_start": os.getloadavg(), "duration_s": d}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for rep in range(args.repeat):
                _, r = run_mission("waypoints", duration=d)
                runs["inproc"].append(r.ticks_per_s)
                s, r = run_mission("waypoints", duration=d, gcs=gcs_options(f"udpout:127.0.0.1:{port}"))
                runs["inproc_gcs"].append(r.ticks_per_s)
                out["gcs_messages_sent_per_run"] = s["gcs"]["stats"]["tx"]
                _, refs["can"] = run_mission("waypoints", duration=d, link_obj=QuantizedInprocLink())
                runs["inproc_quantized_can"].append(refs["can"].ticks_per_s)
                _, refs["mavlink"] = run_mission("waypoints", duration=d, link_obj=QuantizedMavlinkLink(0.1))
                runs["inproc_quantized_mavlink"].append(refs["mavlink"].ticks_per_s)
                for link in ("can", "mavlink"):
                    rd = os.path.join(tmp, f"{link}{rep}")
                    t0 = time.perf_counter()
                    s = run_mission_nodes("waypoints", link=link, duration=d, out_dir=rd, progress=False,
                                          plots=False)
                    wall = time.perf_counter() - t0
                    res, _, _ = load_run(rd)
                    ref = refs[link]
                    exact = bool(all(v["exit_status"] == 0 for v in s["link"]["nodes"].values())
                                 and res.ticks == ref.ticks
                                 and np.array_equal(res.actuators, ref.actuators)
                                 and np.array_equal(res.state, ref.state))
                    runs[f"{link}_2proc"].append(s["link"]["ticks_per_s"])
                    extra[f"{link}_2proc"].append({"wall_s_incl_startup": wall, "exact_vs_quantized_twin": exact,
                                                   "latency_ms": s["link"]["latency_ms"]})
                    sys.stderr.write(f"  {link} two-process run {rep + 1}/{args.repeat}: "
                                     f"{s['link']['ticks_per_s']:.0f} ticks/s, exact {exact}\n")
    finally:
        stop.set()
        th.join(2.0)
        sock.close()
    out["ticks_per_s"] = {k: {"runs": [round(v, 1) for v in vals], "median": round(statistics.median(vals), 1)}
                          for k, vals in runs.items() if vals}
    out["two_process"] = extra
    med = {k: v["median"] for k, v in out["ticks_per_s"].items()}
    out["ratios"] = {"mavlink_2proc_over_can_2proc": med["mavlink_2proc"] / med["can_2proc"],
                     "mavlink_2proc_over_inproc": med["mavlink_2proc"] / med["inproc"],
                     "can_2proc_over_inproc": med["can_2proc"] / med["inproc"],
                     "inproc_gcs_over_inproc": med["inproc_gcs"] / med["inproc"]}
    out["gcs_datagrams_received"] = got[0]
    out["loadavg_end"] = os.getloadavg()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
