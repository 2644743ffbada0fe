"""Main job of the HIL bench: hub (if needed), plant process, firmware process, run directory.

:func:`run_mission_nodes` with ``link="can"`` (:func:`run_mission_can`) resolves the bus (``auto``: SocketCAN ``vcan0`` where the kernel has it, else a
python-can-remote hub on 127.0.0.1 and a free port, stopped by PID at the end), starts
``hopfield-auv firmware`` then ``hopfield-auv plant`` as child processes with the bus in their
environment (``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_CONFIG``), shows progress from the plant's per-tick
CSV, bounds every wait, stops what it started by PID, and then writes the run directory:

- ``can.log``: candump log of all bus traffic (written by the plant, flushed per tick);
- ``ticks.csv``: the per-tick CSV of the in-process mission (:func:`hil_bridge.plots.mission_plots.write_csv`),
  rows = the ticks both nodes completed;
- the mission figures (:func:`hil_bridge.plots.mission_plots.plot_mission`);
- ``summary.json``: the mission JSON of the in-process run, computed by the same
  :func:`hil_bridge.scenarios.missions.mission_metrics`, plus a ``link`` object (frames per second, bus load
  against 1 Mbit/s classic CAN, rejected frames by reason, latency p50/p99, missed deadlines, lockstep
  ticks/s, the firmware task table, each node's exit status and one-line reason).

The run directory is cleared of an earlier run's files first (only :data:`RUN_FILES`, nothing else of the
directory). The nodes run as ``python -P -m hil_bridge.cli`` (the installed package, never a ``hil_bridge/``
in the current directory). A bus the two processes cannot share (``virtual``; ``socketcan`` without
SocketCAN) is refused before they start; a node that fails at start-up ends the run at once with its own
one-line reason (its stderr), and once one node has ended the other gets its own silence bound plus a
margin before it is stopped by PID.

Verdict (``summary.json``): ``completed`` (the mission was flown as asked: both nodes ended normally, every
planned tick ran, the vehicle is in MISSION at the end, the path resolved; :func:`mission_completion`),
``reason`` (one line: the failing nodes' own reasons, ``plant node: ...; firmware node: ...``, or what
failed), ``exit_status`` (0 completed; 0 also for a run with ``inject`` whose nodes all ended with their
own reasons, the fault test as designed: ``injected_fault_test``; 130 interrupted; else 1). Ctrl-C (SIGINT)
stops the nodes, writes a summary with ``interrupted`` true and no figures, then raises KeyboardInterrupt.

With ``link="mavlink"`` there is no bus: the orchestrator picks a free UDP port on 127.0.0.1 for the HIL
messages (:mod:`hil_bridge.links.mavlink_link`), the plant writes ``hil.tlog`` (every HIL message) instead of
``can.log``, and the ``link`` object counts MAVLink messages (per second of mission time and of wall time,
by type, rejected by reason) with the same latency, deadline, ticks/s and task entries.

Either way the firmware process hosts the ground-station endpoint given by ``mavlink`` (URL; ``"none"``,
the default of this function, turns it off; the ``mission`` command's default is ``udpout:127.0.0.1:14550``),
with ``signing_key`` (file), ``home`` ("LAT,LON[,ALT]") and ``param_file``; its counters are ``link.gcs``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from hil_bridge.nodes.common import NodeConfig, read_csv, write_json
from hil_bridge.scenarios.config import MissionConfig

__all__ = ["run_mission_nodes", "run_mission_can", "load_run", "node_command"]


def node_command(node: str, cfg: NodeConfig, models_path=None, extra=()) -> list:
    """Command line of one node process for ``cfg`` (bus from the environment)."""
    # -P: the node imports the installed package, never a ``hil_bridge/`` that happens to lie in the cwd
    cmd = [sys.executable, "-P", "-m", "hil_bridge.cli", node, cfg.mission, "--sync", cfg.sync,
           "--time-scale", repr(cfg.time_scale), "--ts", repr(cfg.ts), "--duration", repr(cfg.duration),
           "--out", cfg.out_dir, "--start-timeout", repr(cfg.start_timeout_s), "--link", cfg.link,
           "--hil-port", str(cfg.hil_port), "--can-frames", cfg.can_frames]
    if cfg.can_auth:
        cmd += ["--can-auth", cfg.can_auth]
    if node == "plant":
        for spec in cfg.inject:
            cmd += ["--inject", spec]
        if cfg.actuator_timeout_s is not None:
            cmd += ["--actuator-timeout", repr(cfg.actuator_timeout_s)]
        if cfg.firmware_lost_s is not None:
            cmd += ["--firmware-lost", repr(cfg.firmware_lost_s)]
    else:
        cmd += ["--target", str(cfg.target), "--models", models_path or cfg.models, "--lost-ticks", str(cfg.lost_ticks),
                "--plant-lost", repr(cfg.plant_lost_s)]
        for name, v in cfg.params.items():
            cmd += ["--param", f"{name}={v!r}"]
        if cfg.tick_timeout_s is not None:
            cmd += ["--tick-timeout", repr(cfg.tick_timeout_s)]
        if cfg.sensor_wait_s is not None:
            cmd += ["--sensor-wait", repr(cfg.sensor_wait_s)]
        cmd += ["--mavlink", cfg.mavlink]
        for flag, v in (("--signing-key", cfg.signing_key), ("--home", cfg.home), ("--param-file", cfg.param_file)):
            if v:
                cmd += [flag, v]
    return cmd + list(extra)


def _count_lines(path, state):
    """Lines added to ``path`` since the last call (state: [offset, lines])."""
    try:
        with open(path, "rb") as fh:
            fh.seek(state[0])
            chunk = fh.read()
    except OSError:
        return state[1]
    state[0] += len(chunk)
    state[1] += chunk.count(b"\n")
    return state[1]


def _last_line(path):
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            lines = [ln.strip() for ln in fh if ln.strip()]
        return lines[-1] if lines else ""
    except OSError:
        return ""


def _read_or_empty(path, node):
    """Rows of a node's CSV; no rows when the node never wrote it (it failed before its first tick)."""
    try:
        return read_csv(path)[1]
    except FileNotFoundError:
        if node == "plant":
            from hil_bridge.nodes.plant_node import _columns
            return np.zeros((0, len(_columns())))
        from hil_bridge.nodes.firmware_node import firmware_columns
        return np.zeros((0, len(firmware_columns())))


#: every file a run writes into its directory (cleared at the start of the next run; nothing else is touched)
RUN_FILES = ("plant_ticks.csv", "firmware_ticks.csv", "plant_result.json", "firmware_result.json", "can.log",
             "hil.tlog", "summary.json", "ticks.csv", "models.json", "pids.json", "hub.txt", "plant.err",
             "firmware.err", "firmware_report.txt", "xy.png", "depth.png", "range.png", "theta.png", "mission.png")


def clear_run_files(out_dir) -> list:
    """Remove the files of an earlier run from ``out_dir`` (only :data:`RUN_FILES` and their ``.tmp``)."""
    removed = []
    for name in RUN_FILES:
        for f in (name, f"{name}.tmp"):
            path = os.path.join(out_dir, f)
            try:
                if os.path.isfile(path) or os.path.islink(path):
                    os.remove(path)
                    removed.append(f)
            except FileNotFoundError:
                pass
    return removed


def node_error_reason(out_dir, node, result) -> str:
    """The node's own one-line reason: its result JSON, else the last line of its stderr (prefix removed)."""
    why = (result or {}).get("reason") or _last_line(os.path.join(out_dir, f"{node}.err"))
    for prefix in ("hopfield-auv: error: ", f"hopfield-auv {node}: "):
        if why.startswith(prefix):
            why = why[len(prefix):]
    return why


def mission_completion(*, nodes_ok: bool, final_mode, resolve_time_s, ticks: int, ticks_planned: int,
                       node_reasons=None) -> tuple:
    """(completed, reason): was the mission flown as asked?

    Completed means: every node ended its run normally (``nodes_ok``), every planned tick ran, the vehicle
    is in MISSION at the end (not FAILSAFE, not STANDBY: a failsafe that did not resume leaves STANDBY) and
    the path resolved (:func:`hil_bridge.scenarios.missions.resolve_time`: range < 5 ft, then < 10 ft for
    20 s). The reason names the first thing that failed (the nodes' own reasons first).

    Parameters
    ----------
    nodes_ok : bool
        Every node exited 0 (in-process: True).
    final_mode : str or None
        Vehicle mode name after the last tick.
    resolve_time_s : float or None
        Mission time the path resolved (None: never).
    ticks, ticks_planned : int
        Ticks flown and planned.
    node_reasons : sequence of str, optional
        ``"<node> node: <its reason>"`` of the failing nodes (joined into the reason when ``nodes_ok`` is False).

    Returns
    -------
    (bool, str)
        Completed and a one-line reason.
    """
    if not nodes_ok:
        return False, "; ".join(node_reasons or ()) or "a node failed"
    if ticks < ticks_planned:
        return False, f"{ticks} of {ticks_planned} ticks ran"
    if final_mode != "MISSION":
        return False, f"the vehicle ended in {final_mode}, not MISSION"
    if resolve_time_s is None:
        return False, "the path never resolved (range < 5 ft, then < 10 ft for 20 s)"
    return True, f"mission flown: {ticks} ticks, path resolved at {resolve_time_s:g} s, ended in MISSION"


def load_run(out_dir):
    """Per-tick records of a CAN run directory as a :class:`hil_bridge.runner.RunResult`.

    Rows are the ticks both nodes completed (plant tick k row and firmware tick k row).

    Returns
    -------
    (RunResult, dict, dict)
        The result and the two nodes' result JSON (empty dicts when missing).
    """
    from firmware_py import vehicle
    from hil_bridge.runner import RunResult

    def _json(name):
        try:
            with open(os.path.join(out_dir, name), encoding="utf-8") as fh:
                return json.load(fh)
        except (OSError, ValueError):
            return {}
    pres, fres = _json("plant_result.json"), _json("firmware_result.json")
    P = _read_or_empty(os.path.join(out_dir, "plant_ticks.csv"), "plant")
    F = _read_or_empty(os.path.join(out_dir, "firmware_ticks.csv"), "firmware")
    m = min(len(P), len(F))
    P, F = P[:m], F[:m]
    if m and not (np.array_equal(P[:, 0], np.arange(m)) and np.array_equal(F[:, 0], np.arange(m))):
        raise ValueError(f"{out_dir}: tick columns of the node CSV files are not 0..{m - 1}")
    nt = len(vehicle.TELEMETRY_FIELDS)
    ts = float(pres.get("ts_s") or fres.get("ts_s") or 0.1)
    res = RunResult(t_s=P[:, 1].copy(), state=P[:, 2:14].copy(), sensors=P[:, 14:28].copy(),
                    fresh=F[:, 1] > 0.5, actuators=F[:, 2:7].copy(), applied=P[:, 28:33].copy(),
                    telemetry=F[:, 7:7 + nt].copy(), ticks=m, ts_s=ts,
                    wall_s=float(pres.get("wall_s") or 0.0), link=pres.get("link") or fres.get("link") or "can",
                    info={"params": fres.get("params", {}), "commands": fres.get("commands", []),
                          "latency_s": P[:, 34].copy(), "act_ok": P[:, 33] > 0.5})
    return res, pres, fres


def run_mission_can(mission: str = "waypoints", **kw) -> dict:
    """:func:`run_mission_nodes` with ``link="can"`` (the plant and the firmware on a CAN bus)."""
    return run_mission_nodes(mission, link="can", **kw)


def run_mission_nodes(mission="waypoints", *, out_dir: str, link: str = "can", inject=(), progress: bool = True,
                      plots: bool = True, timeout_s: float | None = None, node_options: dict | None = None,
                      hil_port: int | None = None, **mission_kw) -> dict:
    """Fly a thesis mission with the plant and the firmware as two processes on a CAN bus or MAVLink HIL.

    Parameters
    ----------
    mission : {"schedule", "waypoints"} or MissionConfig
        The mission, or its whole configuration (then ``link`` and ``mission_kw`` are not used).
    out_dir : str
        Run directory (created).
    link : {"can", "mavlink"}
        Plant <-> firmware link: CAN frames (``can_interface``, ``can_channel``; None: python-can
        configuration, else ``auto``: vcan0 or a hub started here) or HIL_STATE_QUATERNION /
        HIL_ACTUATOR_CONTROLS on UDP 127.0.0.1 (``hil_port``, default a free port).
    inject : sequence of str
        Plant fault injections (``stop-sensors:N``, ``corrupt:N[:C]``, ``replay:N[:C]``, ``die:N``).
    progress, plots : bool
        Progress on stderr; write the mission figures.
    timeout_s : float, optional
        Bound on the whole run (default from the tick count and the sync mode).
    node_options : dict, optional
        Further :class:`NodeConfig` settings (``tick_timeout_s``, ``sensor_wait_s``, ``actuator_timeout_s``,
        ``lost_ticks``, ``start_timeout_s``).
    **mission_kw
        The other :class:`~hil_bridge.scenarios.config.MissionConfig` fields (``duration``, ``ts``, ``sync``,
        ``time_scale``, ``target``, ``models``: resolved here once and handed to the firmware as
        ``models.json``, ``params``, ``can_frames``, ``can_auth``, ``mavlink``: the firmware process's
        ground-station endpoint, default ``"none"``, ``signing_key``, ``home``, ``param_file``).

    Returns
    -------
    dict
        The summary written to ``summary.json`` (mission JSON + ``link``), with ``exit_status`` (0 when both
        nodes finished the run) and ``files``.
    """
    import contextlib

    from hil_bridge.links.can_link import bus_load
    from hil_bridge.links.mavlink_link import free_udp_port
    from hil_bridge.scenarios.missions import _models, mission_metrics

    mc = mission if isinstance(mission, MissionConfig) else MissionConfig(mission=mission, link=link, **mission_kw)
    if mc.link not in ("can", "mavlink"):
        raise ValueError(f"run_mission_nodes runs --link can or mavlink, not {mc.link!r} (pil: "
                         f"hil_bridge.pil.run.run_mission_pil)")
    mission, link, sync, ts, duration, models = mc.mission, mc.link, mc.sync, mc.ts, mc.duration, mc.models
    opts = dict(node_options or {})
    if link == "mavlink":
        opts["hil_port"] = int(hil_port) if hil_port is not None else free_udp_port()
    # the node processes run in the run directory's terms: file names made absolute
    absolute = {k: os.path.abspath(getattr(mc, k)) for k in ("can_auth", "signing_key", "param_file") if getattr(mc, k)}
    cfg = NodeConfig(mc.replace(**absolute), out_dir=os.path.abspath(out_dir), inject=list(inject), **opts).validate()
    os.makedirs(cfg.out_dir, exist_ok=True)
    clear_run_files(cfg.out_dir)     # no file of an earlier run stays beside this run's
    mdl = _models(models)
    models_path = os.path.join(cfg.out_dir, "models.json")
    write_json(models_path, {ch: [list(map(float, nd[0])), list(map(float, nd[1]))] for ch, nd in mdl.items()})
    n = cfg.ticks
    if timeout_s is None:
        per_tick = 0.02 if sync == "lockstep" else cfg.period_s
        timeout_s = 60.0 + 1.5 * n * per_tick
    from hil_bridge.can.hub import stop_process

    t_start = time.perf_counter()
    procs = {}
    exit_codes = {}
    timed_out = False
    bus_desc = {}
    if link == "can":
        from hil_bridge.can.bus import bus_session
        session = bus_session(mc.can_interface, mc.can_channel, hub_max_lifetime_s=timeout_s + 30.0,
                              hub_log_path=os.path.join(cfg.out_dir, "hub.txt"))
    else:
        session = contextlib.nullcontext(None)
    interrupted = None
    stopped_here = set()
    with session as bcfg:
        env = dict(os.environ)
        for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
            env.pop(key, None)
        if bcfg is not None:
            _check_bus_crosses_processes(bcfg)
            bus_desc = {"interface": bcfg.interface, "channel": None if bcfg.channel is None else str(bcfg.channel)}
            env.update(bcfg.env())
        else:
            bus_desc = {"interface": "mavlink-udp", "channel": f"127.0.0.1:{cfg.hil_port}"}
        env.setdefault("MPLBACKEND", "Agg")
        env.setdefault("MAVLINK20", "1")
        files = {}
        # once one node has ended, the other gets its own wall-clock bound (plant: firmware_lost, firmware:
        # plant_lost) plus a margin to notice, end and write its files; then it is stopped by PID
        survivor_s = 10.0 + max(cfg.plant_lost_s, cfg.firmware_lost_bound_s(), cfg.timeouts()[2])
        startup_failed = False
        try:
            for node in ("firmware", "plant"):
                fh = open(os.path.join(cfg.out_dir, f"{node}.err"), "wb")
                files[node] = fh
                procs[node] = subprocess.Popen(node_command(node, cfg, models_path), env=env,
                                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=fh,
                                               close_fds=True)
            write_json(os.path.join(cfg.out_dir, "pids.json"), {k: p.pid for k, p in procs.items()})
            state = [0, 0]
            deadline = t_start + timeout_s
            first_done_at = None
            shown, t_shown = -1, 0.0
            while True:
                done = {k: p.poll() for k, p in procs.items()}
                now = time.perf_counter()
                # checked before the all-done exit: both nodes failing at start-up (the same bad bus) may both
                # have ended by the first poll that sees either
                if first_done_at is None and any(v is not None for v in done.values()):
                    first_done_at = now
                    if any(v not in (None, 0) for v in done.values()) and _count_lines(
                            os.path.join(cfg.out_dir, "plant_ticks.csv"), [0, 0]) <= 1:
                        startup_failed = True
                        break    # a node failed at start-up (bad bus, port taken): its peer would only wait
                if all(v is not None for v in done.values()):
                    break
                if first_done_at is not None and now - first_done_at > survivor_s:
                    break
                if now > deadline:
                    timed_out = True
                    break
                if progress and now - t_shown >= 0.5:
                    k = max(0, _count_lines(os.path.join(cfg.out_dir, "plant_ticks.csv"), state) - 1)
                    if k != shown:
                        sys.stderr.write(f"\r  {link.upper()} {sync}: tick {k}/{n} ({100 * k // max(1, n)} %)")
                        sys.stderr.flush()
                        shown, t_shown = k, now
                time.sleep(0.1)
        except KeyboardInterrupt:
            # Ctrl-C: a terminal sends SIGINT to the nodes too; give them a moment to end by themselves
            interrupted = "SIGINT"
            t_end = time.perf_counter() + 3.0
            while time.perf_counter() < t_end and any(p.poll() is None for p in procs.values()):
                try:
                    time.sleep(0.05)
                except KeyboardInterrupt:
                    break
        finally:
            for node in ("plant", "firmware"):
                if procs.get(node) is not None and procs[node].poll() is None:
                    stopped_here.add(node)     # still running: ended by the bench, not by itself
                exit_codes[node] = stop_process(procs.get(node))
            for fh in files.values():
                fh.close()
            if progress:
                sys.stderr.write("\n")
    wall = time.perf_counter() - t_start
    res, pres, fres = load_run(cfg.out_dir)
    p = fres.get("params", {})
    summary = {"mission": mission, "target": mc.target.name, "link": link, "ticks": res.ticks, "ts_s": ts,
               "duration_s": duration}
    try:
        if not res.ticks:
            raise ValueError("no tick ran")
        summary.update(mission_metrics(res, p.get("PF_R0", 0.0)))
    except (ValueError, IndexError) as exc:  # no MISSION tick (a run that failed early)
        summary["metrics_error"] = f"{type(exc).__name__}: {exc}"
    summary["gains"] = {"kx": p.get("PF_KX"), "ky": p.get("PF_KY"), "kpsi": p.get("PF_KPSI"), "kz": p.get("PF_KZ"),
                        "look_ahead_ft": p.get("PF_R0")}
    summary["models"] = {ch: [list(map(float, nd[0])), list(map(float, nd[1]))] for ch, nd in mdl.items()}
    summary["wall_time_s"] = wall
    summary["ticks_per_s"] = pres.get("ticks_per_s")
    bus_s = max(res.ticks, 1) * ts
    rej = lambda c: {k: v for k, v in (c or {}).items() if k not in ("accepted", "other", "future_tick") and v}  # noqa: E731
    reasons = {k: node_error_reason(cfg.out_dir, k, pres if k == "plant" else fres) for k in ("plant", "firmware")}
    statuses = {k: exit_codes.get(k) for k in ("plant", "firmware")}
    for k, code in statuses.items():
        if code is not None and code < 0 and not (pres if k == "plant" else fres).get("reason"):
            import signal as _signal
            try:
                name = _signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            reasons[k] = f"killed by {name}" + (" (--inject die)" if k == "plant" and any(
                str(x).startswith("die") for x in inject) else "")
    lk = {"name": link, "sync": sync, "time_scale": mc.time_scale, "bus": bus_desc}
    if link == "can":
        lk["frame_set"] = cfg.can_frames
        lk["can_auth"] = bool(cfg.can_auth)
    if link == "can":
        traffic = pres.get("traffic", {"frames": 0, "classic_frames": 0, "fd_frames": 0, "bits_worst": 0})
        lk.update({"frames": traffic, "bus_time_s": bus_s, "bus_load": bus_load(traffic, bus_s),
                   "frames_per_s_wall": traffic["frames"] / pres["wall_s"] if pres.get("wall_s") else None})
    else:
        # the plant sees every message of the HIL port (it sends the sensors, receives everything else)
        traffic = pres.get("traffic", {"messages": 0, "bytes": 0, "by_type": {}})
        lk.update({"messages": traffic, "bus_time_s": bus_s,
                   "messages_per_s": traffic.get("messages", 0) / bus_s,
                   "messages_per_s_wall": traffic.get("messages", 0) / pres["wall_s"] if pres.get("wall_s") else None,
                   "bytes_per_s": traffic.get("bytes", 0) / bus_s})
    lk.update({
        "rejected": {"firmware": rej(fres.get("rx_counts")), "plant": rej(pres.get("rx_counts"))},
        "rx_counts": {"firmware": fres.get("rx_counts"), "plant": pres.get("rx_counts")},
        "latency_ms": pres.get("latency"),
        "missed_deadlines": pres.get("missed_deadlines"),
        "jitter": pres.get("jitter"),
        "ticks_per_s": pres.get("ticks_per_s") if sync == "lockstep" else None,
        "tasks": fres.get("tasks"),
        "firmware_unfresh_ticks": int(np.sum(~res.fresh)) if res.ticks else 0,
        "failsafe_tick": fres.get("failsafe_tick"),
        "final_mode": fres.get("final_mode"),
        "inject": list(inject),
        "nodes": {k: {"exit_status": statuses[k], "reason": reasons[k], "stopped_by_bench": k in stopped_here,
                      "ticks_done": (pres if k == "plant" else fres).get("ticks_done")} for k in statuses},
        "timed_out": timed_out,
        "gcs": {"url": fres.get("gcs_url"), "stats": fres.get("gcs")},
    })
    summary["link"] = lk
    # the verdict (see mission_completion): failing nodes first, in the order a user reads them (a node that
    # crashed or was killed before the one that noticed it)
    failing = [k for k in ("plant", "firmware") if statuses[k] != 0]
    failing.sort(key=lambda k: (k in stopped_here, statuses[k] in (0, 1)))
    node_reasons = [f"{k} node: {reasons[k] or f'exit status {statuses[k]}'}"
                    + (" (stopped by the bench)" if k in stopped_here else "") for k in failing]
    if interrupted:
        completed, why = False, f"interrupted by {interrupted} after tick {res.ticks - 1}"
    elif timed_out:
        completed, why = False, f"run timed out after {timeout_s:g} s (nodes stopped by PID)"
    else:
        completed, why = mission_completion(nodes_ok=not failing, final_mode=fres.get("final_mode"),
                                            resolve_time_s=summary.get("resolve_time_s"), ticks=res.ticks,
                                            ticks_planned=n, node_reasons=node_reasons)
    # faults injected on purpose (--inject) are meant to end the mission early: the run is then a fault test
    # that passed when every node ended with its own reason and status (no crash, no timeout), the plant
    # killed only by its own die:N
    kinds = {str(x).split(":")[0] for x in inject}
    as_injected = bool(inject) and not completed and not interrupted and not timed_out and all(
        reasons[k] and (statuses[k] in (0, 1) or (k == "plant" and statuses[k] == -9 and "die" in kinds))
        for k in statuses)
    # interrupted: Ctrl-C reached this command, or a node ended on a SIGINT/SIGTERM that did not come from the bench
    node_interrupted = any(k not in stopped_here and str(reasons[k]).startswith("interrupted by") for k in statuses)
    # a node that failed before the first tick (a bus or port that cannot be opened) is a set-up error: status 2
    startup_failed = startup_failed and not completed and not interrupted and res.ticks == 0
    summary.update({"completed": completed, "reason": why, "interrupted": bool(interrupted) or node_interrupted,
                    "injected_fault_test": as_injected, "startup_failed": startup_failed})
    summary["exit_status"] = (0 if completed or as_injected else 130 if interrupted else 2 if startup_failed
                              else 1)
    out_files = [os.path.join(cfg.out_dir, "can.log" if link == "can" else "hil.tlog")]
    if res.ticks:
        from hil_bridge.plots.mission_plots import plot_mission, write_csv
        out_files.append(write_csv(res, os.path.join(cfg.out_dir, "ticks.csv")))
        if plots and not interrupted and "metrics_error" not in summary:
            out_files += plot_mission(res, summary, cfg.out_dir)
    out_files.append(os.path.join(cfg.out_dir, "summary.json"))
    summary["files"] = out_files
    write_json(os.path.join(cfg.out_dir, "summary.json"), summary)
    if interrupted:
        raise KeyboardInterrupt        # the summary says "interrupted"; the CLI exits 130
    return summary


def _check_bus_crosses_processes(bcfg) -> None:
    """ValueError (one line) for a bus the two node processes cannot share (before starting them)."""
    from hil_bridge.can.bus import socketcan_available

    if bcfg.interface == "virtual":
        raise ValueError("--can-interface virtual connects threads of one process only; the plant and the firmware "
                         "are two processes: use --can-interface remote (a hub) or leave it out (auto)")
    if bcfg.interface == "socketcan" and not socketcan_available(str(bcfg.channel or "vcan0")):
        raise ValueError(f"--can-interface socketcan: no SocketCAN interface {bcfg.channel or 'vcan0'} on this "
                         f"machine (the kernel has no AF_CAN or the interface is missing); leave --can-interface "
                         f"out for a hub on 127.0.0.1")
