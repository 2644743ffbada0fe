"""What the plant node, the firmware node and the orchestrator share: configuration, arguments, bus, files.

Run directory (``--out DIR``), one file per writer, every per-tick file flushed at the end of each tick:

=====================  ========  ===============================================================
file                   writer    content
=====================  ========  ===============================================================
``can.log``            plant     candump log of every frame on the bus (sent ``T``, received ``R``); ``--link can``
``hil.tlog``           plant     every HIL message sent and received (MAVLink telemetry log); ``--link mavlink``
``plant_ticks.csv``    plant     tick, plant state, sensors (as measured), applied actuators, latency
``plant_result.json``  plant     exit reason and status, latency, missed deadlines, counters, traffic
``firmware_ticks.csv``  firmware  tick, fresh, actuator outputs, telemetry, task times
``firmware_result.json``  firmware  exit reason and status, rejected frames by reason, task table
=====================  ========  ===============================================================

Numbers in the CSV files are Python ``repr`` floats (shortest round trip), so they read back bit for bit.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from hil_bridge.can.codec import FRAME_SETS
from hil_bridge.log_errors import LogErrors

__all__ = ["NodeConfig", "add_node_arguments", "config_from_args", "open_node_bus", "ticks_for", "SYNC_MODES",
           "parse_injections", "write_json", "read_csv", "percentiles", "MISSION_COMMANDS", "NODE_TARGETS",
           "build_firmware", "CsvTicks", "NODE_LINKS", "DEFAULT_GCS_URL", "DEFAULT_HIL_PORT", "add_gcs_arguments",
           "gcs_options", "GcsHost"]

SYNC_MODES = ("lockstep", "realtime")
#: plant <-> firmware links of the two-process bench
NODE_LINKS = ("can", "mavlink")
#: the ground-station endpoint's default (the vehicle sends to the port ground stations listen on)
DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"
#: default HIL port of ``--link mavlink`` (PX4's simulator port); the orchestrator picks a free one
DEFAULT_HIL_PORT = 4560
NODE_TARGETS = ("f64", "f32", "fx32", "fx16", "analog")
#: operator commands the mission applies (as :func:`hil_bridge.scenarios.missions.run_mission`)
from hil_bridge.scenarios.missions import MISSION_COMMANDS  # noqa: E402  (one definition, shared with run_mission)
INJECTIONS = ("stop-sensors", "corrupt", "replay", "die")
#: the nodes' default: fd (5.3 frames per tick instead of 14.3, the same signals and scaling; the bus already
#: needs CAN FD for THETA_*); classic for 8-byte sensor/actuator/status frames
DEFAULT_CAN_FRAMES = "fd"


@dataclass
class NodeConfig:
    """Configuration of one node run (both nodes of a run get the same one)."""

    mission: str = "waypoints"
    ts: float = 0.1
    duration: float = 300.0
    sync: str = "lockstep"
    time_scale: float = 1.0
    out_dir: str = "."
    can_interface: str | None = None
    can_channel: str | None = None
    can_frames: str = DEFAULT_CAN_FRAMES
    can_auth: str | None = None
    target: str = "f64"
    models: str = "identified"
    params: dict = field(default_factory=dict)
    inject: list = field(default_factory=list)
    start_timeout_s: float = 30.0
    tick_timeout_s: float | None = None
    sensor_wait_s: float | None = None
    actuator_timeout_s: float | None = None
    lost_ticks: int = 4
    plant_lost_s: float = 3.0
    firmware_lost_s: float | None = None
    progress: bool = False
    link: str = "can"
    hil_port: int = DEFAULT_HIL_PORT
    mavlink: str = DEFAULT_GCS_URL
    signing_key: str | None = None
    home: str | None = None
    param_file: str | None = None

    @property
    def ticks(self) -> int:
        return ticks_for(self.duration, self.ts)

    @property
    def period_s(self) -> float:
        """Wall-clock tick period in realtime (Ts / time scale)."""
        return self.ts / self.time_scale

    def timeouts(self) -> tuple:
        """(sensor_wait_s, tick_timeout_s, actuator_timeout_s) with the defaults of the sync mode.

        Lockstep: 0.25 s after the tick's HIL_SYNC, 0.5 s without one, 2 s for the actuator frames.
        Realtime: 0.75 period after HIL_SYNC, 3 periods without one; the plant waits for the actuators
        until the end of the period (its deadline). The firmware waits that long for a late plant because a
        late tick it steps without sensors costs a watchdog tick (3 in a row: FAILSAFE), while actuators
        that come after the plant's deadline cost one missed deadline (the plant holds the last ones); on a
        loaded 2-core machine at 10 ms periods the plant is often a few ms late (1.5 periods lost ~40 % of
        the ticks of a 10x run to FAILSAFE). A plant that is really silent is the wall-clock
        ``plant_lost_s`` bound's job.
        """
        if self.sync == "lockstep":
            d = (0.25, 0.5, 2.0)
        else:
            p = self.period_s
            d = (0.75 * p, 3.0 * p, p)
        return (d[0] if self.sensor_wait_s is None else self.sensor_wait_s,
                d[1] if self.tick_timeout_s is None else self.tick_timeout_s,
                d[2] if self.actuator_timeout_s is None else self.actuator_timeout_s)

    def firmware_lost_bound_s(self) -> float:
        """Wall-clock bound of the plant's wait for any frame of the firmware (s).

        Lockstep: the per-tick actuator bound (``actuator_timeout_s``, default 2 s). Realtime:
        ``firmware_lost_s`` or max(1 s, 10 periods of Ts / time scale): measured on this 2-core machine
        (load average ~6 plus two CPU-bound processes, 10x) the longest gap without a firmware frame was
        0.06 s, so 1 s is a wide margin, and 10 periods keep slow runs (long Ts, time scale < 1) from
        declaring a late firmware lost.
        """
        if self.firmware_lost_s is not None:
            return float(self.firmware_lost_s)
        if self.sync == "lockstep":
            return self.timeouts()[2]
        return max(1.0, 10.0 * self.period_s)

    def validate(self):
        """Raise ValueError (one line) for bad values."""
        if self.mission not in ("schedule", "waypoints"):
            raise ValueError(f"mission must be schedule or waypoints, not {self.mission!r}")
        for name in ("ts", "duration", "time_scale", "start_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"--{name.replace('_s', '').replace('_', '-')} must be a positive number, got {v!r}")
        if self.ts > 1.0:
            raise ValueError(f"--ts must be at most 1 s, got {self.ts}")
        if self.ticks > 2_000_000:
            raise ValueError(f"--duration / --ts gives {self.ticks} ticks; at most 2000000")
        if self.sync not in SYNC_MODES:
            raise ValueError(f"--sync must be one of {', '.join(SYNC_MODES)}, not {self.sync!r}")
        from firmware_py.design.target_image import parse_target
        parse_target(self.target)       # f64, f32, fxW (W = 8..32), analog
        for v in (self.tick_timeout_s, self.sensor_wait_s, self.actuator_timeout_s):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"timeouts must be positive seconds, got {v!r}")
        if self.lost_ticks < 3:
            raise ValueError("--lost-ticks must be at least 3 (the watchdog needs 3 ticks)")
        for name, v in (("--plant-lost", self.plant_lost_s), ("--firmware-lost", self.firmware_lost_s)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 3600):
                raise ValueError(f"{name} must be in (0, 3600] s, got {v!r}")
        parse_injections(self.inject)
        if self.can_frames not in FRAME_SETS:
            raise ValueError(f"--can-frames must be one of {', '.join(FRAME_SETS)}, not {self.can_frames!r}")
        if self.link not in NODE_LINKS:
            raise ValueError(f"--link must be one of {', '.join(NODE_LINKS)}, not {self.link!r}")
        self.can_auth_key()
        if not (isinstance(self.hil_port, int) and 1 <= self.hil_port <= 65535):
            raise ValueError(f"--hil-port must be a UDP port 1..65535, got {self.hil_port!r}")
        gcs_options(self.mavlink, self.signing_key, self.home, self.param_file)
        return self

    def can_auth_key(self):
        """The ``--can-auth`` key (32 bytes) or None; ValueError (one line) for a bad key file or link."""
        if not self.can_auth:
            return None
        if self.link != "can" or self.can_frames != "fd":
            raise ValueError("--can-auth needs --link can and the fd frame set (the authenticated frames are CAN FD)")
        from hil_bridge.can.secoc import load_key
        return load_key(self.can_auth)

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def ticks_for(duration: float, ts: float) -> int:
    """Number of ticks of a run (as the in-process mission: ``round(duration / ts) + 1``)."""
    return int(round(duration / ts)) + 1


def parse_injections(specs) -> dict:
    """``["stop-sensors:20", "corrupt:10:3", ...]`` -> ``{kind: (start_tick, count or None)}``.

    ``stop-sensors:N`` sends HIL_SYNC but no sensor frames from tick N on; ``corrupt:N[:C]`` flips one
    payload bit of every sensor frame (CRC left as it was) from tick N, for C ticks (default: to the end);
    ``replay:N[:C]`` re-sends the previous tick's sensor frames byte for byte instead of new ones;
    ``die:N`` kills the plant process (SIGKILL, no clean-up) at the start of tick N.
    """
    out = {}
    for spec in specs or ():
        parts = str(spec).split(":")
        kind = parts[0]
        if kind not in INJECTIONS or not 2 <= len(parts) <= 3 or (kind in ("stop-sensors", "die") and len(parts) != 2):
            raise ValueError(f"--inject {spec!r}: expected stop-sensors:N, corrupt:N[:COUNT], replay:N[:COUNT] or die:N")
        try:
            nums = [int(x) for x in parts[1:]]
        except ValueError:
            raise ValueError(f"--inject {spec!r}: tick and count must be integers") from None
        if nums[0] < 0 or (len(nums) > 1 and nums[1] < 1):
            raise ValueError(f"--inject {spec!r}: tick must be >= 0 and count >= 1")
        if kind in out:
            raise ValueError(f"--inject {kind} given twice")
        out[kind] = (nums[0], nums[1] if len(nums) > 1 else None)
    return out


def add_gcs_arguments(p) -> None:
    """``--mavlink``, ``--signing-key``, ``--home``, ``--param-file``: the vehicle's ground-station endpoint."""
    p.add_argument("--mavlink", metavar="URL", default=DEFAULT_GCS_URL,
                   help=f"ground-station endpoint (pymavlink URL, default {DEFAULT_GCS_URL}; none: off)")
    p.add_argument("--signing-key", metavar="FILE", default=None,
                   help="MAVLink 2 signing key (32 bytes or 64 hex digits): sign, reject unsigned; "
                        "signing timestamps kept in FILE.timestamps")
    p.add_argument("--home", metavar="LAT,LON[,ALT]", default=None,
                   help="home point of the local frame (deg, deg, m; default 36.6,-121.9,0 Monterey Bay)")
    p.add_argument("--param-file", metavar="FILE", default=None,
                   help="parameter file: loaded at boot when it exists; MAV_CMD_PREFLIGHT_STORAGE saves to it")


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


class Interrupted(BaseException):
    """SIGINT or SIGTERM reached a node: it ends its run (files closed, result JSON written, status 128 + signal)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        import signal
        return signal.Signals(self.signum).name


def install_stop_signals() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the node's loop (its ``finally`` writes the result).

    Ctrl-C in a terminal reaches the mission command and both nodes (one process group); the orchestrator
    stops a node with SIGTERM. Either way the node ends with a reason, never with a traceback.
    """
    import signal

    def handler(signum, frame):
        raise Interrupted(signum)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)


def ignore_stop_signals() -> None:
    """Once the node is ending: a second SIGINT/SIGTERM must not cut the result JSON short."""
    import signal
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def freeze_startup_heap() -> None:
    """Move every object built at start-up into the collector's permanent generation (``gc.freeze``).

    A full collection of a node's start-up heap (modules, DBC, images: ~84 000 objects) takes ~40 ms on this
    machine, two 50 Hz periods; once frozen, the run's collections scan only what the run allocated (measured
    0.002 ms for the frozen heap). Call it once, before the tick loop.
    """
    import gc

    gc.collect()
    gc.freeze()


def add_can_frames_argument(p) -> None:
    """``--can-frames classic|fd`` (the mission command and both nodes; both nodes must use the same)."""
    p.add_argument("--can-frames", choices=FRAME_SETS, default=None,
                   help="CAN frame set: fd (default: CAN FD frames of up to 24 bytes, 2 sensor, 1 actuator, 1 status) "
                        "or classic (8 sensor, 3 actuator, 2 status 8-byte frames); the same signals and scaling")


def add_can_auth_argument(p) -> None:
    """``--can-auth KEYFILE`` (the mission command and both nodes; both nodes need the same key)."""
    p.add_argument("--can-auth", metavar="KEYFILE", default=None,
                   help="authenticate every CAN frame (SecOC style: freshness counter + HMAC-SHA256 truncated to 8 "
                        "bytes, in CAN FD frames of 24..48 bytes) with the shared key in KEYFILE (32 bytes or 64 hex "
                        "digits); frames without a valid MAC are rejected (reason auth)")


def add_node_arguments(p, node: str) -> None:
    """Arguments shared by ``hopfield-auv plant`` and ``hopfield-auv firmware``."""
    p.add_argument("mission", nargs="?", default="waypoints", choices=("schedule", "waypoints"),
                   help="thesis mission (Table 4-4 schedule or Table 4-5 waypoints; default waypoints)")
    p.add_argument("--link", choices=NODE_LINKS, default="can",
                   help="plant <-> firmware link: CAN bus (default) or MAVLink HIL messages on UDP 127.0.0.1")
    p.add_argument("--hil-port", type=int, default=DEFAULT_HIL_PORT, metavar="PORT",
                   help=f"UDP port of --link mavlink on 127.0.0.1 (default {DEFAULT_HIL_PORT})")
    p.add_argument("--can-interface", metavar="NAME", default=None,
                   help="python-can interface (default: CAN_INTERFACE / python-can config, else socketcan vcan0)")
    p.add_argument("--can-channel", metavar="CH", default=None, help="python-can channel (e.g. ws://127.0.0.1:PORT/)")
    add_can_frames_argument(p)
    add_can_auth_argument(p)
    p.add_argument("--sync", choices=SYNC_MODES, default="lockstep", help="lockstep (default) or realtime")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                   help="realtime K times faster than the wall clock (default 1)")
    p.add_argument("--ts", type=float, default=0.1, metavar="S", help="tick (s, default 0.1)")
    p.add_argument("--duration", type=float, default=300.0, metavar="S", help="mission length (s, default 300)")
    p.add_argument("--out", metavar="DIR", default=".", help="run directory for the node's files (default .)")
    p.add_argument("--start-timeout", type=float, default=30.0, metavar="S",
                   help="bound on the wait for the other node (s, default 30)")
    p.add_argument("--json", action="store_true", help="print the node's result JSON as the last line")
    if node == "plant":
        p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                       help="fault on purpose: stop-sensors:N, corrupt:N[:COUNT], replay:N[:COUNT], die:N "
                            "(tick N; repeatable)")
        p.add_argument("--actuator-timeout", type=float, default=None, metavar="S",
                       help="lockstep bound on the wait for the actuator frames of a tick (s, default 2)")
        p.add_argument("--firmware-lost", type=float, default=None, metavar="S",
                       help="realtime: end (status 1) after this long without any frame of the firmware "
                            "(s, default max(1 s, 10 periods)); lockstep uses --actuator-timeout")
        p.add_argument("--progress", action="store_true", help="progress on stderr")
    else:
        p.add_argument("--target", default="f64", metavar="TARGET",
                       help="firmware arithmetic target: f64, f32, fx32, fx16 (any fxW, W 8..32) or analog")
        p.add_argument("--models", default="identified", metavar="identified|thesis|FILE.json",
                       help="initial channel models (identified on the plant, the thesis's fits, or a JSON file "
                            "{channel: [num, den]})")
        p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="parameter table override (repeatable)")
        p.add_argument("--tick-timeout", type=float, default=None, metavar="S",
                       help="step without sensors after this long without HIL_SYNC (lockstep default 0.5 s, "
                            "realtime 3 periods)")
        p.add_argument("--sensor-wait", type=float, default=None, metavar="S",
                       help="step without sensors this long after HIL_SYNC (lockstep default 0.25 s, realtime "
                            "0.75 period)")
        p.add_argument("--lost-ticks", type=int, default=4, metavar="N",
                       help="after a bus failure, step N ticks without sensors (FAILSAFE) before exiting (default 4)")
        p.add_argument("--plant-lost", type=float, default=3.0, metavar="S",
                       help="end (status 1) after this long (wall clock) without any frame of the plant; until "
                            "then the vehicle holds FAILSAFE and recovers when the plant comes back (s, default 3)")
        add_gcs_arguments(p)


def config_from_args(args, node: str) -> NodeConfig:
    """A validated :class:`NodeConfig` from parsed arguments (ValueError on bad input)."""
    params = {}
    for item in getattr(args, "param", []) or []:
        name, sep, val = item.partition("=")
        if not sep:
            raise ValueError(f"--param {item!r}: expected NAME=VALUE")
        try:
            params[name.strip()] = float(val)
        except ValueError:
            raise ValueError(f"--param {item!r}: value is not a number") from None
    cfg = NodeConfig(mission=args.mission, ts=args.ts, duration=args.duration, sync=args.sync,
                     time_scale=args.time_scale, out_dir=args.out, can_interface=args.can_interface,
                     can_channel=args.can_channel, can_frames=getattr(args, "can_frames", None) or DEFAULT_CAN_FRAMES,
                     can_auth=getattr(args, "can_auth", None),
                     target=getattr(args, "target", "f64"),
                     models=getattr(args, "models", "identified"), params=params,
                     inject=list(getattr(args, "inject", []) or []), start_timeout_s=args.start_timeout,
                     tick_timeout_s=getattr(args, "tick_timeout", None),
                     sensor_wait_s=getattr(args, "sensor_wait", None),
                     actuator_timeout_s=getattr(args, "actuator_timeout", None),
                     lost_ticks=getattr(args, "lost_ticks", 4), plant_lost_s=getattr(args, "plant_lost", 3.0),
                     firmware_lost_s=getattr(args, "firmware_lost", None), progress=getattr(args, "progress", False),
                     link=args.link, hil_port=args.hil_port, mavlink=getattr(args, "mavlink", "none"),
                     signing_key=getattr(args, "signing_key", None), home=getattr(args, "home", None),
                     param_file=getattr(args, "param_file", None))
    if os.path.exists(cfg.out_dir) and not os.path.isdir(cfg.out_dir):
        raise ValueError(f"--out {cfg.out_dir} exists and is not a directory")
    return cfg.validate()


def open_node_bus(interface=None, channel=None):
    """Open the node's bus: explicit arguments, else python-can configuration / environment.

    ``auto`` (nothing configured) means ``socketcan``/``vcan0`` when the kernel has it; a node never starts
    a hub itself (the other node could not find it): the orchestrator does, and passes the bus on.
    """
    from hil_bridge.can.bus import BusConfig, resolve_config, socketcan_available

    cfg = resolve_config(interface, channel)
    if cfg.interface == "auto":
        if not socketcan_available("vcan0"):
            raise ValueError("no CAN bus configured and no vcan0 here: give --can-interface remote --can-channel "
                             "ws://127.0.0.1:PORT/ (a hub), or run the mission with --link can")
        cfg = BusConfig("socketcan", "vcan0", {"fd": True})
    try:
        return cfg.open()
    except Exception as exc:
        raise ValueError(f"cannot open CAN bus {cfg.interface} {cfg.channel}: {type(exc).__name__}: {exc}") from None


def _models_arg(models):
    if models in ("identified", "thesis"):
        return models
    with open(models, encoding="utf-8") as fh:
        raw = json.load(fh)
    return {ch: (tuple(float(v) for v in nd[0]), tuple(float(v) for v in nd[1])) for ch, nd in raw.items()}


def build_firmware(cfg: NodeConfig):
    """Parameter table, vehicle image and firmware state for the run, as the in-process mission builds them.

    Mirrors :func:`hil_bridge.scenarios.missions.run_mission` (the exactness test compares the two).
    """
    from hil_bridge.scenarios.missions import mission_params, mission_setup

    table = mission_params()
    if cfg.param_file and os.path.exists(cfg.param_file):
        try:
            table.load(cfg.param_file)          # persisted values first, --param overrides on top
        except OSError as exc:
            raise ValueError(f"--param-file {cfg.param_file}: {exc.strerror}") from None
    for name, v in cfg.params.items():
        ok, why = table.set(name, v)
        if not ok:
            raise ValueError(why)
    try:
        return mission_setup(cfg.mission, cfg.ts, cfg.target, _models_arg(cfg.models), table, cfg.ticks)
    except OSError as exc:
        raise ValueError(f"--models {cfg.models}: {exc.strerror}") from None


def write_json(path, obj) -> str:
    """Write ``obj`` as strict JSON, non-finite floats as null (atomically: temp file then rename)."""
    from hil_bridge.jsonsafe import dump
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        dump(obj, fh, indent=1, default=float)
    os.replace(tmp, path)
    return path


class CsvTicks:
    """Per-tick CSV writer: header once, one row per tick of ``repr`` floats, flushed per row.

    A failing write (disk full, file system gone) must not stop control: it is counted in
    ``write_errors`` (the first one's reason in ``first_error``, one line on stderr) and the row is lost;
    the node keeps flying and reports the count in its result JSON. Opening the file still raises (the
    run cannot start without its directory).
    """

    def __init__(self, path, columns):
        self.path = path
        self.fh = open(path, "w", encoding="utf-8", buffering=1 << 16)
        self.rows = 0
        self.errors = LogErrors(path)
        self._put(",".join(columns) + "\n")

    @property
    def write_errors(self) -> int:
        return self.errors.count

    @property
    def first_error(self):
        return self.errors.first

    def _put(self, line) -> bool:
        try:
            self.fh.write(line)
            self.fh.flush()
            return True
        except (OSError, ValueError) as exc:     # ValueError: file closed under us
            self.errors.add(exc)
            return False

    def write(self, values):
        if self._put(",".join(map(repr, values)) + "\n"):
            self.rows += 1

    def close(self):
        if self.fh is not None:
            try:
                self.fh.close()
            except OSError as exc:
                self.errors.add(exc)
            self.fh = None


def read_csv(path):
    """(columns, float64 array (rows, columns)) of a per-tick CSV (empty array if no rows)."""
    with open(path, encoding="utf-8") as fh:
        cols = fh.readline().strip().split(",")
        rows = []
        for line in fh:
            if not line.endswith("\n"):
                break  # a row cut by a crash
            parts = line.rstrip("\n").split(",")
            if len(parts) == len(cols):
                rows.append([float(x) for x in parts])
    return cols, np.array(rows, dtype=np.float64).reshape(-1, len(cols))


def percentiles(values_s) -> dict:
    """p50 / p99 / max / mean of a list of seconds, in milliseconds (None when empty)."""
    v = np.asarray([x for x in values_s if x == x], dtype=float)
    if v.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    return {"n": int(v.size), "p50_ms": 1e3 * float(np.percentile(v, 50)),
            "p99_ms": 1e3 * float(np.percentile(v, 99)), "max_ms": 1e3 * float(v.max()),
            "mean_ms": 1e3 * float(v.mean())}
