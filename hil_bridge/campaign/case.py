"""One campaign case: run i's draws -> a dispersed plant and a firmware build -> one mission -> one row.

This is the reference path of a campaign (any batched or distributed runner must give the same rows):

- plant (:func:`build_plant`): :func:`sim_plant.auv.nps_auv` with the coefficient groups scaled, mass,
  buoyancy, zG, xB; actuators with the drawn lags and rate limits (the thesis limits, node mode); sensors
  with the drawn noise (the run's own seed, :func:`hil_bridge.campaign.draws.sensor_seed`) and a constant
  bias per field; the water current (all in one :func:`plant_settings`, which the batched runner shares); the vehicle at its own trim at 2 ft/s, at
  the drawn initial position and heading. With every parameter nominal it is exactly
  :func:`hil_bridge.runner.make_plant` (the nominal case equals ``run_mission`` tick for tick, a test);
- firmware (:func:`build_firmware`): the :class:`~hil_bridge.scenarios.config.MissionConfig` of the run
  (mission, duration, step, target, the drawn parameter-table values), the identified channel models with
  the drawn gain and pole errors, built by :func:`hil_bridge.scenarios.missions.mission_setup`; estimator
  ``rls`` swaps the channels' estimator, ``fixed`` turns adaptation off (``ADP_MIN_SPEED`` = 5 ft/s, see
  :mod:`hil_bridge.campaign.spec`);
- the mission in process: :func:`hil_bridge.runner.run_lockstep` with the thesis mission commands
  (:func:`run_case`), or a batch of runs at once on the batched plant (:func:`run_batch`, the same rows);
- the row (:func:`case_row`): run id, every draw, the metrics of
  :func:`hil_bridge.scenarios.missions.mission_metrics` flattened (units in the names), failsafe,
  non-finite, the divergence from the nominal run (the same spec with nothing dispersed), failed and why.

:func:`run_batch` is the executor's task (top level, picklable arguments, writes no file);
:func:`replay` reruns one case and writes its full run directory.
"""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from hil_bridge.campaign.batch_runner import METRIC_TELEMETRY as METRIC_TELEMETRY_KEPT
from hil_bridge.campaign.batch_runner import PlantSettings, scalar_plant
from hil_bridge.campaign.batch_runner import run_batch as batch_run
from hil_bridge.campaign.draws import case_values, draw_run, nominal_values, sensor_seed
from hil_bridge.campaign.spec import COEF_GROUPS, FAILURE_BOUNDS, CampaignSpec

__all__ = ["plant_settings", "build_plant", "build_firmware", "run_case", "run_batch", "run_serial", "case_row",
           "failure_of", "nominal_run", "replay", "TRACK_STEP_S", "METRIC_COLUMNS", "DERIVED_COLUMNS"]

#: decimation of the XY track a row carries (``_track_x_ft``, ``_track_y_ft``; for the spaghetti plot)
TRACK_STEP_S = 2.0
#: speed of the initial trim (the thesis missions start at 2 ft/s)
SPEED_FPS = 2.0
#: ``ADP_MIN_SPEED`` of the fixed controller: the table's maximum, above the top speed of the vehicle
FIXED_ADP_MIN_SPEED_FPS = 5.0


def auv_params(values: dict):
    """The dispersed :class:`sim_plant.auv.AuvParams` of a run's ``values`` (nominal when all are nominal)."""
    from sim_plant.auv import nps_auv

    p = nps_auv()
    coef = dict(p.coef)
    for g, names in COEF_GROUPS.items():
        f = float(values[f"{g}_factor"])
        if f != 1.0:
            for n in names:
                coef[n] = coef[n] * f
    for n in list(coef):
        f = float(values[f"coef_{n}_factor"])
        if f != 1.0:
            coef[n] = coef[n] * f
    fx = float(values["crossflow_drag_factor"])
    m = float(values["mass_slug"])
    return dataclasses.replace(p, coef=coef, Cdy=p.Cdy * fx, Cdz=p.Cdz * fx, m_slug=m,
                               W_lb=p.W_lb if m == p.m_slug else m * p.g_fps2, B_lb=float(values["buoyancy_lb"]),
                               zG_ft=float(values["zG_ft"]), xB_ft=float(values["xB_ft"]))


def current_of(values: dict):
    """The run's earth-frame current (N, E, D) ft/s, or None for no current (as make_plant)."""
    from sim_plant.sensors import current_ned

    speed = float(values["current_speed_fps"])
    if speed == 0.0:
        return None
    return current_ned(speed, math.radians(float(values["current_towards_deg"])))


def plant_settings(values: dict, noise_seed: int):
    """The :class:`~hil_bridge.campaign.batch_runner.PlantSettings` of a run's ``values``: the dispersed vehicle
    trimmed at 2 ft/s with its start position and heading, its actuator lags and rate limits, current, sensor
    noise (own seed) and bias. The single case and the batched runner both build their plant from it."""
    from sim_plant.actuators import ActuatorLimits
    from sim_plant.sensors import SENSOR_FIELDS

    lim = ActuatorLimits(surface_rate_rps=float(values["surface_rate_rps"]),
                         rpm_rate_rpm_s=float(values["rpm_rate_rpm_s"]),
                         surface_tau_s=float(values["surface_tau_s"]), rpm_tau_s=float(values["rpm_tau_s"]))
    bias = [float(values[f"bias_{f}"]) for f in SENSOR_FIELDS]
    return PlantSettings(params=auv_params(values), speed_fps=SPEED_FPS,
                         pos0_ft=(float(values["x0_ft"]), float(values["y0_ft"]), float(values["z0_ft"])),
                         psi0_rad=math.radians(float(values["psi0_deg"])), limits=lim,
                         current_ned_fps=current_of(values) or (0.0, 0.0, 0.0),
                         noise_std=[float(values[f"noise_{f}"]) for f in SENSOR_FIELDS],
                         bias=bias if any(b != 0.0 for b in bias) else None, seed=int(noise_seed), h_max_s=0.05)


def build_plant(values: dict, noise_seed: int):
    """(AuvPlant, SensorModel) of a run's ``values`` (the single case's plant)."""
    return scalar_plant(plant_settings(values, noise_seed))


def channel_models(spec: CampaignSpec, values: dict) -> dict:
    """The initial channel models of the run: the spec's (identified or thesis) with the drawn errors."""
    from hil_bridge.scenarios.missions import _models

    out = {}
    for ch, (num, den) in _models(spec.models).items():
        g, a = float(values[f"model_{ch}_gain_factor"]), float(values[f"model_{ch}_pole_factor"])
        out[ch] = (tuple(float(b) * g for b in num), (float(den[0]), float(den[1]) * a))
    return out


def build_firmware(spec: CampaignSpec, values: dict):
    """(MissionConfig, ParamTable, VehicleImage, VehicleState) of a run's ``values``."""
    from firmware_py import vehicle
    from firmware_py.design.image import build_image
    from firmware_py.params import PARAMS
    from hil_bridge.scenarios.config import MissionConfig
    from hil_bridge.scenarios.missions import mission_setup

    nominal = {d.name: d.default for d in PARAMS}
    params = {d.name: float(values[f"param_{d.name}"]) for d in PARAMS
              if float(values[f"param_{d.name}"]) != nominal[d.name]}
    est = values["estimator"]
    if est == "fixed":
        params["ADP_MIN_SPEED"] = FIXED_ADP_MIN_SPEED_FPS
    models = channel_models(spec, values)
    cfg = MissionConfig(mission=spec.mission, duration=spec.duration_s, ts=spec.ts_s, target=values["target"],
                        models=models, params=params)
    p = cfg.param_table()
    # the image depends on the models, the target, the estimator and the rebuild parameters only (the others,
    # gains among them, are picked up from the run's own table): one image per such key and process
    key = (spec.mission, spec.ts_s, cfg.ticks, cfg.target.name, est, spec.rls_p0,
           tuple(sorted((ch, tuple(n), tuple(d)) for ch, (n, d) in models.items())),
           tuple(float(p.values[i]) for i, d in enumerate(PARAMS) if d.rebuild))
    image = _IMAGES.get(key)
    if image is None:
        _p, image, _fw = mission_setup(cfg.mission, cfg.ts, cfg.target, models, p.copy(), cfg.ticks)
        if est == "rls":
            chans = {ch: build_image(dataclasses.replace(img.spec, estimator="rls", rls_p0=spec.rls_p0))
                     for ch, img in image.channels.items()}
            image = dataclasses.replace(image, channels=chans)
        if len(_IMAGES) >= _IMAGES_MAX:
            _IMAGES.clear()
        _IMAGES[key] = image
    return cfg, p, image, vehicle.init(image, params=p)


#: vehicle images of this process (see build_firmware), at most _IMAGES_MAX (a campaign that disperses the
#: models builds one per run)
_IMAGES = {}
_IMAGES_MAX = 64


def _fly(spec: CampaignSpec, values: dict, noise_seed: int):
    """Fly one mission; (RunResult, ParamTable, VehicleImage, MissionConfig)."""
    from hil_bridge.runner import run_lockstep
    from hil_bridge.scenarios.config import MISSION_COMMANDS

    cfg, p, image, fw = build_firmware(spec, values)
    plant, sensors = build_plant(values, noise_seed)
    with np.errstate(all="ignore"):          # a diverging vehicle is a result (non-finite), not an error
        res = run_lockstep(plant, sensors, fw, ticks=cfg.ticks, commands=list(MISSION_COMMANDS))
    res.info["params"] = p.to_dict()
    return res, p, image, cfg


#: the spec fields the nominal run depends on (every field but the dispersion, the failure definition and the
#: run bookkeeping)
NOMINAL_FIELDS = ("mission", "duration_s", "ts_s", "target", "estimator", "models", "rls_p0")
#: nominal runs of this process: the NOMINAL_FIELDS values -> XY (n, 2)
_NOMINAL = {}


def nominal_run(spec: CampaignSpec):
    """The XY track (n, 2) ft of the spec's nominal run (nothing dispersed, no noise), once per process."""
    key = tuple(getattr(spec, f) for f in NOMINAL_FIELDS)
    if key not in _NOMINAL:
        res, *_ = _fly(spec, nominal_values(spec), 0)
        _NOMINAL[key] = res.state[:, 6:8].copy()
    return _NOMINAL[key]


def _f(v) -> float:
    return math.nan if v is None else float(v)


#: columns derived from the draws (after them in a row): the current's components, which a rank correlation can
#: use (a direction in degrees wraps at 360)
DERIVED_COLUMNS = ("current_north_fps", "current_east_fps")
#: metric columns of a row, in order (after run_id, the draws and the derived columns)
METRIC_COLUMNS = DERIVED_COLUMNS + (
    "target", "estimator", "resolved", "resolve_time_s", "range_mean_ft", "range_max_ft", "range_p95_ft",
    "range_mean_after_resolve_ft", "range_max_after_resolve_ft", "follow_err_mean_ft", "cross_track_mean_ft",
    "cross_track_max_ft", "depth_err_mean_ft", "depth_err_max_after_60s_ft", "depth_err_max_after_60s_steady_ft",
    "sat_stern_rudder_pct", "sat_stern_planes_pct", "sat_shaft_pct", "failsafe", "final_mode", "faults_latched",
    "input_rejects", "watchdog_trips", "gp_bound_hits", "sat_freezes", "overflow_count",
    "theta_course_h1", "theta_course_k1", "theta_course_gp", "theta_depth_h1", "theta_depth_k1", "theta_depth_gp",
    "theta_surge_h1", "theta_surge_k1", "theta_surge_gp", "adapting_pct", "nonfinite", "divergence_mean_ft",
    "divergence_max_ft", "failed", "failure_reason")


def failure_of(failure: dict, row: dict) -> tuple:
    """(failed, reason) of a row under the spec's failure definition; reason lists every criterion met."""
    why = []
    if failure.get("failsafe") and row["failsafe"]:
        why.append("failsafe")
    if failure.get("nonfinite") and row["nonfinite"]:
        why.append("nonfinite")
    if failure.get("unresolved") and not row["resolved"]:
        why.append("unresolved")
    for key, col in FAILURE_BOUNDS.items():
        bound = failure.get(key)
        v = row.get(col)
        if bound is not None and v is not None and not math.isnan(float(v)) and float(v) > bound:
            why.append(f"{col} > {bound:g}")
    return bool(why), ";".join(why)


def case_row(spec: CampaignSpec, draws: dict, values: dict, res, p, nominal_xy) -> dict:
    """The row of one run from its RunResult (see :data:`METRIC_COLUMNS`)."""
    from firmware_py import vehicle
    from hil_bridge.scenarios.missions import mission_metrics

    row = dict(draws)
    cur = current_of(values) or (0.0, 0.0, 0.0)
    row["current_north_fps"], row["current_east_fps"] = float(cur[0]), float(cur[1])
    row["target"], row["estimator"] = str(values["target"]), str(values["estimator"])
    xyz = res.track_ft if hasattr(res, "track_ft") else res.state[:, 6:9]
    kept = [res.telem(c) for c in METRIC_TELEMETRY_KEPT]
    finite = all(bool(np.all(np.isfinite(a))) for a in [xyz, res.actuators] + kept)
    with np.errstate(all="ignore"):
        m = mission_metrics(res, p.get("PF_R0"))
    r, d = m["range_ft"], m["depth_err_ft"]
    mode = res.telem("mode")
    row.update({
        "resolved": m["resolve_time_s"] is not None, "resolve_time_s": _f(m["resolve_time_s"]),
        "range_mean_ft": r["mean"], "range_max_ft": r["max"], "range_p95_ft": r["p95"],
        "range_mean_after_resolve_ft": _f(r["mean_after_resolve"]),
        "range_max_after_resolve_ft": _f(r["max_after_resolve"]),
        "follow_err_mean_ft": m["follow_err_ft"]["mean"],
        "cross_track_mean_ft": m["cross_track_ft"]["mean"], "cross_track_max_ft": m["cross_track_ft"]["max"],
        "depth_err_mean_ft": d["mean"], "depth_err_max_after_60s_ft": _f(d["max_after_60s"]),
        "depth_err_max_after_60s_steady_ft": _f(d["max_after_60s_steady"]),
    })
    for k, v in m["saturation_fraction"].items():
        row[f"sat_{k}_pct"] = 100.0 * v
    f = m["faults"]
    row.update({"failsafe": bool(np.any(mode == int(vehicle.Mode.FAILSAFE))),
                "final_mode": vehicle.Mode(int(mode[-1])).name if math.isfinite(mode[-1]) else "?",
                "faults_latched": "|".join(f["latched"]), "input_rejects": f["input_rejects"],
                "watchdog_trips": f["watchdog_trips"], "gp_bound_hits": f["gp_bound_hits"],
                "sat_freezes": f["sat_freezes"], "overflow_count": f["overflow_count"]})
    for ch, th in m["theta_final"].items():
        for name, v in zip(("h1", "k1", "gp"), th):
            row[f"theta_{ch}_{name}"] = float(v)
    row["adapting_pct"] = 100.0 * float(np.mean(res.telem("adapting") > 0.5))
    row["nonfinite"] = not finite
    n = min(len(nominal_xy), len(xyz))
    with np.errstate(all="ignore"):
        dev = np.hypot(*(xyz[:n, :2] - nominal_xy[:n]).T)
    row["divergence_mean_ft"] = float(np.mean(dev))
    row["divergence_max_ft"] = float(np.max(dev))
    row["failed"], row["failure_reason"] = failure_of(spec.failure, row)
    step = max(1, int(round(TRACK_STEP_S / res.ts_s)))
    row["_track_x_ft"] = [float(v) for v in xyz[::step, 0]]
    row["_track_y_ft"] = [float(v) for v in xyz[::step, 1]]
    return row


def run_case(spec: CampaignSpec, run_id: int):
    """Run ``run_id`` of ``spec`` alone: (row, RunResult). The reference every executor must reproduce."""
    draws = draw_run(spec, run_id)
    values = case_values(spec, draws)
    res, p, _image, _cfg = _fly(spec, values, sensor_seed(spec, run_id))
    return case_row(spec, draws, values, res, p, nominal_run(spec)), res


def run_batch(spec: CampaignSpec, run_ids) -> list:
    """Rows of ``run_ids`` (one task of an executor: top level, picklable, writes no file).

    The runs fly at once on the batched plant (:func:`hil_bridge.campaign.batch_runner.run_batch`), each with
    its own firmware state; a row equals the row of :func:`run_case` (``tests/test_campaign_batched.py``).
    """
    from hil_bridge.scenarios.config import MISSION_COMMANDS

    ids = [int(i) for i in run_ids]
    if not ids:
        return []
    nominal_xy = nominal_run(spec)
    cases, settings, fws = [], [], []
    for i in ids:
        draws = draw_run(spec, i)
        values = case_values(spec, draws)
        cfg, p, _image, fw = build_firmware(spec, values)
        cases.append((draws, values, p))
        settings.append(plant_settings(values, sensor_seed(spec, i)))
        fws.append(fw)
    with np.errstate(all="ignore"):          # a diverging vehicle is a result (non-finite), not an error
        recs = batch_run(settings, fws, spec.ticks, commands=list(MISSION_COMMANDS))
    rows = []
    for (draws, values, p), rec in zip(cases, recs):
        rec.info["params"] = p.to_dict()
        rows.append(case_row(spec, draws, values, rec, p, nominal_xy))
    return rows


def run_serial(spec: CampaignSpec, run_ids) -> list:
    """Rows of ``run_ids``, one :func:`run_case` after the other (the reference path of :func:`run_batch`)."""
    return [run_case(spec, int(i))[0] for i in run_ids]


def replay(spec: CampaignSpec, run_id: int, out_dir: str) -> tuple:
    """Rerun case ``run_id`` alone and write its run directory (ticks.csv, the mission figures, summary.json).

    Returns (row, files).
    """
    from hil_bridge.jsonsafe import dump
    from hil_bridge.nodes.orchestrator import clear_run_files
    from hil_bridge.plots.mission_plots import plot_mission, write_csv
    from hil_bridge.scenarios.missions import mission_metrics

    draws = draw_run(spec, run_id)
    values = case_values(spec, draws)
    res, p, image, cfg = _fly(spec, values, sensor_seed(spec, run_id))
    row = case_row(spec, draws, values, res, p, nominal_run(spec))
    os.makedirs(out_dir, exist_ok=True)
    clear_run_files(out_dir)
    summary = {"mission": spec.mission, "target": cfg.target.name, "link": "inproc", "ticks": res.ticks,
               "ts_s": spec.ts_s, "duration_s": spec.duration_s, "run_id": int(run_id), "seed": spec.seed}
    with np.errstate(all="ignore"):
        summary.update(mission_metrics(res, p.get("PF_R0")))
    summary["gains"] = {"kx": p.get("PF_KX"), "ky": p.get("PF_KY"), "kpsi": p.get("PF_KPSI"), "kz": p.get("PF_KZ"),
                        "look_ahead_ft": p.get("PF_R0")}
    summary["models"] = {ch: [list(map(float, n)), list(map(float, d))] for ch, (n, d) in image.models.items()}
    summary["campaign_row"] = {k: v for k, v in row.items() if not k.startswith("_")}
    files = [write_csv(res, os.path.join(out_dir, "ticks.csv"))]
    files += plot_mission(res, summary, out_dir)
    path = os.path.join(out_dir, "summary.json")
    with open(path, "w", encoding="utf-8") as fh:
        dump(summary, fh, indent=1)
    files.append(path)
    return row, files
