"""Plant node: the NPS AUV with its actuator and sensor models on the CAN bus or MAVLink HIL (one process).

Per tick k (see :mod:`hil_bridge.links.can_link` for the frame protocol): measure the sensors of the
state x_k, send HIL_SYNC + sensor frames, write and flush the CSV row of tick k-1 and the candump log of
every frame so far (while the firmware computes tick k), wait for the actuator frames of tick k
(lockstep: bounded wait; realtime: until the end of the period, Ts / time scale, on the wall clock),
hand the actuators to the actuator model and integrate over [t_k, t_k+1]. So after a crash in tick k the
files are complete up to tick k-1 (every exit path, ``die:N`` included, also writes tick k-1's row). The plant logs every frame on the bus, so ``can.log`` is the whole bus traffic.

``--link pil``: the same loop and CAN endpoint over :class:`hil_bridge.links.serial_bus.SerialFrameBus` (the C
firmware's serial line, TCP 127.0.0.1 ``--hil-port``; the classic frames, ``can.log`` as on CAN).

``--link mavlink``: the same loop over :class:`hil_bridge.links.mavlink_link.PlantMavlinkEndpoint` (listens on
UDP 127.0.0.1 ``--hil-port``); ``hil.tlog`` instead of ``can.log``. The loop talks only to
:class:`hil_bridge.links.endpoint.PlantEndpoint`; what differs between the links is in the endpoint.

A silent firmware (killed, stopped, hung) ends the run within a wall-clock bound
(:meth:`~hil_bridge.nodes.common.NodeConfig.firmware_lost_bound_s`): lockstep, no complete actuator frames
of the tick within ``actuator_timeout_s`` (2 s); realtime, no frame at all from the firmware for
``firmware_lost_s`` (default max(1 s, 10 periods)) while the plant keeps its timer: missed deadlines are
counted, not fatal, until that bound. A plant that was itself late first reads what the firmware sent
meanwhile, so its own stall is not taken for a silent firmware.

Exit status: 0 when the last tick ran and the stop was sent; 1 when the run could not finish (firmware
silent in lockstep, firmware lost, bus lost, firmware never appeared, a second sender on the actuator frames);
128 + signal after SIGINT / SIGTERM (reason ``interrupted by SIGINT``); the one-line reason is printed on stderr
and stored in ``plant_result.json``. A failed log write (CSV, candump, tlog) is counted (``log_write_errors``) and
the run goes on.

A conflict on the actuator frames (a second sender on the firmware's actuator ID, see
:class:`hil_bridge.can.codec.Receiver`) ends the run at that tick with a stop frame and status 1: the plant is the
bench's reference, and a trajectory driven partly by someone other than the firmware under test measures
nothing (the tick's actuators are not applied; the files are complete up to the tick before). Conflicts on the
status and theta frames are counted (``conflicts``) but do not touch the plant.
"""
from __future__ import annotations

import os
import signal
import time

import numpy as np

from hil_bridge.nodes.common import (CsvTicks, Interrupted, NodeConfig, freeze_startup_heap, ignore_stop_signals,
                                     install_stop_signals, open_node_bus, parse_injections, percentiles, write_json)
from hil_bridge.runner import _progress

__all__ = ["run_plant_node", "PLANT_COLUMNS"]


def _columns():
    from sim_plant.auv import INPUT_NAMES, STATE_NAMES
    from sim_plant.sensors import SENSOR_FIELDS
    return (["tick", "t_s"] + [f"plant_{n}" for n in STATE_NAMES] + [f"sens_{n}" for n in SENSOR_FIELDS]
            + [f"applied_{n}" for n in INPUT_NAMES] + ["act_ok", "latency_s", "start_lag_s"])


PLANT_COLUMNS = None  # filled lazily (sim_plant import)


class _Injector:
    """Sensor-frame faults on purpose (see :func:`hil_bridge.nodes.common.parse_injections`)."""

    def __init__(self, specs):
        self.spec = parse_injections(specs)
        self.prev = None   # bytes of the previous tick's sensor frames (for replay)
        self.done = {k: 0 for k in self.spec}

    def _active(self, kind, tick):
        s = self.spec.get(kind)
        return s is not None and tick >= s[0] and (s[1] is None or tick < s[0] + s[1])

    def die_now(self, tick):
        s = self.spec.get("die")
        return s is not None and tick == s[0]

    def sensors_on(self, tick):
        return not self._active("stop-sensors", tick)

    def mutate(self, tick, msgs):
        replay = self._active("replay", tick) and self.prev is not None
        if replay:
            for m, data in zip(msgs, self.prev):
                m.data[:] = data
            self.done["replay"] += 1
        else:
            self.prev = [bytes(m.data) for m in msgs]
        if self._active("corrupt", tick):
            for i, m in enumerate(msgs):
                bit = 24 + (7 * tick + 5 * i) % (8 * len(m.data) - 24)  # a payload bit; CRC byte untouched
                m.data[bit // 8] ^= 1 << (bit % 8)
            self.done["corrupt"] += 1


def _open_endpoint(cfg: NodeConfig):
    """The plant's end of ``cfg.link`` (:class:`~hil_bridge.links.endpoint.PlantEndpoint`), logging every message
    into ``can.log`` (candump) or ``hil.tlog``."""
    if cfg.link == "pil":
        # the C firmware's serial line (host build or the MCU's UART): the DBC's classic frames, framed
        from hil_bridge.can.log import CandumpLog
        from hil_bridge.links.can_link import PlantCanEndpoint
        from hil_bridge.links.serial_bus import SerialFrameBus
        try:
            bus = SerialFrameBus(cfg.hil_port, connect_timeout_s=cfg.start_timeout_s)
        except ConnectionError as exc:
            raise ValueError(str(exc)) from None
        log = CandumpLog(os.path.join(cfg.out_dir, "can.log"))
        return PlantCanEndpoint(bus, log, frames=cfg.can_frames)
    if cfg.link == "can":
        from hil_bridge.can.log import CandumpLog
        from hil_bridge.links.can_link import PlantCanEndpoint
        bus = open_node_bus(cfg.can_interface, cfg.can_channel)
        log = CandumpLog(os.path.join(cfg.out_dir, "can.log"))
        return PlantCanEndpoint(bus, log, frames=cfg.can_frames, auth_key=cfg.can_auth_key(),
                                realtime=cfg.sync == "realtime")
    from hil_bridge.links.mavlink_link import PlantMavlinkEndpoint
    return PlantMavlinkEndpoint(cfg.hil_port, cfg.ts, tlog_path=os.path.join(cfg.out_dir, "hil.tlog"))


def run_plant_node(cfg: NodeConfig) -> tuple:
    """Run the plant node; returns (exit status, result dict). Writes its files into ``cfg.out_dir``.

    Parameters
    ----------
    cfg : NodeConfig
    """
    from hil_bridge.links.endpoint import BusLost
    from hil_bridge.runner import make_plant

    cfg.validate()
    os.makedirs(cfg.out_dir, exist_ok=True)
    inj = _Injector(cfg.inject)
    n = cfg.ticks
    ts = cfg.ts
    lockstep = cfg.sync == "lockstep"
    _, _, act_timeout = cfg.timeouts()
    period = cfg.period_s
    fw_lost_s = cfg.firmware_lost_bound_s()
    max_silence_s = 0.0
    result = {"node": "plant", "link": cfg.link, "sync": cfg.sync, "ts_s": ts, "time_scale": cfg.time_scale, "ticks_planned": n,
              "inject": cfg.inject, "pid": os.getpid()}
    status, reason = 1, ""
    plant, sensor_model = make_plant(2.0)
    sens = np.zeros(14)
    row = np.zeros(len(_columns()))
    latencies, lags, missed = [], [], 0
    k_done = 0
    wall0 = time.perf_counter()
    t_first = t_last = None
    ep = _open_endpoint(cfg)
    csv = CsvTicks(os.path.join(cfg.out_dir, "plant_ticks.csv"), _columns())
    every = max(1, n // 20)
    pending = []  # the previous tick's CSV row, written while the firmware computes the next tick

    def flush_prev():
        # the bus log first: a kill between the two leaves the log ahead of the CSV, never behind it (every
        # CSV row's actuator frames are on disk)
        ep.flush_log()
        if pending:
            csv.write(pending.pop())

    try:
        install_stop_signals()
        freeze_startup_heap()      # no 40 ms full collection of the start-up heap inside the run
        if not ep.wait_firmware(cfg.start_timeout_s):
            raise BusLost(f"no firmware status frame within {cfg.start_timeout_s:g} s (firmware not running?)")
        ep.flush_log()
        t0 = time.perf_counter() + (0.0 if lockstep else 2 * period)
        t_heard = time.perf_counter()      # wall time a frame of the firmware was last accepted
        acc_heard = ep.rx.accepted
        for k in range(n):
            if inj.die_now(k):
                flush_prev()
                os.kill(os.getpid(), signal.SIGKILL)
            if not lockstep:
                t_start = t0 + k * period
                wait = t_start - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                lags.append(time.perf_counter() - t_start)
            x = plant.x
            sensor_model.measure(x, ts_s=ts, out=sens)
            row[0] = k
            row[1] = k * ts
            row[2:14] = x
            row[14:28] = sens
            sensors_on = inj.sensors_on(k)
            if not sensors_on:
                inj.done["stop-sensors"] += 1
            ep.send_tick(k, sens, reset=k == 0, send_sensors=sensors_on, mutate=inj.mutate)
            if k == 0:
                t_first = ep.t_sensors_sent
            flush_prev()
            if lockstep:
                ok = ep.wait_actuators(k, time.perf_counter() + act_timeout)
                if not ok:
                    reason = (f"no complete actuator frames for tick {k} within {act_timeout:g} s "
                              f"(firmware lost?)")
                    break
            else:
                ok = ep.wait_actuators(k, t0 + (k + 1) * period)
                if not ok:
                    missed += 1
                now = time.perf_counter()
                if ep.rx.accepted != acc_heard:
                    t_heard, acc_heard = now, ep.rx.accepted
                max_silence_s = max(max_silence_s, now - t_heard)
                if now - t_heard > fw_lost_s:
                    reason = (f"firmware lost: no frame from the firmware for {now - t_heard:.1f} s (> "
                              f"{fw_lost_s:g} s) at tick {k}; {missed} deadlines missed")
                    break
            conflict = ep.actuator_conflict()
            if conflict is not None:
                reason = (f"a second sender on the actuator frames ({conflict}): run ended at tick {k}, its actuators "
                          f"not applied")
                ep.send_stop(k + 1)
                break
            lat = ep.t_actuators_done - ep.t_sensors_sent if ok else float("nan")
            if ok:
                latencies.append(lat)
            row[28:33] = plant.command(ep.actuators)
            plant.step(ts)
            row[33] = 1.0 if ok else 0.0
            row[34] = lat
            row[35] = lags[-1] if lags else 0.0
            pending.append(row.tolist())
            k_done = k + 1
            t_last = time.perf_counter()
            if cfg.progress and (k + 1) % every == 0:
                cfg.progress = _progress(f"\r  plant tick {k + 1}/{n}")
        else:
            flush_prev()
            ep.send_stop(n)
            status, reason = 0, f"run complete: {n} ticks"
        # collect the last status/theta frames still on their way: until the bus is quiet for 50 ms (under
        # load the firmware's last frames can trail its actuators by more than one short wait)
        try:
            ep.drain(timeout=0.05 if status == 0 else 0.0, quiet_s=0.05 if status == 0 else 0.0)
        except BusLost:
            if status != 0:
                raise
            # after the stop a firmware on a point-to-point line (pil) ends and closes it: not a lost bus
        ep.flush_log()
    except BusLost as exc:
        reason = f"{exc} (after tick {k_done - 1})" if k_done else str(exc)
        status = 1
    except Interrupted as exc:
        ignore_stop_signals()
        status, reason = 128 + exc.signum, f"interrupted by {exc.name} after tick {k_done - 1}"
    finally:
        ignore_stop_signals()
        if cfg.progress:
            _progress("\n")
        try:
            flush_prev()
        except Exception:
            pass
        csv.close()
        try:
            ep.close()
        except Exception:
            pass
    wall = time.perf_counter() - wall0
    run_s = (t_last - t_first) if (t_first is not None and t_last is not None and k_done > 1) else float("nan")
    lag_arr = np.asarray(lags)
    result.update({
        "exit_status": status, "reason": reason, "ticks_done": k_done, "wall_s": wall,
        "ticks_per_s": (k_done - 1) / run_s if run_s == run_s and run_s > 0 else None,
        "latency": percentiles(latencies), "missed_deadlines": missed,
        "jitter": ({"start_lag": percentiles(lags), "period_std_ms": 1e3 * float(np.std(np.diff(lag_arr)))
                    if lag_arr.size > 2 else None} if lags else None),
        "rx_counts": ep.rx.counts_dict(), "traffic": ep.traffic.to_dict(),
        **ep.result_extra(),
        "injected": inj.done,
        "firmware_lost_s": fw_lost_s, "max_firmware_silence_s": max_silence_s,
        "log_write_errors": {"count": csv.errors.count + ep.log_errors.count,
                             "first": csv.errors.first or ep.log_errors.first},
        "actuator_model": {"nonfinite_count": int(plant.actuators.nonfinite_count),
                           "saturated_count": int(plant.actuators.saturated_count)},
    })
    try:
        write_json(os.path.join(cfg.out_dir, "plant_result.json"), result)
    except OSError as exc:      # the run is over: say so on stderr, keep the run's own status and reason
        _progress(f"hopfield-auv: warning: cannot write plant_result.json: {exc.strerror or exc}\n")
    return status, result
