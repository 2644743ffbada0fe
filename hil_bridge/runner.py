"""In-process lockstep runner: AUV plant + vehicle firmware, tick by tick, through a link object.

Lockstep semantics (tick k, time t_k = k Ts):

1. the sensor model measures the plant state x_k -> sensors_k; ``link.send_sensors(k, sensors_k)``;
2. ``fresh, s = link.recv_sensors(k)``; firmware ``step(state, s, fresh, act)`` (commands scheduled for
   tick k are applied just before it);
3. ``link.send_actuators(k, act)``; ``a = link.recv_actuators(k)``; the plant's actuator model takes
   ``a`` and the plant advances k -> k+1 (RK4 sub-steps).

So firmware step k uses the sensors of tick k, and the plant integrates over [t_k, t_k+1] with the
actuators of tick k. Every tick records time, plant state, sensors (as measured), actuators (as applied
by the actuator model), firmware telemetry and the link's freshness flag.

:class:`Link` is the protocol every link implements (in-process here; over CAN or MAVLink HIL both node endpoints
in one process, :class:`hil_bridge.links.endpoint.EndpointLink`).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Link", "InProcessLink", "RunResult", "run_lockstep", "make_plant"]


@runtime_checkable
class Link(Protocol):
    """What the runner needs from a link between the plant node and the firmware node.

    ``recv_sensors`` returns (fresh, sensors): fresh False when no frame for tick k arrived (or it was
    rejected); sensors is then the link's last buffer, which the firmware ignores. ``recv_actuators``
    returns the actuator vector the plant should apply for tick k (a link that lost the frame returns
    the last good one).
    """

    name: str

    def send_sensors(self, tick: int, sensors: np.ndarray) -> None:
        """Plant side: publish the 14 measured values of ``tick`` (SENSOR_FIELDS order)."""

    def recv_sensors(self, tick: int) -> tuple:
        """Firmware side: (fresh, sensors) for ``tick``."""

    def send_actuators(self, tick: int, act: np.ndarray) -> None:
        """Firmware side: publish the 5 actuator commands of ``tick``."""

    def recv_actuators(self, tick: int) -> np.ndarray:
        """Plant side: the actuator vector to apply from ``tick`` to ``tick + 1``."""

    def close(self) -> None:
        """Release sockets, buses and files."""


class InProcessLink:
    """Arrays passed through by copy into preallocated buffers.

    Parameters
    ----------
    drop_sensor_ticks : iterable of int, optional
        Ticks whose sensor frame is lost (``recv_sensors`` says not fresh): fault injection for tests.
    sensor_filter : callable, optional
        ``f(tick, sensors_buffer)`` may modify the frame in place after it was sent (corruption tests).
    """

    name = "inproc"

    def __init__(self, drop_sensor_ticks=(), sensor_filter=None):
        self._s = np.zeros(14)
        self._a = np.zeros(5)
        self._s_tick = -1
        self._a_tick = -1
        self.drop = frozenset(int(k) for k in drop_sensor_ticks)
        self.sensor_filter = sensor_filter
        self.sensor_frames = 0
        self.actuator_frames = 0

    def send_sensors(self, tick, sensors):
        """Copy the frame into the link buffer (then apply the optional corruption filter)."""
        self._s[:] = sensors
        self._s_tick = tick
        self.sensor_frames += 1
        if self.sensor_filter is not None:
            self.sensor_filter(tick, self._s)

    def recv_sensors(self, tick):
        """(fresh, buffer): fresh when the frame of ``tick`` was sent and not dropped on purpose."""
        fresh = self._s_tick == tick and tick not in self.drop
        return fresh, self._s

    def send_actuators(self, tick, act):
        """Copy the commands into the link buffer."""
        self._a[:] = act
        self._a_tick = tick
        self.actuator_frames += 1

    def recv_actuators(self, tick):
        """The last commands sent (lockstep: those of ``tick``)."""
        return self._a

    def close(self):
        """Nothing to release in one process."""


@dataclass
class RunResult:
    """Per-tick records of one run (row k = tick k) and run information."""

    t_s: np.ndarray
    state: np.ndarray          # (n, 12) plant state at tick k (before the step)
    sensors: np.ndarray        # (n, 14) as measured
    fresh: np.ndarray          # (n,) bool, as the link delivered
    actuators: np.ndarray      # (n, 5) firmware outputs of tick k
    applied: np.ndarray        # (n, 5) actuator model's commanded (saturated) vector
    telemetry: np.ndarray      # (n, len(TELEMETRY_FIELDS))
    ticks: int
    ts_s: float
    wall_s: float
    link: str
    info: dict = field(default_factory=dict)

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_s if self.wall_s > 0 else float("inf")

    def telem(self, name: str) -> np.ndarray:
        """One telemetry column by name."""
        from firmware_py.vehicle import TELEMETRY_INDEX
        return self.telemetry[:, TELEMETRY_INDEX[name]]


def _progress(text) -> bool:
    """Write a progress line; False (progress off from then on) when stderr fails (closed pipe, full disk):
    a log that cannot be written must not stop the control loop."""
    try:
        sys.stderr.write(text)
        sys.stderr.flush()
        return True
    except (OSError, ValueError):
        return False


def make_plant(speed_fps: float = 2.0, x0=None, h_max_s: float = 0.05, zdot_mode: str = "analytic",
               noise_std=None, seed=None, current_ned_fps=None):
    """The NPS AUV plant at trim (origin, heading 0) with node-mode actuators and a sensor model."""
    from sim_plant.actuators import ActuatorModel
    from sim_plant.auv import AuvPlant, nps_auv
    from sim_plant.sensors import SensorModel
    from sim_plant.trim import trim_point

    params = nps_auv()
    xt, u0 = trim_point(params, speed_fps)
    x0 = xt if x0 is None else np.asarray(x0, float)
    plant = AuvPlant(params, x0=x0, actuators=ActuatorModel(initial=u0, strict=False), h_max_s=h_max_s,
                     current_ned_fps=current_ned_fps)
    sensors = SensorModel(noise_std=noise_std, seed=seed, zdot_mode=zdot_mode, current_ned_fps=current_ned_fps)
    return plant, sensors


def run_lockstep(plant, sensor_model, fw_state, link=None, ticks: int = 100, commands=(), progress: bool = False,
                 between_ticks=None) -> RunResult:
    """Run plant and firmware in lockstep for ``ticks`` ticks.

    Parameters
    ----------
    plant : sim_plant.auv.AuvPlant
    sensor_model : sim_plant.sensors.SensorModel
    fw_state : firmware_py.vehicle.VehicleState
    link : Link, optional
        Default :class:`InProcessLink`.
    ticks : int
    commands : iterable of (tick, name, value)
        Operator commands applied just before firmware step ``tick`` (results in ``info["commands"]``).
    progress : bool
        Progress on stderr (about every 5 % of the run).
    between_ticks : callable, optional
        ``f(tick, fw_state)`` called before the commands of each tick (parameter changes, rebuilds).
    """
    from firmware_py import vehicle

    link = InProcessLink() if link is None else link
    ts = fw_state.ts
    n = int(ticks)
    nt = len(vehicle.TELEMETRY_FIELDS)
    rec_t = np.arange(n) * ts
    rec_x = np.zeros((n, 12))
    rec_s = np.zeros((n, 14))
    rec_f = np.zeros(n, dtype=bool)
    rec_a = np.zeros((n, 5))
    rec_ap = np.zeros((n, 5))
    rec_tel = np.zeros((n, nt))
    by_tick = {}
    for k, name, value in commands:
        by_tick.setdefault(int(k), []).append((name, value))
    cmd_log = []
    sens = np.zeros(14)
    act = np.zeros(5)
    every = max(1, n // 20)
    w0 = time.perf_counter()
    try:
        for k in range(n):
            rec_x[k] = plant.x
            sensor_model.measure(plant.x, ts_s=ts, out=sens)
            rec_s[k] = sens
            link.send_sensors(k, sens)
            fresh, s_in = link.recv_sensors(k)
            rec_f[k] = fresh
            if between_ticks is not None:
                between_ticks(k, fw_state)
            for name, value in by_tick.get(k, ()):
                ok, why = vehicle.command(fw_state, name, value)
                cmd_log.append((k, name, value, ok, why))
            vehicle.step(fw_state, s_in, bool(fresh), act)
            rec_a[k] = act
            rec_tel[k] = fw_state.telemetry
            link.send_actuators(k, act)
            a_in = link.recv_actuators(k)
            rec_ap[k] = plant.command(a_in)
            plant.step(ts)
            if progress and (k + 1) % every == 0:
                progress = _progress(f"\r  tick {k + 1}/{n} ({100 * (k + 1) // n} %)")
    finally:
        if progress:
            _progress("\n")
    wall = time.perf_counter() - w0
    return RunResult(t_s=rec_t, state=rec_x, sensors=rec_s, fresh=rec_f, actuators=rec_a, applied=rec_ap,
                     telemetry=rec_tel, ticks=n, ts_s=ts, wall_s=wall, link=link.name,
                     info={"commands": cmd_log})
