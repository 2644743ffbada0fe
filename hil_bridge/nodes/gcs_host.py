"""The vehicle's ground-station endpoint: its options, checked, and its host between firmware ticks.

Shared by the in-process mission (:func:`hil_bridge.scenarios.missions.run_mission`), the firmware node and
the mission configuration (:class:`hil_bridge.scenarios.config.MissionConfig` checks the options once).
"""
from __future__ import annotations

import os
import time

__all__ = ["DEFAULT_GCS_URL", "gcs_options", "GcsHost"]

#: the ground-station endpoint's default (the vehicle sends to the port ground stations listen on)
DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"


def gcs_options(url, signing_key=None, home=None, param_file=None) -> dict | None:
    """Checked :class:`~hil_bridge.mavlink.endpoint.VehicleEndpoint` options, None when ``url`` is ``none``.

    Raises ValueError (one line) for a bad URL, key file or home point.
    """
    from hil_bridge.mavlink.endpoint import load_signing_key
    from hil_bridge.mavlink.geo import DEFAULT_HOME, parse_home

    home_pt = parse_home(home) if home else DEFAULT_HOME
    key = None
    if signing_key:
        try:
            key = load_signing_key(signing_key)
        except OSError as exc:
            raise ValueError(f"--signing-key {signing_key}: {exc.strerror or exc}") from None
    if param_file and os.path.isdir(param_file):
        raise ValueError(f"--param-file {param_file} is a directory")
    url = str(url or DEFAULT_GCS_URL).strip()
    if url.lower() == "none":
        return None
    kind, sep, rest = url.partition(":")
    host, sep2, port = rest.rpartition(":")
    if not (sep and sep2 and kind in ("udpout", "udpin", "udp", "tcp", "tcpin") and port.isdigit()
            and 1 <= int(port) <= 65535 and host):
        raise ValueError(f"--mavlink must be none or like udpout:127.0.0.1:14550, got {url!r}")
    return {"url": url, "home": home_pt, "signing_key": key, "param_file": param_file,
            "signing_state": f"{signing_key}.timestamps" if key is not None else None}


class GcsHost:
    """The ground-station endpoint hosted between firmware ticks (firmware node, in-process mission).

    ``before(k)`` polls (commands, parameter sets applied before step k), ``after(k)`` publishes what is
    due after step k, ``close()`` at the end. Measured cost: a poll with nothing waiting 2.7 us, a publish
    2.1 us (stream rates are wall-clock rates, so a fast lockstep run sends few messages): about 1 % of a
    2 500 ticks/s in-process run, within its run-to-run noise. ``min_poll_s`` > 0 polls at most that often
    (wall time) instead of every tick.
    """

    def __init__(self, opts: dict, params, fw_state, mission, min_poll_s: float = 0.0):
        from hil_bridge.mavlink.endpoint import VehicleEndpoint

        kw = dict(opts)
        url = kw.pop("url")
        try:
            self.ep = VehicleEndpoint(url, params, fw_state, mission, **kw)
        except OSError as exc:
            raise ValueError(f"--mavlink {url}: {exc.strerror or exc}") from None
        self.min_poll_s = float(min_poll_s)
        self._next_poll = 0.0
        self._clock = time.monotonic

    def before(self, tick: int) -> None:
        now = self._clock()
        if now >= self._next_poll:
            self.ep.poll(now)
            self._next_poll = now + self.min_poll_s

    def after(self, tick: int) -> None:
        self.ep.publish(self._clock(), tick)

    def stats(self) -> dict:
        return self.ep.stats()

    def close(self) -> None:
        self.ep.close()
