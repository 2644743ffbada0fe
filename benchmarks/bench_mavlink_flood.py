"""Benchmark: cost of one ``VehicleEndpoint.poll`` under a ground-station flood (issue #12).

For each flood kind, a pymavlink client on 127.0.0.1 fills the endpoint's socket with 200 datagrams, then the
endpoint is polled as a firmware node polls it between ticks (clock advanced 0.1 s per poll) until the
socket is empty; each poll is timed (``perf_counter``) with the messages it handled and sent. The budgets
(``POLL_MAX_MSGS`` handled, ``PARAM_STREAM_PER_POLL`` parameter values, requested messages once per poll,
one rebuild per ``REBUILD_MIN_INTERVAL_S``) bound the work per poll, so the worst poll is compared with the
tick Ts = 0.1 s (and 0.02 s). Then ``realtime``: a 10 Hz realtime vehicle (:class:`SimVehicle`, which polls
the endpoint while it waits for the next tick) gets 10 000 PARAM_REQUEST_LIST in 1 s; counted: PARAM_VALUE
received by the client, ticks whose between-ticks work started more than one tick late (missed deadlines)
and the longest run of them. Wall-clock figures from a shared 2-core machine: labelled as measured here.
Prints one JSON object.

Run: ``python benchmarks/bench_mavlink_flood.py``
"""
import json
import os
import platform
import socket
import statistics
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from firmware_py import vehicle  # noqa: E402
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image  # noqa: E402
from firmware_py.params import ParamTable  # noqa: E402
from hil_bridge.mavlink import endpoint as ep_mod  # noqa: E402

N_DATAGRAMS = 200
NAN = float("nan")


def _port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _floods(gcs):
    mav = gcs.mav
    return {
        "PARAM_REQUEST_LIST": lambda: mav.param_request_list_send(1, 1),
        "REQUEST_MESSAGE_NAMED_VALUE_FLOAT": lambda: mav.command_long_send(1, 1, 512, 0, 251, 0, 0, 0, 0, 0, 0),
        "SET_MESSAGE_INTERVAL_NAN": lambda: mav.command_long_send(1, 1, 511, 0, NAN, NAN, 0, 0, 0, 0, 0),
        "PARAM_SET_REBUILD": lambda: mav.param_set_send(1, 1, b"CRS_LAMBDA", 2.0 + time.perf_counter() % 1, 9),
        "PARAM_REQUEST_READ": lambda: mav.param_request_read_send(1, 1, b"PF_KY", -1),
        "GARBAGE_FD_FF": lambda: gcs.write(b"\xfd\xff"),
    }


def realtime_flood(n_requests: int = 10_000) -> dict:
    """A realtime 10 Hz SimVehicle flooded with ``n_requests`` PARAM_REQUEST_LIST in about 1 s."""
    from hil_bridge.mavlink.sim_vehicle import SimVehicle

    port = _port()
    sim = SimVehicle(f"udpout:127.0.0.1:{port}", mission="waypoints", duration=60.0, ts=0.1, time_scale=1.0)
    late_s = []
    between = sim._between

    def timed(k, fw):
        if k > 0:
            late_s.append(time.monotonic() - (sim._t0 + k * sim.ts))
        return between(k, fw)

    sim._between = timed
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    th = threading.Thread(target=sim.run, daemon=True)
    th.start()
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    time.sleep(1.0)
    k0, received = len(late_s), 0
    for _ in range(n_requests // 100):
        for _ in range(100):
            gcs.mav.param_request_list_send(1, 1)
        t_end = time.monotonic() + 0.01
        while time.monotonic() < t_end:
            m = gcs.recv_match(blocking=False)
            if m is None:
                time.sleep(0.0005)
            else:
                received += m.get_type() == "PARAM_VALUE"
    t_end = time.monotonic() + 6.0
    while time.monotonic() < t_end:
        m = gcs.recv_match(blocking=True, timeout=0.1)
        received += m is not None and m.get_type() == "PARAM_VALUE"
    alive = th.is_alive()
    sim.stop.set()
    th.join(10.0)
    sim.close()
    gcs.close()
    missed = [x > sim.ts for x in late_s[k0:]]
    run = longest = 0
    for m in missed:
        run = run + 1 if m else 0
        longest = max(longest, run)
    return {"requests": n_requests, "param_values_received": received, "ticks": len(missed),
            "missed_deadlines": sum(missed), "longest_missed_run": longest, "vehicle_alive": alive}


def main() -> None:
    params = ParamTable()
    mission = vehicle.MissionStore.waypoints(vehicle.thesis_waypoints())
    fw = vehicle.init(build_vehicle_image(params, mission, 0.1, target="f64", models=THESIS_MODELS), params)
    port = _port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="common")
    ep = ep_mod.VehicleEndpoint(f"udpout:127.0.0.1:{port}", params, fw, mission)
    now = 0.0
    ep.publish(now)
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    out = {"benchmark": "mavlink_flood", "python": sys.version.split()[0], "machine": platform.machine(),
           "datagrams_per_flood": N_DATAGRAMS, "budgets": {
               "POLL_MAX_MSGS": ep_mod.POLL_MAX_MSGS, "PARAM_STREAM_PER_POLL": ep_mod.PARAM_STREAM_PER_POLL,
               "PARAM_LIST_MIN_INTERVAL_S": ep_mod.PARAM_LIST_MIN_INTERVAL_S,
               "REBUILD_MIN_INTERVAL_S": ep_mod.REBUILD_MIN_INTERVAL_S}, "floods": {}}
    for name, send in _floods(gcs).items():
        for _ in range(N_DATAGRAMS):
            send()
        times_ms, handled, sent = [], [], []
        for _ in range(200):
            now += 0.1
            tx0 = ep.counts["tx"]
            t0 = time.perf_counter()
            n = ep.poll(now)
            times_ms.append((time.perf_counter() - t0) * 1e3)
            handled.append(n)
            sent.append(ep.counts["tx"] - tx0)
            while gcs.recv_msg() is not None:
                pass
            if n == 0 and sent[-1] == 0 and len(times_ms) > 5:
                break
        busy = [t for t, n, s in zip(times_ms, handled, sent) if n or s]
        out["floods"][name] = {
            "polls": len(busy), "handled": sum(handled), "sent": sum(sent),
            "max_handled_per_poll": max(handled), "max_sent_per_poll": max(sent),
            "poll_ms_median": round(statistics.median(busy), 3) if busy else 0.0,
            "poll_ms_max": round(max(busy), 3) if busy else 0.0,
            "max_poll_share_of_ts_0.1": round(max(busy) / 100.0, 4) if busy else 0.0,
        }
    out["internal_errors"] = ep.counts["internal_errors"]
    ep.close()
    gcs.close()
    out["realtime"] = realtime_flood()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
