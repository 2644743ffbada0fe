"""Shared helpers for the MAVLink tests: a firmware + plant bench stepped by hand, and a pymavlink GCS."""
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from firmware_py import vehicle  # noqa: E402
from firmware_py.design.vehicle_image import THESIS_MODELS, build_vehicle_image  # noqa: E402
from firmware_py.params import ParamTable  # noqa: E402
from hil_bridge.mavlink.endpoint import VehicleEndpoint  # noqa: E402
from hil_bridge.runner import make_plant  # noqa: E402


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Bench:
    """Plant + firmware + endpoint stepped by the test (deterministic: the test owns the clock ``now``)."""

    def __init__(self, ts=0.1, signing_key=None, param_file=None, gcs_key=None, gcs_accept_all=False):
        self.port = free_udp_port()
        self.params = ParamTable()
        self.mission = vehicle.MissionStore.waypoints(vehicle.thesis_waypoints())
        image = build_vehicle_image(self.params, self.mission, ts, target="f64", models=THESIS_MODELS)
        self.fw = vehicle.init(image, self.params)
        self.plant, self.sensors = make_plant(2.0)
        self.ts = ts
        self.k = 0
        self.now = 0.0
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=255,
                                              source_component=190, dialect="common")
        if gcs_key is not None:
            self.gcs.setup_signing(gcs_key, sign_outgoing=True,
                                  allow_unsigned_callback=(lambda mav, i: True) if gcs_accept_all else None)
        self.ep = VehicleEndpoint(f"udpout:127.0.0.1:{self.port}", self.params, self.fw, self.mission,
                                  signing_key=signing_key, param_file=param_file)
        self._s = np.zeros(14)
        self._a = np.zeros(5)
        self.ep.publish(self.now)           # first packet: the GCS learns the vehicle's address
        assert self.gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None

    def step(self, n=1):
        for _ in range(n):
            self.ep.poll(self.now)
            self.sensors.measure(self.plant.x, ts_s=self.ts, out=self._s)
            vehicle.step(self.fw, self._s, True, self._a)
            self.plant.command(self._a)
            self.plant.step(self.ts)
            self.k += 1

    def start_mission(self, ticks=30):
        self.step(1)
        assert vehicle.command(self.fw, "arm")[0]
        assert vehicle.command(self.fw, "mode", "MISSION")[0]
        self.step(ticks)

    def pump(self, types, timeout=2.0, until=None, advance=0.0):
        """Poll the endpoint and collect GCS messages of ``types`` until ``until(msgs)`` or ``timeout``."""
        out = []
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.ep.poll(self.now)
            if advance:
                self.now += advance
                self.ep.publish(self.now)
            m = self.gcs.recv_match(type=types, blocking=True, timeout=0.02)
            if m is not None:
                out.append(m)
                if until is not None and until(out):
                    break
            elif until is None and out:
                # drain what is queued, then a short grace period
                pass
        return out

    def one(self, typ, timeout=2.0, cond=None):
        msgs = self.pump(typ, timeout, until=lambda ms: cond is None or cond(ms[-1]))
        msgs = [m for m in msgs if cond is None or cond(m)]
        return msgs[-1] if msgs else None

    def command(self, cmd, *p, timeout=2.0):
        p = list(p) + [0.0] * (7 - len(p))
        self.gcs.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.one("COMMAND_ACK", timeout, cond=lambda m: m.command == cmd)

    def close(self):
        self.ep.close()
        self.gcs.close()
