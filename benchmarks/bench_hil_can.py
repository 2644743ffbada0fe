"""Benchmark: HIL over CAN, plant and firmware as two processes on the python-can-remote hub.

Measured in one run (each part a real :func:`hil_bridge.nodes.orchestrator.run_mission_can` run of the
waypoint mission, its own hub on 127.0.0.1 and a free port):

* ``lockstep``: ticks per second over the hub (plant wall clock, first to last tick; process start-up
  excluded) beside the in-process runner on the same mission, same machine, with the quantised link;
  goal >= 1 000 ticks/s. Also checks that both runs are bit-identical.
* ``realtime_50hz`` and ``realtime_400hz``: ``--sync realtime`` at Ts 0.02 s and 0.0025 s for
  ``--seconds`` (default 60) of wall time: missed deadlines (actuator frames of tick k not back before
  the plant's next period), latency sensor frame sent -> actuator frames received (p50/p99), start jitter
  of the plant's timer, frames/s and the bus load against a 1 Mbit/s classic bus (7 407 8-byte frames/s
  worst-case stuffing; the CAN FD theta frames counted with their own worst-case bit count), and the
  firmware task table (overruns).

Each part runs once per CAN frame set (``--frames``, default both): ``classic`` (8-byte frames: 14.3 frames per
tick at Ts 0.1) and ``fd`` (the same signals in CAN FD frames of at most 24 bytes: 5.3 frames per tick); the fd
results are under the same keys with the suffix ``_fd``. ``--target`` picks the firmware target (default f64).
``--can-auth``: every part with a fresh random key (the authenticated ``secoc`` frame set on top of fd: a 32-bit
freshness value and an HMAC-SHA256 truncated to 64 bits in each frame); keys get the suffix ``_auth``.

Prints one JSON object. Run: ``python benchmarks/bench_hil_can.py [--seconds 60] [--lockstep-duration 300]
[--frames classic,fd] [--target f64] [--can-auth]``
"""
import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np


def _steal_s():
    """CPU time the hypervisor gave to other guests so far (``steal`` of /proc/stat, s; None where unknown)."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _rt(summary):
    link = summary["link"]
    return {"exit_status": summary["exit_status"], "ticks": summary["ticks"],
            "missed_deadlines": link["missed_deadlines"],
            "missed_fraction": link["missed_deadlines"] / max(1, summary["ticks"]),
            "firmware_unfresh_ticks": link["firmware_unfresh_ticks"],
            "latency_ms": link["latency_ms"], "jitter": link["jitter"],
            "frames_per_s": link["bus_load"]["frames_per_s"],
            "classic_equiv_frames_per_s": link["bus_load"]["classic_equiv_frames_per_s"],
            "classic_limit_frames_per_s": link["bus_load"]["classic_limit_frames_per_s"],
            "load_fraction_1mbit": link["bus_load"]["load_fraction_1mbit"],
            "rejected": link["rejected"], "tasks": link["tasks"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="realtime wall seconds per rate (default 60)")
    ap.add_argument("--lockstep-duration", type=float, default=300.0, help="lockstep mission seconds (default 300)")
    ap.add_argument("--frames", default="classic,fd", help="frame sets, comma-separated (default classic,fd)")
    ap.add_argument("--target", default="f64", help="firmware target (default f64)")
    ap.add_argument("--can-auth", action="store_true", help="authenticated frames (secoc, on top of fd)")
    args = ap.parse_args(argv)
    frame_sets = [f.strip() for f in args.frames.split(",") if f.strip()]

    from hil_bridge.links import QuantizedInprocLink
    from hil_bridge.nodes.orchestrator import run_mission_can
    from hil_bridge.scenarios.missions import run_mission

    out = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
           "loadavg_start": os.getloadavg(), "target": args.target, "frame_sets": frame_sets,
           "can_auth": args.can_auth}
    if args.can_auth and frame_sets != ["fd"]:
        ap.error("--can-auth runs on the fd frame set only: add --frames fd")
    with tempfile.TemporaryDirectory() as tmp:
        auth = None
        if args.can_auth:
            auth = os.path.join(tmp, "can.key")
            with open(auth, "w") as fh:
                fh.write(os.urandom(32).hex())
        d = args.lockstep_duration
        # the reference with the target's wire conversions (the f32 targets decode and encode in single precision)
        _, ref = run_mission("waypoints", duration=d, link_obj=QuantizedInprocLink(target=args.target),
                             target=args.target)
        _, plain = run_mission("waypoints", duration=d, target=args.target)
        for frames in frame_sets:
            sfx = ("" if frames == "classic" else "_" + frames) + ("_auth" if auth else "")
            _lockstep(out, sfx, frames, d, tmp, ref, plain, args.target, auth)
            for name, ts in (("realtime_50hz", 0.02), ("realtime_400hz", 0.0025)):
                dur = args.seconds
                st0 = _steal_s()
                s = run_mission_can("waypoints", duration=dur, ts=ts, sync="realtime", target=args.target,
                                    out_dir=os.path.join(tmp, name + sfx), progress=False, plots=False,
                                    can_frames=frames, can_auth=auth)
                st1 = _steal_s()
                # steal: the VM was not running for that long during the part (host noise, not the bench's)
                out[name + sfx] = dict(_rt(s), ts_s=ts, wall_seconds=dur, frame_set=frames,
                                       vm_steal_s=None if st0 is None else st1 - st0)
    out["loadavg_end"] = os.getloadavg()
    print(json.dumps(out))
    return 0


def _lockstep(out, sfx, frames, d, tmp, ref, plain, target, auth=None):
    from hil_bridge.nodes.orchestrator import load_run, run_mission_can

    t0 = time.perf_counter()
    s = run_mission_can("waypoints", duration=d, out_dir=os.path.join(tmp, "lockstep" + sfx), progress=False,
                        plots=False, can_frames=frames, target=target, can_auth=auth)
    total = time.perf_counter() - t0
    res, _, _ = load_run(os.path.join(tmp, "lockstep" + sfx))
    out["lockstep" + sfx] = {
        "frame_set": frames, "frames_per_tick": s["link"]["frames"]["frames"] / max(1, s["ticks"]),
        "ticks": s["ticks"], "exit_status": s["exit_status"],
        "can_ticks_per_s": s["link"]["ticks_per_s"],
        "inproc_ticks_per_s": plain.ticks_per_s, "inproc_quantized_ticks_per_s": ref.ticks_per_s,
        "goal_ticks_per_s": 1000.0,
        "can_wall_s_with_startup": total,
        "latency_ms": s["link"]["latency_ms"],
        "bit_identical_to_inproc_quantized": bool(
            res.ticks == ref.ticks and np.array_equal(res.actuators, ref.actuators)
            and np.array_equal(res.state, ref.state)),
        "frames_per_s_wall": s["link"]["frames_per_s_wall"],
    }


if __name__ == "__main__":
    sys.exit(main())
