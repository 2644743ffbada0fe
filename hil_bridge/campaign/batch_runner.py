"""Batched lockstep runner: B in-process missions at once, one firmware state per run, one batched plant.

Each run has its own :class:`PlantSettings` (AUV parameters, initial state, actuator limits and lag, water
current, sensor noise, bias and seed) and its own firmware state (``firmware_py.vehicle.init(image)`` of any
target; the C builds are the fast ones). The plant, actuators and sensors of all runs are one
:class:`sim_plant.batch.BatchPlant` / :class:`~sim_plant.batch.BatchSensors`; the firmware steps stay one call
per run. The tick order and the command schedule are those of :func:`hil_bridge.runner.run_lockstep` with an
:class:`~hil_bridge.runner.InProcessLink` (sensors measured at tick k, commands of tick k, firmware step k,
actuators to the actuator model, plant advanced by ts), so run i of a batch equals ``run_lockstep`` of
:func:`scalar_plant` ``(settings[i])`` with the same firmware (``tests/test_batch_runner.py``).

Records: ``record="full"`` returns one :class:`hil_bridge.runner.RunResult` per run (every per-tick array);
``record="metrics"`` returns a light :class:`RunRecord` per run holding what
:func:`hil_bridge.scenarios.missions.mission_metrics` reads (about 0.6 MB per 300 s run instead of 2 MB).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from sim_plant.actuators import ActuatorLimits, ActuatorModel
from sim_plant.auv import AuvParams, AuvPlant, nps_auv
from sim_plant.batch import BatchActuators, BatchParams, BatchPlant, BatchSensors
from sim_plant.sensors import SensorModel
from sim_plant.trim import trim_point

__all__ = ["PlantSettings", "RunRecord", "METRIC_TELEMETRY", "scalar_plant", "batch_plant", "run_batch"]

#: telemetry columns kept per tick by ``record="metrics"`` (what mission_metrics reads, plus the ticks)
METRIC_TELEMETRY = ("mode", "adapting", "mission_t_s", "range_ft", "x_ft", "y_ft", "z_ft", "ref_x_ft", "ref_y_ft", "ref_z_ft",
                    "ref_psi_rad", "ref_zdot_fps", "crs_h1", "crs_k1", "crs_gp", "dep_h1", "dep_k1", "dep_gp",
                    "spd_h1", "spd_k1", "spd_gp")

_NOMINAL = None


def _nominal() -> AuvParams:
    global _NOMINAL
    if _NOMINAL is None:
        _NOMINAL = nps_auv()
    return _NOMINAL


@dataclass(frozen=True)
class PlantSettings:
    """The plant side of one run: what :func:`hil_bridge.runner.make_plant` fixes, here free per run.

    Attributes
    ----------
    params : AuvParams, optional
        The vehicle (dispersed coefficients, mass, zG, ...); default :func:`sim_plant.auv.nps_auv`.
    speed_fps : float
        Trim speed of the initial state and shaft (2 ft/s as ``make_plant``).
    pos0_ft : tuple of 3 float
        Initial earth position (north, east, down) put on the trim state.
    psi0_rad : float
        Initial heading put on the trim state.
    x0 : tuple of 12 float, optional
        Whole initial state instead (then ``pos0_ft`` and ``psi0_rad`` are not used).
    limits : ActuatorLimits
        Saturation, rate limits and lag of the actuators.
    current_ned_fps : tuple of 3 float
        Constant earth-frame water current (north, east, down).
    noise_std, bias : dict {sensor field: value} or 14 values, optional
        Sensor noise standard deviations and constant offsets (field units).
    seed : int or numpy.random.SeedSequence, optional
        Seed of the sensor noise stream.
    zdot_mode : {"analytic", "difference"}
    h_max_s : float
        Largest RK4 sub-step (one value per batch).
    """

    params: AuvParams | None = None
    speed_fps: float = 2.0
    pos0_ft: tuple = (0.0, 0.0, 0.0)
    psi0_rad: float = 0.0
    x0: tuple | None = None
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    current_ned_fps: tuple = (0.0, 0.0, 0.0)
    noise_std: object = None
    bias: object = None
    seed: object = None
    zdot_mode: str = "analytic"
    h_max_s: float = 0.05

    def vehicle(self) -> AuvParams:
        """The run's AuvParams."""
        return _nominal() if self.params is None else self.params

    def initial(self):
        """(x0 (12,), u0 (5,)): the trim of the run's vehicle at ``speed_fps`` with its position and heading."""
        xt, u0 = trim_point(self.vehicle(), self.speed_fps)
        if self.x0 is not None:
            return np.asarray(self.x0, dtype=float).reshape(12), u0
        xt[6:9] = self.pos0_ft
        xt[11] = self.psi0_rad
        return xt, u0


def scalar_plant(s: PlantSettings):
    """(AuvPlant, SensorModel) of one run, built as :func:`hil_bridge.runner.make_plant` builds the nominal one
    (node-mode actuators at trim): the single-run path a batch's run is compared with and replayed on."""
    x0, u0 = s.initial()
    cur = tuple(float(c) for c in s.current_ned_fps)
    plant = AuvPlant(s.vehicle(), x0=x0, actuators=ActuatorModel(s.limits, strict=False, initial=u0),
                     h_max_s=s.h_max_s, current_ned_fps=cur)
    sensors = SensorModel(noise_std=s.noise_std, seed=s.seed, zdot_mode=s.zdot_mode, current_ned_fps=cur,
                          bias=s.bias)
    return plant, sensors


def batch_plant(settings):
    """(BatchPlant, BatchSensors) of a list of :class:`PlantSettings` (one ``h_max_s`` and ``zdot_mode``)."""
    settings = list(settings)
    if not settings:
        raise ValueError("a batch needs at least one run")
    for what in ("h_max_s", "zdot_mode"):
        vals = {getattr(s, what) for s in settings}
        if len(vals) > 1:
            raise ValueError(f"one batch needs one {what}, got {sorted(map(str, vals))}")
    inits = [s.initial() for s in settings]
    params = BatchParams([s.vehicle() for s in settings])
    cur = np.array([s.current_ned_fps for s in settings], dtype=float)
    act = BatchActuators([s.limits for s in settings], initial=np.array([u for _, u in inits]))
    plant = BatchPlant(params, np.array([x for x, _ in inits]), act, h_max_s=settings[0].h_max_s, current_ned_fps=cur)
    noise = [SensorModel(noise_std=s.noise_std).noise_std for s in settings]      # checked as the scalar model
    bias = [SensorModel(bias=s.bias).bias if s.bias is not None else np.zeros(14) for s in settings]
    sensors = BatchSensors(len(settings), noise_std=np.array(noise),
                           bias=np.array(bias) if any(s.bias is not None for s in settings) else None,
                           seeds=[s.seed for s in settings], zdot_mode=settings[0].zdot_mode, current_ned_fps=cur)
    return plant, sensors


@dataclass
class RunRecord:
    """What :func:`hil_bridge.scenarios.missions.mission_metrics` reads of one run, per tick, and its track.

    ``telemetry`` holds the full telemetry of the last tick only (shape (1, n_fields)); the per-tick columns
    of :data:`METRIC_TELEMETRY` are read with :meth:`telem`. ``track_ft`` is the plant's (x, y, z) per tick.
    """

    ts_s: float
    ticks: int
    actuators: np.ndarray          # (n, 5) firmware outputs
    columns: np.ndarray            # (n, len(METRIC_TELEMETRY))
    telemetry: np.ndarray          # (1, n_fields): the last tick
    track_ft: np.ndarray           # (n, 3) plant x, y, z
    final_state: np.ndarray        # (12,) plant state after the last tick
    info: dict = field(default_factory=dict)

    def telem(self, name: str) -> np.ndarray:
        """One of the kept telemetry columns by name (KeyError names the kept ones)."""
        try:
            return self.columns[:, METRIC_TELEMETRY.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} is not kept by record='metrics' ({', '.join(METRIC_TELEMETRY)})") from None


def _progress(text) -> bool:
    try:
        sys.stderr.write(text)
        sys.stderr.flush()
        return True
    except (OSError, ValueError):
        return False


def run_batch(settings, fw_states, ticks: int, commands=(), run_commands=None, record: str = "metrics",
              progress: bool = False) -> list:
    """Fly B runs in lockstep at once: one batched plant, one firmware state per run.

    Parameters
    ----------
    settings : sequence of B PlantSettings
    fw_states : sequence of B firmware_py.vehicle.VehicleState
        Fresh states (``vehicle.init(image)``), one per run, all with the same step ``ts``; images, targets and
        parameter tables may differ per run. States made from one image share its parameter table: a run
        with its own gains gets its own copy, ``vehicle.init(image, params=table)`` (the path-follower gains
        need no rebuild; :func:`firmware_py.vehicle.rebuild_request` says which do).
    ticks : int
    commands : iterable of (tick, name, value)
        Operator commands of every run (e.g. :data:`hil_bridge.scenarios.config.MISSION_COMMANDS`), applied just
        before firmware step ``tick`` as ``run_lockstep`` does.
    run_commands : sequence of B iterables of (tick, name, value), optional
        Extra commands per run (after the common ones of the same tick).
    record : {"metrics", "full"}
        :class:`RunRecord` per run, or a :class:`hil_bridge.runner.RunResult` per run.
    progress : bool
        Progress on stderr (about every 5 %).

    Returns
    -------
    list of B RunRecord or RunResult, in the order of ``settings``
        ``info`` holds ``commands`` (the command log as run_lockstep's), ``params`` (the firmware's
        parameter table as a dict, as ``run_mission`` adds it) and ``actuator_nonfinite`` /
        ``actuator_saturated`` (the actuator model's counters); ``wall_s`` of a RunResult is the batch's.
    """
    from firmware_py import vehicle
    from hil_bridge.runner import RunResult

    if record not in ("metrics", "full"):
        raise ValueError(f"record must be 'metrics' or 'full', not {record!r}")
    settings, fws = list(settings), list(fw_states)
    B = len(settings)
    if len(fws) != B:
        raise ValueError(f"{B} plant settings but {len(fws)} firmware states")
    ts_set = {fw.ts for fw in fws}
    if len(ts_set) != 1:
        raise ValueError(f"one batch needs one firmware step, got {sorted(ts_set)}")
    ts = fws[0].ts
    n = int(ticks)
    plant, sensors = batch_plant(settings)

    by_tick = [{} for _ in range(B)]
    extra = [()] * B if run_commands is None else list(run_commands)
    if len(extra) != B:
        raise ValueError(f"run_commands must have {B} entries, got {len(extra)}")
    for i in range(B):
        for k, name, value in list(commands) + list(extra[i]):
            by_tick[i].setdefault(int(k), []).append((name, value))
    cmd_ticks = {k for d in by_tick for k in d}
    logs = [[] for _ in range(B)]

    nt = len(vehicle.TELEMETRY_FIELDS)
    full = record == "full"
    cols = np.array([vehicle.TELEMETRY_INDEX[c] for c in METRIC_TELEMETRY])
    rec_a = np.zeros((n, B, 5))
    rec_x = np.zeros((n, 12, B)) if full else np.zeros((n, 3, B))
    if full:
        rec_s = np.zeros((n, 14, B))
        rec_ap = np.zeros((n, 5, B))
        rec_tel = np.zeros((n, B, nt))
    else:
        rec_tel = np.zeros((n, B, len(cols)))
    sens = np.zeros((14, B))
    sens_b = np.zeros((B, 14))           # one contiguous row per run, as the in-process link's buffer
    act_b = np.zeros((B, 5))
    tel_b = np.zeros((B, nt))
    step = vehicle.step
    rows = list(zip(fws, sens_b, act_b, tel_b))      # row views made once
    X = plant.X
    every = max(1, n // 20)
    w0 = time.perf_counter()
    try:
        for k in range(n):
            if full:
                rec_x[k] = X
            else:
                rec_x[k] = X[6:9]
            sensors.measure(X, ts_s=ts, out=sens)
            sens_b[:] = sens.T
            if full:
                rec_s[k] = sens
            if k in cmd_ticks:
                for i in range(B):
                    for name, value in by_tick[i].get(k, ()):
                        ok, why = vehicle.command(fws[i], name, value)
                        logs[i].append((k, name, value, ok, why))
            for fw, s_row, a_row, t_row in rows:       # the one per-run loop left: the firmware steps
                step(fw, s_row, True, a_row)
                t_row[:] = fw.telemetry
            rec_a[k] = act_b
            rec_tel[k] = tel_b if full else tel_b[:, cols]
            ap = plant.actuators.command(act_b.T)
            if full:
                rec_ap[k] = ap
            plant.step(ts)
            if progress and (k + 1) % every == 0:
                progress = _progress(f"\r  batch of {B}: tick {k + 1}/{n} ({100 * (k + 1) // n} %)")
    finally:
        if progress:
            _progress("\n")
    wall = time.perf_counter() - w0

    out = []
    act_model = plant.actuators
    t = np.arange(n) * ts
    for i in range(B):
        info = {"commands": logs[i],
                "actuator_nonfinite": int(act_model.nonfinite_count[i]),
                "actuator_saturated": int(act_model.saturated_count[i])}
        if hasattr(fws[i].params, "to_dict"):
            info["params"] = fws[i].params.to_dict()
        if full:
            out.append(RunResult(t_s=t.copy(), state=rec_x[:, :, i].copy(), sensors=rec_s[:, :, i].copy(),
                                 fresh=np.ones(n, dtype=bool), actuators=rec_a[:, i].copy(),
                                 applied=rec_ap[:, :, i].copy(), telemetry=rec_tel[:, i].copy(), ticks=n, ts_s=ts,
                                 wall_s=wall, link="inproc-batch", info=info))
        else:
            out.append(RunRecord(ts_s=ts, ticks=n, actuators=rec_a[:, i].copy(), columns=rec_tel[:, i].copy(),
                                 telemetry=tel_b[i:i + 1].copy(), track_ft=rec_x[:, :, i].copy(),
                                 final_state=X[:, i].copy(), info=info))
    return out
