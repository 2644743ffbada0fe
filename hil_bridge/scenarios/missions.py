"""The thesis's AUV missions (ch. IV.D.4): Table 4-4 schedule and Table 4-5 waypoints, with metrics.

:func:`run_mission` builds the parameter table (defaults: the improved run, Ky 0.1, K_psi 0.63), the
mission store, the vehicle image (initial theta from the identified first-order models of
:func:`hil_bridge.scenarios.sysid_study.initial_channel_models` with bow = -stern, or the thesis's fits),
the plant (NPS AUV at trim, 2 ft/s, at the origin heading north) and runs the lockstep runner:
tick 0 boots the firmware (BOOT -> STANDBY), tick 1 arms and starts the MISSION (mission time 0).

Metrics (:func:`mission_metrics`, over the MISSION ticks):

- ``range_ft``: horizontal distance vehicle -> reference point (AUVPATH1.M's R): mean, max, p95, and
  mean/max after ``resolve_time_s``;
- ``resolve_time_s``: first mission time at which the range is below 5 ft and then stays below 10 ft
  for 20 s (None if never);
- ``depth_err_ft``: |z_ref - z|: mean, max after 60 s, and ``max_after_60s_steady``: the same excluding
  commanded depth changes (reference depth rate != 0) and the 20 s after each;
- ``follow_err_ft``: mean |range to the following point|, the point R0 behind the reference point that
  the vehicle is asked to track (equals the range for R0 = 0);
- ``cross_track_ft``: mean and max distance to the reference path (the polyline of the reference
  point's positions);
- ``saturation_fraction`` per actuator (output at a limit), ``theta_final`` per channel,
  ``theta_max_abs`` per channel, ``faults`` (latched bits by name, counters).
"""
from __future__ import annotations

import json
import math

import numpy as np

from firmware_py import vehicle
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image
from firmware_py.params import ParamTable
from firmware_py.targets.registry import get_target
from hil_bridge.nodes.gcs_host import GcsHost
from hil_bridge.runner import InProcessLink, make_plant, run_lockstep
from hil_bridge.scenarios.config import MISSION_COMMANDS, MISSIONS, MissionConfig, flag_dest, flag_params

__all__ = ["MISSIONS", "mission_params", "build_mission", "run_mission", "mission_metrics", "r0_sweep",
           "resolve_time", "MissionConfig"]


def mission_params(**overrides) -> ParamTable:
    """Parameter table with overrides {PARAM_NAME: value} (None: default); ValueError (the table's reason) if refused."""
    return MissionConfig(params={k: v for k, v in overrides.items() if v is not None}).param_table()


def build_mission(kind: str) -> vehicle.MissionStore:
    """The thesis mission ``schedule`` (Table 4-4, start (20, 20, 20) ft, heading 0) or ``waypoints``."""
    if kind == "schedule":
        return vehicle.MissionStore.schedule(vehicle.thesis_schedule())
    if kind == "waypoints":
        return vehicle.MissionStore.waypoints(vehicle.thesis_waypoints())
    raise ValueError(f"mission must be one of {', '.join(MISSIONS)}, not {kind!r}")


def target_vehicle_image(params: ParamTable, kind: str, ts: float, target: str, models, ticks: int):
    """Design time: the vehicle image of a fixed-point or analog target for one mission.

    The Q formats (fixed point) and volt scales (analog) come from range analysis of a float64 reference
    run of the same mission, in-process, with every channel signal logged (the ``record`` target), as an
    engineer would do before flashing: the image, not the firmware, carries the result.
    """
    import dataclasses

    from firmware_py.design.target_image import build_target_image
    from firmware_py.targets import record

    mission = build_mission(kind)
    ref = build_vehicle_image(params, mission, ts, target="f64", models=_models(models))
    rec = dataclasses.replace(ref, target="record", channels={
        ch: build_target_image(img, "record", capacity=ticks + 10) for ch, img in ref.channels.items()})
    fw = vehicle.init(rec)
    plant, sensors = make_plant(2.0)
    run_lockstep(plant, sensors, fw, ticks=ticks, commands=list(MISSION_COMMANDS))
    chans = {ch: build_target_image(img, target, ranges=record.signals(fw.ch[ch])) for ch, img in ref.channels.items()}
    name = next(iter(chans.values())).target
    return dataclasses.replace(ref, target=name, channels=chans, dtype=np.float64)


def mission_setup(kind: str, ts: float, target="f64", models="identified", params: ParamTable | None = None,
                  ticks: int = 3001):
    """Vehicle image and firmware state of a thesis mission, as every link builds them.

    One construction for the in-process run, the CAN and MAVLink firmware nodes, so a lockstep run over
    any link starts from the identical firmware. Fixed-point and analog targets get their image from a
    float64 reference run of ``ticks`` ticks (:func:`target_vehicle_image`).

    Returns
    -------
    (ParamTable, VehicleImage, VehicleState)
    """
    tgt = get_target(target)
    p = params if params is not None else ParamTable()
    if tgt.is_float:                            # f64, f32 and the C build c-f32
        image = build_vehicle_image(p, build_mission(kind), ts, target=tgt.name, models=_models(models))
    else:
        image = target_vehicle_image(p, kind, ts, tgt.name, models, ticks)
    return p, image, vehicle.init(image)


def _models(which):
    """Channel models: ``identified`` (on the plant, bow = -stern), ``thesis``, a dict or a JSON file of them."""
    if which == "thesis":
        return THESIS_MODELS
    if which == "identified":
        from hil_bridge.scenarios.sysid_study import initial_channel_models
        return initial_channel_models(2.0, bow="opposite")
    if isinstance(which, dict):
        return which
    if not isinstance(which, str):
        raise ValueError(f"models must be 'identified', 'thesis', a dict or a file, not {which!r}")
    with open(which, encoding="utf-8") as fh:       # {channel: [num, den]}, checked by the --models converter
        return {ch: (tuple(map(float, nd[0])), tuple(map(float, nd[1]))) for ch, nd in json.load(fh).items()}


def resolve_time(t, rng, below=5.0, stay=10.0, hold_s=20.0):
    """First t where rng < below and rng stays < stay for hold_s afterwards (None if never)."""
    t = np.asarray(t)
    rng = np.asarray(rng)
    above = rng >= stay
    # index of the next sample >= stay after each sample (n if none)
    n = len(t)
    nxt = np.full(n + 1, n)
    for i in range(n - 1, -1, -1):
        nxt[i] = i if above[i] else nxt[i + 1]
    for i in np.flatnonzero(rng < below):
        j = nxt[i]
        t_end = t[j] if j < n else math.inf
        if t_end - t[i] >= hold_s and (j < n or t[-1] - t[i] >= hold_s):
            return round(float(t[i]), 6)
    return None


def _polyline_distance(px, py, path_x, path_y):
    """Distance of each point (px, py) to the polyline path (vectorised over the path's segments)."""
    ax, ay = path_x[:-1], path_y[:-1]
    bx, by = path_x[1:], path_y[1:]
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    l2[l2 == 0] = 1e-12
    px, py = np.asarray(px, dtype=float), np.asarray(py, dtype=float)
    out = np.empty(len(px))
    for i in range(0, len(px), 64):              # 64 points x the segments at a time (bounded memory)
        qx, qy = px[i:i + 64, None], py[i:i + 64, None]
        s = np.clip(((qx - ax) * dx + (qy - ay) * dy) / l2, 0.0, 1.0)
        out[i:i + 64] = np.sqrt(np.min((ax + s * dx - qx) ** 2 + (ay + s * dy - qy) ** 2, axis=1))
    return out


def mission_metrics(result, r0_ft: float = 0.0) -> dict:
    """Metrics of a mission run (see the module docstring)."""
    tel = result.telem
    mode = tel("mode")
    sel = mode == vehicle.Mode.MISSION
    t = tel("mission_t_s")[sel]
    rng = tel("range_ft")[sel]
    x, y, z = tel("x_ft")[sel], tel("y_ft")[sel], tel("z_ft")[sel]
    rx, ry, rz, rpsi = tel("ref_x_ft")[sel], tel("ref_y_ft")[sel], tel("ref_z_ft")[sel], tel("ref_psi_rad")[sel]
    rzd = tel("ref_zdot_fps")[sel]
    tr = resolve_time(t, rng)
    after = t >= tr if tr is not None else np.zeros(len(t), bool)
    dz = np.abs(rz - z)
    late = t >= 60.0
    changing = np.abs(rzd) > 1e-9
    quiet = late.copy()
    for i in np.flatnonzero(changing):
        quiet &= ~((t >= t[i]) & (t <= t[i] + 20.0))
    fx, fy = rx - r0_ft * np.cos(rpsi), ry - r0_ft * np.sin(rpsi)
    follow = np.hypot(fx - x, fy - y)
    step = max(1, int(round(1.0 / result.ts_s)))     # path sampled at 1 s for the cross-track distance
    ct = _polyline_distance(x[::step], y[::step], rx, ry)
    act = result.actuators[sel]
    p = result.info.get("params", {})
    surf = p.get("ACT_SURF_MAX", 0.4)
    rpm_lo, rpm_hi = p.get("ACT_RPM_MIN", 110.0), p.get("ACT_RPM_MAX", 750.0)
    sat = {
        "stern_rudder": float(np.mean(np.abs(act[:, 0]) >= surf - 1e-9)),
        "stern_planes": float(np.mean(np.abs(act[:, 2]) >= surf - 1e-9)),
        "shaft": float(np.mean((act[:, 4] <= rpm_lo + 1e-9) | (act[:, 4] >= rpm_hi - 1e-9))),
    }
    theta_final, theta_max = {}, {}
    for pre, ch in (("crs", "course"), ("dep", "depth"), ("spd", "surge")):
        th = np.column_stack([tel(f"{pre}_h1"), tel(f"{pre}_k1"), tel(f"{pre}_gp")])[sel]
        theta_final[ch] = [float(v) for v in th[-1]]
        theta_max[ch] = float(np.max(np.abs(th))) if np.all(np.isfinite(th)) else None
    last = result.telemetry[-1]
    ti = vehicle.TELEMETRY_INDEX
    latched = int(last[ti["faults_latched"]])
    return {
        "range_ft": {
            "mean": float(np.mean(rng)), "max": float(np.max(rng)), "p95": float(np.percentile(rng, 95)),
            "mean_before_resolve": float(np.mean(rng[~after])) if np.any(~after) else None,
            "max_before_resolve": float(np.max(rng[~after])) if np.any(~after) else None,
            "mean_after_resolve": float(np.mean(rng[after])) if np.any(after) else None,
            "max_after_resolve": float(np.max(rng[after])) if np.any(after) else None,
        },
        "resolve_time_s": tr,
        "depth_err_ft": {
            "mean": float(np.mean(dz)),
            "max_after_60s": float(np.max(dz[late])) if np.any(late) else None,
            "max_after_60s_steady": float(np.max(dz[quiet])) if np.any(quiet) else None,
        },
        "follow_err_ft": {"mean": float(np.mean(follow)), "max": float(np.max(follow))},
        "cross_track_ft": {"mean": float(np.mean(ct)), "max": float(np.max(ct))},
        "saturation_fraction": sat,
        "theta_final": theta_final,
        "theta_max_abs": theta_max,
        "faults": {
            "latched": [f.name for f in vehicle.Fault if f.value and latched & f.value],
            "active": int(last[ti["faults_active"]]),
            "input_rejects": int(last[ti["input_rejects"]]),
            "watchdog_trips": int(last[ti["watchdog_trips"]]),
            "gp_bound_hits": int(last[ti["gp_bound_hits"]]),
            "sat_freezes": int(last[ti["sat_freezes"]]),
            "overflow_count": int(last[ti["overflow_count"]]),
        },
    }


def run_mission(kind="schedule", ky=None, kpsi=None, kx=None, kz=None, look_ahead=None,
                duration: float = 300.0, ts: float = 0.1, target="f64", link: str = "inproc",
                models="identified", params: ParamTable | None = None, progress: bool = False,
                link_obj=None, commands=(), gcs: dict | None = None):
    """Fly one thesis mission in-process; returns (summary dict, RunResult).

    Parameters
    ----------
    kind : {"schedule", "waypoints"} or MissionConfig
        The mission, or its whole configuration (then the keywords up to ``models`` are not used and the
        ground-station endpoint is the configuration's unless ``gcs`` is given).
    ky, kpsi, kx, kz, look_ahead, duration, ts, target, link, models
        The :class:`~hil_bridge.scenarios.config.MissionConfig` of the run: path-follower overrides (None:
        the table's default), mission length and step (s), any registry target, ``"inproc"``, channel models.
    params : ParamTable, optional
        Full table (the configuration's parameter file, if any, and its overrides are applied on top).
    link_obj : Link, optional
        A link object instead of a new in-process link (fault-injection tests).
    commands : iterable of (tick, name, value)
        Extra operator commands.
    gcs : dict, optional
        Host a ground-station endpoint between the ticks: the checked options of
        :func:`hil_bridge.nodes.gcs_host.gcs_options` (``url``, ``home``, ``signing_key``, ``param_file``).
        It polls before tick k's commands and step and publishes after step k; its counters are ``gcs``
        in the summary. None (default): no endpoint.
    """
    if isinstance(kind, MissionConfig):
        cfg = kind
        gcs = cfg.gcs if gcs is None else gcs
    else:
        gains = {"kx": kx, "ky": ky, "kpsi": kpsi, "kz": kz, "look_ahead": look_ahead}
        cfg = MissionConfig(mission=kind, duration=duration, ts=ts, target=target, link=link, models=models,
                            params={d.name: gains[flag_dest(f)] for f, d in flag_params().items()
                                    if gains[flag_dest(f)] is not None})
    if cfg.link != "inproc":
        raise ValueError(f"run_mission flies in one process; --link {cfg.link} runs the two node processes")
    kind, ts, duration, ticks = cfg.mission, cfg.ts, cfg.duration, cfg.ticks
    p = cfg.param_table(params)        # the parameter file's values (if any), the overrides on top
    p, image, fw = mission_setup(kind, ts, cfg.target, cfg.models, p, ticks)
    plant, sensors = make_plant(2.0)
    lk = link_obj if link_obj is not None else InProcessLink()
    cmds = list(MISSION_COMMANDS) + list(commands)
    host = between = None
    if gcs is not None:
        host = GcsHost(gcs, fw.params, fw, build_mission(kind))

        def between(k, _fw):
            if k > 0:
                host.after(k - 1)          # publish after step k-1, before the poll of tick k
            host.before(k)
    try:
        res = run_lockstep(plant, sensors, fw, lk, ticks=ticks, commands=cmds, progress=progress,
                           between_ticks=between)
        if host is not None:
            host.after(ticks - 1)
    finally:
        if host is not None:
            gcs_stats = host.stats()
            host.close()
    res.info["params"] = p.to_dict()
    summary = {
        "mission": kind, "target": cfg.target.name, "link": lk.name, "ticks": res.ticks, "ts_s": ts,
        "duration_s": duration,
    }
    summary.update(mission_metrics(res, p.get("PF_R0")))
    summary["gains"] = {"kx": p.get("PF_KX"), "ky": p.get("PF_KY"), "kpsi": p.get("PF_KPSI"), "kz": p.get("PF_KZ"),
                        "look_ahead_ft": p.get("PF_R0")}
    summary["models"] = {ch: [list(map(float, n)), list(map(float, d))] for ch, (n, d) in image.models.items()}
    summary["wall_time_s"] = res.wall_s
    summary["ticks_per_s"] = res.ticks_per_s
    if host is not None:
        summary["gcs"] = {"url": gcs["url"], "stats": gcs_stats}
    return summary, res


def r0_sweep(r0_values=(0, 2, 4, 6, 8, 10, 12), kind="waypoints", **kw) -> list:
    """Mission summaries for each following range R0 (ft); ``kind`` a mission name or a MissionConfig."""
    rows = []
    for r0 in r0_values:
        if isinstance(kind, MissionConfig):
            s, _ = run_mission(kind.replace(params={**kind.params, "PF_R0": float(r0)}), **kw)
        else:
            s, _ = run_mission(kind, look_ahead=float(r0), **kw)
        rows.append({"r0_ft": float(r0), "range_mean_ft": s["range_ft"]["mean"],
                     "follow_err_mean_ft": s["follow_err_ft"]["mean"], "cross_track_mean_ft": s["cross_track_ft"]["mean"],
                     "cross_track_max_ft": s["cross_track_ft"]["max"], "range_max_ft": s["range_ft"]["max"]})
    return rows
