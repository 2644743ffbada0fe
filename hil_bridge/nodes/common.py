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
``firmware_report.txt``  C firmware  ``--link pil``: its bench lines (fw-budget, fw-rx, fw-end; plat_report)
=====================  ========  ===============================================================

With ``--link pil`` the firmware is the C program (:mod:`hil_bridge.pil`): ``firmware_ticks.csv`` and
``firmware_result.json`` are written by the bench from what the plant received and the firmware's report lines.

Numbers in the CSV files are Python ``repr`` floats (shortest round trip), so they read back bit for bit.
"""
from __future__ import annotations

import math
import os

import numpy as np

from hil_bridge.log_errors import LogErrors
from hil_bridge.nodes.gcs_host import DEFAULT_GCS_URL
from hil_bridge.scenarios.config import MISSION_COMMANDS, NODE_LINKS, PIL_LINK, SYNC_MODES, MissionConfig, ticks_for

__all__ = ["NodeConfig", "config_from_args", "open_node_bus", "ticks_for", "SYNC_MODES",
           "parse_injections", "write_json", "read_csv", "percentiles", "MISSION_COMMANDS", "build_firmware",
           "CsvTicks", "NODE_LINKS", "DEFAULT_HIL_PORT"]

#: default HIL port of ``--link mavlink`` (PX4's simulator port); the orchestrator picks a free one
DEFAULT_HIL_PORT = 4560
INJECTIONS = ("stop-sensors", "corrupt", "replay", "die")
#: the nodes' default: fd (5.3 frames per tick instead of 14.3, the same signals and scaling; the bus already
#: needs CAN FD for THETA_*); classic for 8-byte sensor/actuator/status frames
DEFAULT_CAN_FRAMES = "fd"
#: the node's own settings and their defaults; the rest of a node run is its MissionConfig
_NODE_DEFAULTS = {"out_dir": ".", "inject": (), "start_timeout_s": 30.0, "tick_timeout_s": None, "sensor_wait_s": None,
                  "actuator_timeout_s": None, "lost_ticks": 4, "plant_lost_s": 3.0, "firmware_lost_s": None,
                  "progress": False, "hil_port": DEFAULT_HIL_PORT}


def _off_can(link: str) -> dict:
    """A node off the CAN link ignores the CAN bus flags (its command line and defaults carry them)."""
    return {} if link == "can" else dict.fromkeys(("can_interface", "can_channel", "can_frames"))


class NodeConfig:
    """Configuration of one node run (both nodes of a run get the same one).

    ``run``, a :class:`~hil_bridge.scenarios.config.MissionConfig` (checked when built), holds the mission:
    its fields read through (``cfg.ts``, ``cfg.target``, ``cfg.ticks``, ...). The node's own settings
    (:data:`_NODE_DEFAULTS`: run directory, fault injections, wait bounds, HIL port) are attributes, checked by
    :meth:`validate`. ``NodeConfig(ts=0.02, out_dir=...)`` takes both kinds by name; the mission then defaults
    to the nodes' link ``can`` with the ground-station endpoint on.
    """

    def __init__(self, run: MissionConfig | None = None, **kw):
        node = {k: kw.pop(k, v) for k, v in _NODE_DEFAULTS.items()}
        if run is None:
            kw = {"link": "can", "mavlink": DEFAULT_GCS_URL, **kw}
            run = MissionConfig(**{**kw, **_off_can(kw["link"])})
        elif kw:
            raise TypeError(f"NodeConfig: {', '.join(kw)} belong to its MissionConfig")
        self.run = run
        self.__dict__.update(node, inject=list(node["inject"]))

    def __getattr__(self, name):
        if name == "run":                  # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.run, name)

    @property
    def can_frames(self) -> str:
        """The CAN frame set (the nodes' default fd unless ``--can-frames`` says otherwise; ``--link pil``: the
        serial line carries the classic frames, :data:`hil_bridge.can.c_frames.FRAME_SET`)."""
        if self.run.link == PIL_LINK:
            return "classic"
        return self.run.can_frames or DEFAULT_CAN_FRAMES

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
        """Raise ValueError (one line) for a bad node setting (the mission's were checked when it was built)."""
        if self.link not in NODE_LINKS + (PIL_LINK,):
            raise ValueError(f"--link must be one of {', '.join(NODE_LINKS + (PIL_LINK,))}, not {self.link!r}")
        if not (isinstance(self.start_timeout_s, (int, float)) and math.isfinite(self.start_timeout_s)
                and self.start_timeout_s > 0):
            raise ValueError(f"--start-timeout must be a positive number, got {self.start_timeout_s!r}")
        for v in (self.tick_timeout_s, self.sensor_wait_s, self.actuator_timeout_s):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"timeouts must be positive seconds, got {v!r}")
        if self.lost_ticks < 3:
            raise ValueError("--lost-ticks must be at least 3 (the watchdog needs 3 ticks)")
        for name, v in (("--plant-lost", self.plant_lost_s), ("--firmware-lost", self.firmware_lost_s)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 3600):
                raise ValueError(f"{name} must be in (0, 3600] s, got {v!r}")
        parse_injections(self.inject)
        self.can_auth_key()
        if not (isinstance(self.hil_port, int) and 1 <= self.hil_port <= 65535):
            raise ValueError(f"--hil-port must be a UDP port 1..65535, got {self.hil_port!r}")
        return self

    def can_auth_key(self):
        """The ``--can-auth`` key (32 bytes) or None; ValueError (one line) for a bad key file."""
        if not self.can_auth:
            return None
        from hil_bridge.can.secoc import load_key
        return load_key(self.can_auth)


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


def config_from_args(args, node: str) -> NodeConfig:
    """A validated :class:`NodeConfig` from parsed node arguments (ValueError on bad input)."""
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out} exists and is not a directory")
    # the node's own settings by their flags (--out, --start-timeout, ...); a flag the node lacks: the default
    node_only = {k: getattr(args, "out" if k == "out_dir" else k.removesuffix("_s"), v)
                 for k, v in _NODE_DEFAULTS.items()}
    return NodeConfig(MissionConfig.from_args(args, **_off_can(args.link)), **node_only).validate()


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


def build_firmware(cfg: NodeConfig):
    """Parameter table, vehicle image and firmware state for the run, as the in-process mission builds them.

    Mirrors :func:`hil_bridge.scenarios.missions.run_mission` (the exactness test compares the two).
    """
    from hil_bridge.scenarios.missions import mission_setup

    table = cfg.run.param_table()      # the --param-file values, --param overrides on top
    try:
        return mission_setup(cfg.mission, cfg.ts, cfg.target, cfg.models, table, cfg.ticks)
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

    A failing write (disk full, file system gone) must not stop control: it is counted in ``errors`` (a
    :class:`~hil_bridge.log_errors.LogErrors`: count, the first one's reason, one line on stderr), the row is lost;
    the node keeps flying and reports the count in its result JSON. Opening the file still raises (the
    run cannot start without its directory).
    """

    def __init__(self, path, columns):
        self.path = path
        self.fh = open(path, "w", encoding="utf-8", buffering=1 << 16)
        self.rows = 0
        self.errors = LogErrors(path)
        self._put(",".join(columns) + "\n")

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
