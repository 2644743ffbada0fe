"""A simulated vehicle with a MAVLink endpoint: the in-process runner paced to wall-clock time.

The NPS AUV plant and the vehicle firmware run in lockstep (:func:`hil_bridge.runner.run_lockstep`); between
ticks the endpoint polls (parameters, missions, commands applied before the next step) and publishes, and
the loop sleeps so that tick k starts at ``k Ts / time_scale`` wall seconds. Unlike
:func:`hil_bridge.scenarios.missions.run_mission` nothing is armed automatically: the firmware boots to
STANDBY and waits for the ground station (or ``auto_start=True`` arms and starts the mission at tick 1).

Command line (until the firmware node hosts the endpoint)::

    python -m hil_bridge.mavlink.sim_vehicle --mavlink udpout:127.0.0.1:14550 --time-scale 10 --duration 300
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time

import numpy as np

from firmware_py import vehicle
from firmware_py.design.vehicle_image import build_vehicle_image
from firmware_py.params import ParamTable

from .endpoint import DEFAULT_URL, VehicleEndpoint, load_signing_key
from .geo import DEFAULT_HOME, parse_home

__all__ = ["SimVehicle", "main"]


class SimVehicle:
    """Plant + firmware + endpoint; :meth:`run` flies ``duration`` s of vehicle time.

    Parameters
    ----------
    url : str
        Endpoint URL (``"none"`` for no endpoint).
    mission : {"waypoints", "schedule"}
        The mission in the store at boot (Table 4-5 or Table 4-4).
    duration, ts : float
        Vehicle time to run and the step (s).
    time_scale : float
        Vehicle seconds per wall second (``math.inf``: as fast as possible).
    auto_start : bool
        Arm and command MISSION at tick 1 (as the mission command does).
    models : str
        Initial channel models ("identified" or "thesis").
    stop : threading.Event, optional
        Set it to end the run early (checked every tick).
    **endpoint_kw
        Passed to :class:`VehicleEndpoint` (home, signing_key, param_file, rates).
    """

    def __init__(self, url=DEFAULT_URL, mission="waypoints", duration=300.0, ts=0.1, time_scale=10.0,
                 auto_start=False, models="thesis", stop=None, params=None, **endpoint_kw):
        from hil_bridge.runner import make_plant
        from hil_bridge.scenarios.missions import _models, build_mission

        if not (time_scale > 0):
            raise ValueError(f"--time-scale must be > 0, got {time_scale}")
        self.params = params if params is not None else ParamTable()
        self.mission = build_mission(mission)
        self.ts = float(ts)
        self.ticks = int(round(duration / ts)) + 1
        self.time_scale = float(time_scale)
        image = build_vehicle_image(self.params, self.mission, ts, target="f64", models=_models(models))
        self.fw = vehicle.init(image, self.params)
        self.plant, self.sensors = make_plant(2.0)
        self.endpoint = VehicleEndpoint(url, self.params, self.fw, self.mission, **endpoint_kw)
        self.auto_start = auto_start
        self.stop = stop if stop is not None else threading.Event()
        self.result = None
        self.tick = 0
        self.overruns = 0
        #: tick -> plant state (12,) at the start of that tick (what the sensors of that tick measured)
        self.state_by_tick = {}
        self._tel_rows = []

    def telemetry_rows(self):
        """Firmware telemetry of every finished tick so far, (n, len(TELEMETRY_FIELDS))."""
        return np.array(self._tel_rows) if self._tel_rows else np.zeros((0, len(vehicle.TELEMETRY_FIELDS)))

    def _between(self, k, fw):
        ep = self.endpoint
        self.state_by_tick[k] = self.plant.x.copy()
        if k > 0:
            self._tel_rows.append(fw.telemetry.copy())
        now = time.monotonic()
        ep.publish(now, k - 1)
        if math.isfinite(self.time_scale):
            target = self._t0 + k * self.ts / self.time_scale
            while True:
                now = time.monotonic()
                if now >= target:
                    break
                ep.poll(now)
                time.sleep(min(0.005, target - now))
            if now - target > self.ts / self.time_scale:
                self.overruns += 1
        ep.poll(time.monotonic())
        self.tick = k
        if self.stop.is_set():
            raise _Stop()

    def run(self):
        """Fly; returns the :class:`~hil_bridge.runner.RunResult` (None if stopped early)."""
        from hil_bridge.runner import run_lockstep

        cmds = [(1, "arm", None), (1, "mode", "MISSION")] if self.auto_start else []
        self._t0 = time.monotonic()
        try:
            self.result = run_lockstep(self.plant, self.sensors, self.fw, ticks=self.ticks, commands=cmds,
                                       between_ticks=self._between)
            self.endpoint.publish(time.monotonic(), self.ticks - 1)
        except _Stop:
            self.result = None
        return self.result

    def close(self):
        self.endpoint.close()


class _Stop(Exception):
    pass


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hil_bridge.mavlink.sim_vehicle", description=__doc__.splitlines()[0])
    ap.add_argument("--mavlink", default=DEFAULT_URL, metavar="URL", help=f"endpoint URL (default {DEFAULT_URL})")
    ap.add_argument("--mission", choices=("waypoints", "schedule"), default="waypoints")
    ap.add_argument("--duration", type=float, default=300.0, metavar="S")
    ap.add_argument("--ts", type=float, default=0.1, metavar="S")
    ap.add_argument("--time-scale", type=float, default=1.0, metavar="X", help="vehicle s per wall s (default 1)")
    ap.add_argument("--auto-start", action="store_true", help="arm and start the mission at tick 1")
    ap.add_argument("--signing-key", metavar="FILE", help="32-byte MAVLink 2 signing key")
    ap.add_argument("--home", default=None, metavar="LAT,LON[,ALT]")
    ap.add_argument("--param-file", metavar="FILE", help="parameter file for MAV_CMD_PREFLIGHT_STORAGE")
    a = ap.parse_args(argv)
    try:
        kw = {}
        if a.signing_key:
            kw["signing_key"] = load_signing_key(a.signing_key)
            kw["signing_state"] = a.signing_key + ".timestamps"
        kw["home"] = parse_home(a.home) if a.home else DEFAULT_HOME
        sim = SimVehicle(a.mavlink, a.mission, a.duration, a.ts, a.time_scale, a.auto_start, param_file=a.param_file,
                         **kw)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"hopfield-auv: error: {exc}\n")
        return 2
    try:
        sim.run()
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
