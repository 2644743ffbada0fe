"""``--link pil``: the mission with the C firmware as its own process on a serial line, and the plant node.

:func:`run_mission_pil` builds the C firmware of the run for its board (``MissionConfig.board``, resolved from
the target registry: ``c-f32`` on ``mps2-an386``, the Cortex-M4F; ``c-fx32`` on ``mps2-an385``, the Cortex-M3, or
``mps2-an386``; ``host``: the host executable of :mod:`hil_bridge.pil.host`), starts it (:func:`start_firmware`:
QEMU with the board's UART, or the host executable, listening on 127.0.0.1, a free port), starts the plant node
(``hopfield-auv plant --link pil --hil-port P``: the CAN endpoint over
:class:`~hil_bridge.links.serial_bus.SerialFrameBus`), bounds every wait, stops both by PID at the end and writes
the run directory:

- the plant node's files: ``plant_ticks.csv``, ``plant_result.json``, ``can.log`` (every frame on the line);
- ``firmware_ticks.csv``: the firmware's log as the plant received it (:func:`firmware_log`): per tick the
  actuator frames of the tick, the status and theta last received (mode, faults, overflow count, estimates); the
  other telemetry columns are NaN (the C firmware reports them in no frame);
- ``firmware_report.txt``: the firmware's bench lines (``fw-budget``, ``fw-rx``, ``fw-end``, ``fw-fault``; stderr of
  the host build, semihosting of the board), parsed into ``firmware_result.json``;
- on a board: ``fw.elf`` and ``fw.map`` (the cross build), ``budgets.json`` (:func:`run_budgets`: flash, RAM,
  stack high-water mark, instructions per step mean and worst, CPU share at 400 Hz on 168 MHz, each against its
  goal; also ``summary["budgets"]``), QEMU's ``qemu.log``, ``qemu-guest.log`` and ``semihost.txt``;
- ``summary.json``, ``ticks.csv`` (with the replayed telemetry) and the figures, as a CAN run. The frames carry only part of the firmware's
  telemetry; the path metrics and figures come from a replay (:func:`replay`): the Python firmware of the same
  target stepped on the sensors the plant sent. They are used only when the replay's actuators, after the trip
  over the wire, equal the actuators the C firmware sent, bit for bit (``summary["replay"]`` says so); otherwise
  the summary has ``metrics_error`` and no figures.

A firmware that never answers (killed, hung, faulted): the plant times out (or sees the line closed) with its
one-line reason, a board's fault line (CFSR, HFSR, PC) is the firmware's reason, a firmware that does not end by
itself is stopped by PID, the files are kept to the last good tick and the run exits non-zero.
"""
from __future__ import annotations

import math
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

__all__ = ["check_target", "start_firmware", "firmware_log", "replay", "run_mission_pil", "run_budgets", "PIL_FILES",
           "BUDGETS_FILE"]

#: the budgets of a board run (:func:`run_budgets`)
BUDGETS_FILE = "budgets.json"
#: the files a PIL run adds to a CAN run's (a board run: also QEMU's logs and the firmware's ELF and map)
PIL_FILES = ("firmware_report.txt", BUDGETS_FILE, "fw.elf", "fw.map", "semihost.txt", "qemu.log", "qemu-guest.log")


def check_target(target) -> None:
    """ValueError (one line) unless ``target`` has a C build (the C-shell targets; a registry ``board``)."""
    if not (target.c_shell or target.board):
        from firmware_py.targets.registry import TARGETS
        names = ", ".join(t.name for t in TARGETS.values() if t.c_shell or t.board)
        raise ValueError(f"--link pil runs the C firmware: --target {target} has no C build (use {names})")


def start_firmware(cfg, run_dir, *, test_defines=()):
    """Build and start the firmware of ``cfg`` (a NodeConfig) on its board (``cfg.board``, resolved by the
    MissionConfig: an emulated board of the target registry, or ``host``); returns a
    :class:`~hil_bridge.pil.host.FirmwareProcess` listening on 127.0.0.1.

    On a board the process also has ``build`` (the :class:`~hil_bridge.pil.build.BuildResult`: sizes, ELF, map);
    the ELF and map file are copied into ``run_dir``. ``test_defines``: extra ``NAME=VALUE`` defines of the
    board build (the tests' fault and hang hooks of ``fw_node.c``, never in a normal run).
    """
    from firmware_py.targets.registry import HOST_BOARD
    if (cfg.board or HOST_BOARD) != HOST_BOARD:
        return _start_mcu(cfg, run_dir, test_defines=test_defines)
    from hil_bridge.pil.host import build_host, start_host
    fp = start_host(build_host(cfg), run_dir)
    fp.build = None
    return fp


#: idle polls per second of the mps2 boards' plat_getc (it sleeps up to one SysTick wrap, 0.67 s, for a byte)
MCU_IDLE_POLLS_PER_S = 2
#: the board build's lockstep waits (ms): at least 2 idle polls after the tick's HIL_SYNC and 4 without one, so
#: that at least one whole SysTick period (0.67 s) passes before the firmware steps without sensors (the first
#: poll may end at once); a plant that is alive answers far sooner, so lockstep stays deterministic
MCU_WAITS_MS = {"FW_SENSOR_WAIT_MS": 1000, "FW_TICK_TIMEOUT_MS": 2000}
#: the f32 build's extra flag on the board: a float promoted to double is a compile error (single precision only)
F32_CFLAGS = ("-Wdouble-promotion",)


def _start_mcu(cfg, run_dir, *, test_defines=()):
    """The cross-built firmware in QEMU on ``cfg.board`` (:mod:`hil_bridge.pil.build`, :mod:`hil_bridge.pil.qemu`);
    the ELF and map file are copied into the run directory; ``.build`` is the build's sizes."""
    import tempfile

    from firmware_py.design.fw_image import write_firmware_image
    from firmware_py.targets.fw_host import BUILD_DEFINES, BUILD_SOURCES, image_build
    from hil_bridge.nodes.common import build_firmware
    from hil_bridge.pil import build as mcu_build
    from hil_bridge.pil import qemu
    from hil_bridge.pil.host import C_DIR, node_defines

    from hil_bridge.pil import toolchain

    board = mcu_build.get_board(cfg.board)
    # every tool first (one line naming the package, exit 2), before the run builds anything
    why = toolchain.missing()
    if why:
        raise toolchain.ToolchainError(why)
    _, _, fw = build_firmware(cfg)
    with tempfile.TemporaryDirectory(prefix="fw_image_") as tmp:
        write_firmware_image(fw, tmp)
        build = image_build(tmp)
        defines = [f"{k}={v}" for k, v in {**node_defines(cfg), **MCU_WAITS_MS}.items()] + [
            f"FW_IDLE_POLLS_PER_S={MCU_IDLE_POLLS_PER_S}"]
        sources = [C_DIR / "main.c", C_DIR / "fw_node.c", *(C_DIR / s for s in BUILD_SOURCES[build]),
                   pathlib.Path(tmp) / "fw_image.c"]
        res = mcu_build.build(sources, [tmp], board, defines=[*defines, *test_defines],
                              extra_cflags=(BUILD_DEFINES[build], *(F32_CFLAGS if build == "F32" else ())))
    res.copy_into(run_dir)
    fp = qemu.start_qemu(res.elf, board, run_dir)
    fp.build = res
    return fp


def firmware_log(can_log_path, n_ticks: int):
    """(columns, rows) of the firmware's per-tick log as the plant received it, from the run's ``can.log``.

    Row k: tick k, ``fresh`` 1 when every actuator frame of tick k arrived, the actuators of tick k (NaN if
    missing), and the telemetry columns the frames carry (mode, fault bits, overflow count, the 12 estimates,
    the actuators) as last received by tick k; NaN for the others.
    """
    import can

    from firmware_py.vehicle import TELEMETRY_FIELDS
    from hil_bridge.can.codec import _F32, _U32, GROUP_FIELDS, group_layouts
    from hil_bridge.can.e2e import tick_delta
    from hil_bridge.nodes.firmware_node import firmware_columns

    cols = firmware_columns()
    ti = {n: i for i, n in enumerate(TELEMETRY_FIELDS)}
    rows = np.full((n_ticks, len(cols)), np.nan)
    rows[:, 0] = np.arange(n_ticks)
    rows[:, 1] = 0.0
    lay_by_id = {}
    for g in ("actuator", "status", "theta"):
        for lay in group_layouts(g, frames="classic"):
            lay_by_id[lay.frame_id] = (g, lay)
    rx = {g: {} for g in ("actuator", "status", "theta")}     # full tick -> {field: value}
    ref = dict.fromkeys(rx, 0)                                # 12-bit ticks unwrapped in arrival order
    if not os.path.exists(can_log_path):
        return cols, rows[:0]
    for msg in can.LogReader(str(can_log_path)):
        if not msg.is_rx or msg.arbitration_id not in lay_by_id:
            continue
        g, lay = lay_by_id[msg.arbitration_id]
        data = bytes(msg.data)
        if len(data) != lay.length:
            continue
        raw = int.from_bytes(data, "little")
        tick = ref[g] + tick_delta((raw >> 12) & 0xFFF, ref[g])
        ref[g] = max(ref[g], tick)
        vals = {}
        for s in lay.signals:
            r = (raw >> s.start) & s.mask
            if s.name == "fw_tick_hi":
                continue
            name = GROUP_FIELDS[g][s.field_index]
            if s.is_float:
                vals[name] = _F32.unpack(_U32.pack(r))[0]
                continue
            if s.signed and r >> (s.length - 1):
                r -= 1 << s.length
            vals[name] = r * s.scale + s.offset
        rx[g].setdefault(tick, {}).update(vals)
    act_fields = GROUP_FIELDS["actuator"]
    status, theta = {}, {}
    for k in range(n_ticks):
        a = rx["actuator"].get(k)
        if a is not None and len(a) == len(act_fields):
            for j, f in enumerate(act_fields):
                rows[k, 2 + j] = a[f]
                rows[k, 7 + ti[f"act_{f}"]] = a[f]
            rows[k, 1] = 1.0
        status.update(rx["status"].get(k, {}))
        theta.update(rx["theta"].get(k, {}))
        rows[k, 7 + ti["tick"]] = k
        for f, tf in (("mode", "mode"), ("fault_bits", "faults_active"), ("overflow_count", "overflow_count")):
            if f in status:
                rows[k, 7 + ti[tf]] = status[f]
        for f, v in theta.items():
            ch, _, p = f.partition("_")
            rows[k, 7 + ti[f"{dict(course='crs', depth='dep', surge='spd')[ch]}_{p}"]] = v
    return cols, rows


def replay(cfg, sensors, fresh):
    """(actuators as sent on the wire, telemetry) of the Python firmware of ``cfg``'s target stepped on ``sensors``.

    Parameters
    ----------
    cfg : NodeConfig
        The run (target, mission, parameters): the firmware is built as the nodes build it.
    sensors : numpy.ndarray
        (n, 14) sensors as the plant measured them (``plant_ticks.csv``); each goes through one trip over the wire
        (:func:`hil_bridge.can.codec.quantize`, the target's conversions) before the step.
    fresh : numpy.ndarray
        (n,) bool: the tick's sensors reached the firmware.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        (n, 5) actuators after the trip back, (n, len(TELEMETRY_FIELDS)) telemetry.
    """
    from firmware_py import vehicle
    from hil_bridge.can.codec import quantize, wire_real
    from hil_bridge.nodes.common import MISSION_COMMANDS, build_firmware

    real = wire_real(cfg.target)
    _, _, fw = build_firmware(cfg)
    n = len(sensors)
    act_out = np.zeros((n, 5))
    tel = np.zeros((n, len(vehicle.TELEMETRY_FIELDS)))
    s = np.zeros(14)
    act = np.zeros(5)
    for k in range(n):
        quantize("sensor", sensors[k], out=s, rx_real=real)
        ok = bool(fresh[k]) and not np.isnan(s).any()
        for tick, name, value in MISSION_COMMANDS:
            if tick == k:
                vehicle.command(fw, name, value)
        vehicle.step(fw, s, ok, act)
        quantize("actuator", act, out=act_out[k], tx_real=real)
        tel[k] = fw.telemetry
    return act_out, tel


def _write_csv(path, cols, rows):
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(map(repr, r.tolist())) + "\n")


def run_mission_pil(mc, *, out_dir: str, progress: bool = True, plots: bool = True, timeout_s: float | None = None,
                    node_options: dict | None = None, test_defines=()) -> dict:
    """Fly the mission ``mc`` (a MissionConfig with ``link="pil"``) with the C firmware process and the plant node.

    Parameters
    ----------
    mc : MissionConfig
    out_dir : str
        Run directory (created; an earlier run's files removed).
    progress, plots : bool
        Progress on stderr; the mission figures.
    timeout_s : float, optional
        Bound on the whole run (default 60 s + 20 ms per tick).
    node_options : dict, optional
        Further NodeConfig settings of the plant (``actuator_timeout_s``, ``start_timeout_s``, ``inject``).
    test_defines : sequence of str, optional
        Extra defines of the board build (the tests' fault / hang hooks, :func:`start_firmware`).

    Returns
    -------
    dict
        The summary (``summary.json``), ``exit_status`` 0 when the mission was flown as asked.
    """
    from hil_bridge.can.hub import stop_process
    from hil_bridge.links.can_link import bus_load
    from hil_bridge.nodes.common import NodeConfig, write_json
    from hil_bridge.nodes.orchestrator import (RUN_FILES, clear_run_files, load_run, mission_completion,
                                               node_command, node_error_reason)
    from hil_bridge.pil.host import REPORT_FILE, parse_report
    from hil_bridge.scenarios.missions import mission_metrics

    check_target(mc.target)
    opts = dict(node_options or {})
    inject = list(opts.pop("inject", ()))
    cfg = NodeConfig(mc, out_dir=os.path.abspath(out_dir), inject=inject, **opts).validate()
    os.makedirs(cfg.out_dir, exist_ok=True)
    clear_run_files(cfg.out_dir)
    for name in PIL_FILES:
        if os.path.isfile(os.path.join(cfg.out_dir, name)) and name not in RUN_FILES:
            os.remove(os.path.join(cfg.out_dir, name))
    n = cfg.ticks
    on_board = cfg.board not in (None, "host")
    if timeout_s is None:
        # QEMU runs 30..100 ticks/s on a loaded 2-core machine, the host build several hundred
        timeout_s = 60.0 + (0.05 if on_board else 0.02) * n
    t_start = time.perf_counter()
    try:
        fp = start_firmware(cfg, cfg.out_dir, test_defines=test_defines)
    except RuntimeError as exc:
        raise ValueError(str(exc)) from None
    plant = None
    plant_status = fw_status = None
    timed_out = False
    try:
        cfg.hil_port = fp.port
        env = dict(os.environ)
        env.setdefault("MPLBACKEND", "Agg")
        with open(os.path.join(cfg.out_dir, "plant.err"), "wb") as fh:
            plant = subprocess.Popen(node_command("plant", cfg), env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=fh, close_fds=True)
            write_json(os.path.join(cfg.out_dir, "pids.json"), {"plant": plant.pid, "firmware": fp.pid})
            deadline = t_start + timeout_s
            shown = -1
            plant_done_at = None
            while True:
                plant_status, fw_status = plant.poll(), fp.poll()
                now = time.perf_counter()
                if plant_status is not None and fw_status is not None:
                    break
                if plant_status is not None:
                    # the plant has ended: the firmware gets its plant-lost bound plus a margin, then it is stopped
                    plant_done_at = plant_done_at or now
                    if now - plant_done_at > cfg.plant_lost_s + 5.0:
                        break
                if now > deadline:
                    timed_out = True
                    break
                if progress:
                    k = _ticks_written(os.path.join(cfg.out_dir, "plant_ticks.csv"))
                    if k != shown:
                        sys.stderr.write(f"\r  PIL lockstep: tick {k}/{n} ({100 * k // max(1, n)} %)")
                        sys.stderr.flush()
                        shown = k
                time.sleep(0.1)
    finally:
        stopped = {"plant": plant is not None and plant.poll() is None, "firmware": fp.poll() is None}
        plant_status = stop_process(plant)
        fp.stop()
        fw_status = fp.poll()
        if progress:
            sys.stderr.write("\n")
    wall = time.perf_counter() - t_start
    lines = fp.report_lines()
    if on_board:        # the board's bench lines came over semihosting: the same file as the host build's
        pathlib.Path(cfg.out_dir, REPORT_FILE).write_text("".join(ln + "\n" for ln in lines), encoding="utf-8")
    report = parse_report(lines)
    end = report.get("fw-end", {})
    cols, rows = firmware_log(os.path.join(cfg.out_dir, "can.log"), n)
    import json
    try:
        with open(os.path.join(cfg.out_dir, "plant_result.json"), encoding="utf-8") as fh:
            pres = json.load(fh)
    except (OSError, ValueError):
        pres = {}
    k_done = int(pres.get("ticks_done") or 0)
    _write_csv(os.path.join(cfg.out_dir, "firmware_ticks.csv"), cols, rows[:k_done])
    from firmware_py.vehicle import Mode
    last_mode = rows[k_done - 1, 7 + 3] if k_done else float("nan")
    rx = report.get("fw-rx", {})
    fres = {"node": "firmware", "link": "pil", "target": str(cfg.target), "ts_s": cfg.ts, "ticks_planned": n,
            "pid": fp.pid, "exit_status": fw_status, "reason": _fault_reason(lines) or end.get("reason") or (
                f"killed by signal {-fw_status}" if isinstance(fw_status, int) and fw_status < 0 else "") or (
                "did not end by itself (hung or still waiting): stopped by the bench by PID" if stopped["firmware"]
                else ""),
            "ticks_done": k_done, "final_mode": Mode(int(last_mode)).name if last_mode == last_mode else None,
            "rx_counts": {k: v for k, v in rx.items() if not k.startswith("link_")},
            "serial_line": {k[5:]: v for k, v in rx.items() if k.startswith("link_")},
            "budget": report.get("fw-budget"), "report": fp.report_lines()[-20:],
            "params": cfg.run.param_table().to_dict(), "commands": []}
    write_json(os.path.join(cfg.out_dir, "firmware_result.json"), fres)
    res, pres, fres = load_run(cfg.out_dir)
    p = fres.get("params", {})
    summary = {"mission": mc.mission, "target": mc.target.name, "link": "pil", "ticks": res.ticks, "ts_s": cfg.ts,
               "duration_s": cfg.duration}
    rx_clean = fres["rx_counts"].get("accepted") == 9 * res.ticks + 1 and not any(
        v for k, v in fres["rx_counts"].items() if k != "accepted")
    try:
        if not res.ticks:
            raise ValueError("no tick ran")
        # the firmware's telemetry from the replay of the Python firmware, when it flew exactly as the C one
        act_rp, tel_rp = replay(cfg, res.sensors, np.full(res.ticks, rx_clean))
        same = bool(np.array_equal(act_rp, res.actuators))
        summary["replay"] = {"target": mc.target.name, "actuators_identical": same, "sensors_all_fresh": rx_clean,
                             "what": "the path metrics and figures use the telemetry of the Python firmware of the "
                                     "target replayed on the plant's sensors, valid because its actuators equal "
                                     "the C firmware's bit for bit"}
        if not same:
            bad = int(np.argmax(np.any(act_rp != res.actuators, axis=1)))
            raise ValueError(f"the replayed firmware's actuators differ from the C firmware's from tick {bad}: "
                             f"only the frames' telemetry is known")
        res.telemetry = tel_rp
        with np.errstate(all="ignore"):
            m = mission_metrics(res, p.get("PF_R0", 0.0))
        summary.update(m)
    except (ValueError, IndexError, KeyError) as exc:
        summary["metrics_error"] = f"{type(exc).__name__}: {exc}"
    summary["gains"] = {"kx": p.get("PF_KX"), "ky": p.get("PF_KY"), "kpsi": p.get("PF_KPSI"), "kz": p.get("PF_KZ"),
                        "look_ahead_ft": p.get("PF_R0")}
    summary["wall_time_s"] = wall
    summary["ticks_per_s"] = pres.get("ticks_per_s")
    budget = report.get("fw-budget") or {}
    steps = budget.get("steps") or 0
    summary["budget"] = dict(budget, instr_mean=(budget.get("instr_sum", 0) / steps if steps else None))
    if on_board:
        summary["budgets"] = run_budgets(cfg, lines, fp)
        write_json(os.path.join(cfg.out_dir, BUDGETS_FILE), summary["budgets"])
    traffic = pres.get("traffic", {"frames": 0, "classic_frames": 0, "fd_frames": 0, "bits_worst": 0})
    bus_s = max(res.ticks, 1) * cfg.ts
    statuses = {"plant": plant_status, "firmware": fw_status}
    reasons = {"plant": node_error_reason(cfg.out_dir, "plant", pres), "firmware": fres.get("reason", "")}
    summary["link"] = {"name": "pil", "sync": "lockstep", "runner": "qemu" if on_board else "host",
                       "board": cfg.board,
                       "bus": {"interface": "serial-frames", "channel": f"127.0.0.1:{fp.port}"},
                       "frame_set": "classic", "frames": traffic, "bus_time_s": bus_s,
                       "bus_load": bus_load(traffic, bus_s), "latency_ms": pres.get("latency"),
                       "rx_counts": {"firmware": fres.get("rx_counts"), "plant": pres.get("rx_counts")},
                       "serial_line": fres.get("serial_line"), "final_mode": fres.get("final_mode"),
                       "nodes": {k: {"exit_status": statuses[k], "reason": reasons[k],
                                     "stopped_by_bench": stopped[k]} for k in statuses},
                       "timed_out": timed_out}
    # a process the bench had to stop failed, whatever its exit status (QEMU exits 0 on SIGTERM)
    failing = [k for k in ("plant", "firmware") if statuses[k] != 0 or stopped[k]]
    node_reasons = [f"{k} node: {reasons[k] or f'exit status {statuses[k]}'}" for k in failing]
    if timed_out:
        completed, why = False, f"run timed out after {timeout_s:g} s (processes stopped by PID)"
    else:
        completed, why = mission_completion(nodes_ok=not failing, final_mode=fres.get("final_mode"),
                                            resolve_time_s=summary.get("resolve_time_s"), ticks=res.ticks,
                                            ticks_planned=n, node_reasons=node_reasons)
        if not failing and "metrics_error" in summary:
            # the path metrics need telemetry the C firmware sends in no frame (range, reference, counters): the
            # verdict is the nodes' (both ended normally, every tick ran, the firmware ended in MISSION)
            completed = fres.get("final_mode") == "MISSION" and res.ticks >= n
            why = (f"mission flown over PIL: {res.ticks} ticks, ended in {fres.get('final_mode')} (path metrics: "
                   f"the firmware's telemetry is not on the serial line)")
    summary.update({"completed": completed, "reason": why, "startup_failed": res.ticks == 0 and not completed})
    summary["exit_status"] = 0 if completed else 1
    out_files = [os.path.join(cfg.out_dir, f) for f in ("can.log", REPORT_FILE)]
    if on_board:
        out_files += [os.path.join(cfg.out_dir, f) for f in (BUDGETS_FILE, fp.build.elf.name, fp.build.map.name)]
    if res.ticks:
        from hil_bridge.plots.mission_plots import write_csv
        out_files.append(write_csv(res, os.path.join(cfg.out_dir, "ticks.csv")))
        if plots and "metrics_error" not in summary and all(
                isinstance(v, float) and math.isfinite(v) for v in (summary.get("range_ft") or {}).values()
                if v is not None):
            from hil_bridge.plots.mission_plots import plot_mission
            out_files += plot_mission(res, summary, cfg.out_dir)
    out_files.append(os.path.join(cfg.out_dir, "summary.json"))
    summary["files"] = out_files
    write_json(os.path.join(cfg.out_dir, "summary.json"), summary)
    return summary


def _fault_reason(lines) -> str:
    """The board's fault line (``fw-fault hardfault cfsr=... hfsr=... pc=...``) as a reason, or ''."""
    from hil_bridge.pil.budgets import describe_fault, find_fault
    f = find_fault(lines)
    return f"the MCU faulted: {describe_fault(f)}" if f is not None else ""


def run_budgets(cfg, lines, fp) -> dict:
    """The budgets of a board run (``budgets.json``, ``summary["budgets"]``): the firmware's budget line and the
    ELF's sizes against the goals (:func:`hil_bridge.pil.budgets.budgets`), with the board, target and build.

    The 10 000 instructions per step goal is the f32 build's on the Cortex-M4F (issue 14); the others report
    their instruction counts with no goal. A malformed budget line leaves only the sizes, with ``budget_error``.
    """
    from hil_bridge.pil.budgets import budgets, find_budget
    err = None
    try:
        b = find_budget(lines)
    except ValueError as exc:
        b, err = None, str(exc)
    goal = cfg.target.is_float and fp.build.board.fpu
    out = {"board": fp.build.board.name, "cpu": fp.build.board.cpu, "target": cfg.target.name,
           **budgets(b, fp.build, instr_goal=goal, guest_log_lines=fp.guest_log_lines())}
    if b is None:
        out["budget_error"] = err or "the firmware reported no budget line (it did not reach its end)"
    return out


def _ticks_written(path) -> int:
    try:
        with open(path, "rb") as fh:
            return max(0, fh.read().count(b"\n") - 1)
    except OSError:
        return 0
