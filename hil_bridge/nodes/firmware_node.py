"""Firmware node: the vehicle firmware on the CAN bus or the MAVLink HIL link (one process).

Per tick k: wait for the sensor frames of tick k (fresh) or the deadline (not fresh; see
:mod:`hil_bridge.links.can_link`), apply the mission's operator commands of tick k (arm and MISSION at
tick 1, as the in-process mission), run :func:`firmware_py.vehicle.step`, send the actuator frames (one
write), write the tick's CSV row and flush it, then, at their DBC cycle times (status and counters 100 ms,
theta 1000 ms, in ticks of Ts: :meth:`~hil_bridge.links.endpoint.FirmwareEndpoint.telemetry_due`), the status, counters
and theta frames (one write; after the row, so the hub relays the actuators first). The node
measures the wall time of each task of :mod:`firmware_py.vehicle.tasks` around the work (the step code
never reads a clock) and counts overruns.

The firmware's own clock keeps ticking when the plant falls silent (plant killed, stopped or late, hub
killed): each such tick is a step without sensors, so the watchdog takes the vehicle to FAILSAFE after
``WD_STALE_TICKS`` (3) ticks and holds it there; when the plant's frames come back the watchdog clears
``SENSOR_LOSS`` (``WD_RECOV_TICKS``) and the vehicle recovers (STANDBY, or MISSION with ``WD_RESUME``),
so a loaded machine that delays the plant for a few ticks costs FAILSAFE ticks, not the run. The node
ends only on

- the plant's stop (HIL_SYNC run = 0 of the bound plant session): status 0 when every planned tick ran and
  the vehicle is still in MISSION; 1 when it ends in FAILSAFE or STANDBY (the mission was not flown to its end)
  or the stop came early (a stop before the planned end counts only once the plant stays silent after it: a
  stop forged ahead of the plant is followed by the plant's own HIL_SYNC of that tick, a conflict);
- ``plant_lost_s`` (``--plant-lost``, default 3 s) of wall-clock time without any frame from the plant
  (also after the last planned tick while it waits for the stop): status 1;
- a bus failure (send or receive raised): ``lost_ticks`` more steps without sensors (FAILSAFE), then
  status 1;
- SIGINT / SIGTERM: status 128 + signal, reason ``interrupted by SIGINT``.

Each end has a one-line reason (stderr and ``firmware_result.json``). Every frame it rejected is counted
by reason in ``firmware_result.json``; a failed CSV write is counted (``log_write_errors``) and the vehicle
keeps flying.

A second sender on the bus (a ``conflict`` or ``session`` rejection, see :mod:`hil_bridge.links.can_link`) is
turned, before the tick's step, into ``vehicle.command(state, "link_conflict")``: the LINK_CONFLICT fault and
FAILSAFE (active until reset); logged once on stderr, in ``commands`` and counted in ``link_conflicts``.

``--link mavlink``: the same loop over :class:`hil_bridge.links.mavlink_link.FirmwareMavlinkEndpoint`
(HIL_STATE_QUATERNION in, HIL_ACTUATOR_CONTROLS out, UDP 127.0.0.1 ``--hil-port``): the loop talks only to
:class:`hil_bridge.links.endpoint.FirmwareEndpoint`, what differs between the links is in the endpoint.

Ground station (``--mavlink URL``, default ``udpout:127.0.0.1:14550``, ``none`` off): the node hosts a
:class:`hil_bridge.mavlink.endpoint.VehicleEndpoint` on the live parameter table, firmware state and mission
store: ``poll`` after the sensors of tick k arrived and before its commands and step (parameter sets,
mission uploads and commands take effect at step k), ``publish`` after step k (streams at their wall-clock
rates, stamped with the firmware time), ``close`` at the end. Its counters are ``gcs`` in the result JSON.
"""
from __future__ import annotations

import os
import time

import numpy as np

from hil_bridge.nodes.common import (MISSION_COMMANDS, CsvTicks, Interrupted, NodeConfig, build_firmware,
                                     freeze_startup_heap, ignore_stop_signals, install_stop_signals, open_node_bus,
                                     write_json)
from hil_bridge.runner import _progress

__all__ = ["run_firmware_node", "firmware_columns"]


def firmware_columns():
    from firmware_py.vehicle import ACTUATOR_FIELDS, TELEMETRY_FIELDS
    return (["tick", "fresh"] + [f"out_{n}" for n in ACTUATOR_FIELDS] + [f"fw_{n}" for n in TELEMETRY_FIELDS]
            + ["rx_s", "control_s", "tx_s"])


def _open_endpoint(cfg: NodeConfig):
    """The firmware's end of ``cfg.link`` (:class:`~hil_bridge.links.endpoint.FirmwareEndpoint`)."""
    if cfg.link == "can":
        from hil_bridge.can.codec import wire_real
        from hil_bridge.links.can_link import FirmwareCanEndpoint
        # the target's conversions of the physical values: the same as its C build on a serial line (pil)
        return FirmwareCanEndpoint(open_node_bus(cfg.can_interface, cfg.can_channel), frames=cfg.can_frames,
                                   auth_key=cfg.can_auth_key(), realtime=cfg.sync == "realtime", ts_s=cfg.ts,
                                   real=wire_real(cfg.target))
    from hil_bridge.links.mavlink_link import FirmwareMavlinkEndpoint
    return FirmwareMavlinkEndpoint(cfg.hil_port, cfg.ts)


def run_firmware_node(cfg: NodeConfig) -> tuple:
    """Run the firmware node; returns (exit status, result dict). Writes its files into ``cfg.out_dir``."""
    from firmware_py import vehicle
    from firmware_py.vehicle import tasks
    from hil_bridge.links.endpoint import BusLost
    from hil_bridge.nodes.gcs_host import GcsHost, gcs_options
    from hil_bridge.scenarios.missions import build_mission

    cfg.validate()
    os.makedirs(cfg.out_dir, exist_ok=True)
    params, image, fw = build_firmware(cfg)
    gcs_opts = gcs_options(cfg.mavlink, cfg.signing_key, cfg.home, cfg.param_file)
    n = cfg.ticks
    sensor_wait, tick_timeout, _ = cfg.timeouts()
    table = tasks.init(cfg.ts)
    T_RX, T_CTL, T_TX, T_TEL = (table.index[x] for x in ("rx", "control", "tx", "telemetry"))
    ti = vehicle.TELEMETRY_INDEX
    th_idx = [ti[f"{c}_{p}"] for c in ("crs", "dep", "spd") for p in ("h1", "k1", "gp", "track_err")]
    theta = np.zeros(12)
    act = np.zeros(5)
    cols = firmware_columns()
    row = np.zeros(len(cols))
    nt = len(vehicle.TELEMETRY_FIELDS)
    by_tick = {}
    for k, name, value in MISSION_COMMANDS:
        by_tick.setdefault(k, []).append((name, value))
    result = {"node": "firmware", "link": cfg.link, "sync": cfg.sync, "target": str(cfg.target), "ts_s": cfg.ts,
              "ticks_planned": n, "pid": os.getpid()}
    status, reason = 1, ""
    ep = _open_endpoint(cfg)
    gcs = None
    try:
        if gcs_opts is not None:
            gcs = GcsHost(gcs_opts, fw.params, fw, build_mission(cfg.mission))
    except Exception:
        ep.close()
        raise
    csv = CsvTicks(os.path.join(cfg.out_dir, "firmware_ticks.csv"), cols)
    bus_lost = None
    silent = 0          # ticks stepped after a bus failure
    k = 0
    plant_lost_s = float(cfg.plant_lost_s)
    failsafe_tick = None
    first_fault_tick = None
    conflicts_seen, conflict_tick = 0, None
    pending_stop, stop_conflicts, rewait_tick, stops_revoked = None, 0, None, 0
    cmd_log = []
    wall0 = time.perf_counter()
    recoveries = 0      # FAILSAFE -> STANDBY/MISSION transitions (the plant came back)
    max_silence_s = 0.0
    try:
        install_stop_signals()
        freeze_startup_heap()      # no 40 ms full collection of the start-up heap inside the run
        try:
            if not ep.wait_start(cfg.start_timeout_s):
                raise RuntimeError(f"no HIL_SYNC from the plant within {cfg.start_timeout_s:g} s (plant not running?)")
        except BusLost as exc:
            raise RuntimeError(str(exc)) from None
        k = max(0, ep.sync_tick)
        t_prev = time.perf_counter()
        t_heard = t_prev          # wall time the plant was last heard from (any accepted frame)
        t_end_wait = None         # after the last planned tick: wall time by which the stop must have come
        k_heard = k
        prev_mode = int(fw.telemetry[ti["mode"]])
        while True:
            fresh = False
            if bus_lost is None:
                try:
                    fresh = ep.wait_sensors(k, t_prev, sensor_wait, tick_timeout)
                except BusLost as exc:
                    bus_lost = str(exc)
            now = time.perf_counter()
            if bus_lost is None and (fresh or not ep.last_wait_silent):
                t_heard, k_heard = now, k
            max_silence_s = max(max_silence_s, now - t_heard)
            if ep.stopped and not fresh:
                mode_end = vehicle.Mode(int(fw.telemetry[ti["mode"]])).name
                end_run = True
                if k >= n and mode_end == "MISSION":
                    status, reason = 0, f"run complete: plant stopped the run at tick {ep.sync_tick}"
                elif k >= n and mode_end == "FAILSAFE":
                    reason = f"run ended in FAILSAFE (since tick {failsafe_tick}): the mission could not finish"
                elif k >= n:
                    reason = (f"run ended in {mode_end} (FAILSAFE at tick {failsafe_tick}, not resumed): the "
                              f"mission was not flown to its end" if failsafe_tick is not None else
                              f"run ended in {mode_end}: the mission was not flown to its end")
                elif not ep.stop_needs_silence or ep.sync_tick >= n:
                    reason = f"plant stopped the run early at tick {ep.sync_tick} ({n} planned)"
                else:
                    # a stop before the planned end counts once the plant stays silent after it: a stop forged
                    # ahead of the plant (the session copied off the wire) is followed by the plant's own HIL_SYNC
                    # of that tick (a conflict) or its sensors
                    if pending_stop is None:
                        pending_stop, stop_conflicts = ep.sync_tick, ep.stop_conflicts()
                    ep.stopped = False
                    if rewait_tick != k:
                        rewait_tick = k
                        continue                # wait for tick k once more
                    end_run = False             # a second stop within tick k: step it without sensors
                if end_run:
                    break
            if pending_stop is not None:
                if fresh or ep.stop_conflicts() > stop_conflicts:
                    pending_stop = None         # the plant runs on: that stop was not its own
                    stops_revoked += 1
                elif ep.last_wait_silent:
                    reason = f"plant stopped the run early at tick {pending_stop} ({n} planned)"
                    break
            if bus_lost is None and now - t_heard > plant_lost_s:
                mode_now = vehicle.Mode(int(fw.telemetry[ti["mode"]])).name
                what = (f"no stop from the plant within {plant_lost_s:g} s after the last planned tick {n - 1}"
                        if k >= n else f"no frame from the plant for {now - t_heard:.1f} s (> --plant-lost "
                                       f"{plant_lost_s:g} s; last heard at tick {k_heard})")
                reason = f"plant lost: {what}; stopped after tick {k - 1} in {mode_now}"
                break
            if k >= n:
                # every planned tick ran: only the plant's stop is missing (no extra steps); bounded by
                # plant_lost_s from the last tick whatever else arrives (traffic that is not the stop cannot
                # hold the node open)
                if bus_lost is not None:
                    reason = f"plant lost: {bus_lost}; stopped after tick {k - 1}"
                    break
                if t_end_wait is None:
                    t_end_wait = now + plant_lost_s
                elif now > t_end_wait:
                    mode_now = vehicle.Mode(int(fw.telemetry[ti["mode"]])).name
                    reason = (f"plant lost: no stop from the plant within {plant_lost_s:g} s after the last planned "
                              f"tick {n - 1}; stopped in {mode_now}")
                    break
                t_prev = now
                continue
            if gcs is not None:
                gcs.before(k)  # outside the control task's time
            tb = time.perf_counter()
            if ep.link_conflicts() > conflicts_seen:
                # a second sender on one of the plant's IDs (or another plant session): fail safe now
                n_new = ep.link_conflicts() - conflicts_seen
                conflicts_seen += n_new
                ok, why = vehicle.command(fw, "link_conflict")
                cmd_log.append([k, "link_conflict", n_new, ok, why])
                if conflict_tick is None:
                    conflict_tick = k
                    _progress(f"firmware: link conflict at tick {k} (a second sender: {ep.describe_conflict()}): "
                              f"FAILSAFE\n")
            for name, value in by_tick.get(k, ()):
                ok, why = vehicle.command(fw, name, value)
                cmd_log.append([k, name, value, ok, why])
            vehicle.step(fw, ep.sensors, fresh, act)
            tc = time.perf_counter()
            if bus_lost is None:
                try:
                    ep.send_actuators(k, act)
                    td = time.perf_counter()
                except BusLost as exc:
                    bus_lost = str(exc)
                    td = time.perf_counter()
            else:
                td = tc
            if gcs is not None:
                gcs.after(k)   # after the actuators went out: not in the plant's latency
            # rx: verification/decoding work of this tick (the wait itself is not work)
            tasks.record(table, T_RX, ep.feed_s)
            ep.feed_s = 0.0
            tasks.record(table, T_CTL, tc - tb)
            tasks.record(table, T_TX, td - tc)
            mode = int(fw.telemetry[ti["mode"]])
            if failsafe_tick is None and mode == vehicle.Mode.FAILSAFE:
                failsafe_tick = k
            if prev_mode == vehicle.Mode.FAILSAFE and mode != vehicle.Mode.FAILSAFE:
                recoveries += 1
            prev_mode = mode
            if first_fault_tick is None and not fresh and k > 0:
                first_fault_tick = k
            row[0] = k
            row[1] = 1.0 if fresh else 0.0
            row[2:7] = act
            row[7:7 + nt] = fw.telemetry
            row[7 + nt] = table.last_s[T_RX]
            row[8 + nt] = tc - tb
            row[9 + nt] = td - tc
            csv.write(row.tolist())
            status_due, theta_due = ep.telemetry_due(k)
            if bus_lost is None and status_due:
                # status (100 ms) and theta (1000 ms) after the tick's row: the hub relays them after the
                # actuators, not in the plant's latency path
                te = time.perf_counter()
                tel = fw.telemetry
                th = None
                if theta_due:
                    for i, j in enumerate(th_idx):
                        theta[i] = tel[j]
                    th = theta
                mode_k, faults_k, ovf_k = (int(tel[ti["mode"]]), int(tel[ti["faults_active"]]),
                                           int(tel[ti["overflow_count"]]))
                try:
                    ep.send_telemetry(k, mode_k, faults_k, ovf_k, th)   # one write for the group
                except BusLost as exc:
                    bus_lost = str(exc)
                tasks.record(table, T_TEL, time.perf_counter() - te)
            silent = silent + 1 if bus_lost is not None else 0
            t_prev = tc
            k += 1
            if silent >= cfg.lost_ticks:
                # the bus itself failed: no frame can come back; the watchdog has reached FAILSAFE
                reason = f"plant lost: {bus_lost}; stopped after tick {k - 1} in {vehicle.Mode(mode).name}"
                break
            if cfg.progress and k % max(1, n // 20) == 0:
                cfg.progress = _progress(f"\r  firmware tick {k}/{n}")
    except RuntimeError as exc:
        reason = str(exc)
    except Interrupted as exc:
        ignore_stop_signals()
        status, reason = 128 + exc.signum, f"interrupted by {exc.name} after tick {k - 1}"
    finally:
        ignore_stop_signals()
        csv.close()
        gcs_stats = None
        if gcs is not None:
            gcs_stats = gcs.stats()
            gcs.close()
        try:
            ep.close()
        except Exception:
            pass
    tel = fw.telemetry
    conflicts = ep.conflict_state()
    result.update({
        "exit_status": status, "reason": reason, "ticks_done": csv.rows, "wall_s": time.perf_counter() - wall0,
        "final_mode": vehicle.Mode(int(tel[ti["mode"]])).name, "failsafe_tick": failsafe_tick,
        "first_unfresh_tick": first_fault_tick,
        "faults_latched": [f.name for f in vehicle.Fault if f.value and int(tel[ti["faults_latched"]]) & f.value],
        "rx_counts": ep.rx.counts_dict(), "rx_rejected": ep.rx.rejected, "rx_accepted": ep.rx.accepted,
        "input_rejects": int(tel[ti["input_rejects"]]), "stale_ticks": int(tel[ti["stale_ticks"]]),
        "tasks": tasks.summary(table), "traffic": ep.traffic.to_dict(), "commands": cmd_log,
        "params": params.to_dict(), "bus_lost": bus_lost, "gcs": gcs_stats,
        "link_conflicts": (None if conflicts is None else
                           {"count": conflicts_seen, "first_tick": conflict_tick, **conflicts,
                            "stops_revoked": stops_revoked}),
        "plant_lost_s": plant_lost_s, "max_plant_silence_s": max_silence_s, "failsafe_recoveries": recoveries,
        "log_write_errors": csv.errors.to_dict(),
        "gcs_url": gcs_opts["url"] if gcs_opts else None,
    })
    try:
        write_json(os.path.join(cfg.out_dir, "firmware_result.json"), result)
    except OSError as exc:      # the run is over: say so on stderr, keep the run's own status and reason
        _progress(f"hopfield-auv: warning: cannot write firmware_result.json: {exc.strerror or exc}\n")
    return status, result
