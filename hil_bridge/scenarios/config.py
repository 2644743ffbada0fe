"""One mission configuration: what to fly, how long, on which target and link, checked once.

:class:`MissionConfig` is built at the edge (the ``mission`` command and both node commands from argparse,
:func:`MissionConfig.from_args`; a library caller from keywords) and checked when it is built: a bad value
or a bad pair of flags is a ValueError of one line naming the flag. The in-process runner
(:func:`hil_bridge.scenarios.missions.run_mission`), the orchestrator and both nodes
(:class:`hil_bridge.nodes.common.NodeConfig` adds the node-only bounds) take it as it is. The target is a
registry :class:`~firmware_py.targets.registry.Target` from here on, never a name parsed again.

The path-follower flags (``--kx`` ... ``--look-ahead``) are the parameters of :data:`firmware_py.params.PARAMS`
that carry a ``flag``; :func:`flag_params` is the one flag -> parameter map.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from firmware_py.params import PARAMS, ParamTable
from firmware_py.targets.registry import MAX_WORD, MIN_WORD, Target, check_board, get_target, target_names
from hil_bridge.nodes.gcs_host import gcs_options

__all__ = ["MissionConfig", "MISSIONS", "LINKS", "NODE_LINKS", "PIL_LINK", "SYNC_MODES", "MISSION_COMMANDS", "MAX_TICKS",
           "check_ticks", "ticks_for", "flag_params", "flag_dest", "TARGET_HELP"]

MISSIONS = ("schedule", "waypoints")
#: plant <-> firmware links of the two-process bench
NODE_LINKS = ("can", "mavlink")
#: processor in the loop: the C firmware as its own process (host build, or an emulated MCU) on a serial line
PIL_LINK = "pil"
#: every plant <-> firmware link: one process, the two-process bench, or the C firmware in the loop
LINKS = ("inproc",) + NODE_LINKS + (PIL_LINK,)
SYNC_MODES = ("lockstep", "realtime")
#: operator commands every thesis mission starts with (tick 0 is the boot)
MISSION_COMMANDS = ((1, "arm", None), (1, "mode", "MISSION"))
#: help text of ``--target`` (mission command, firmware node), from the target registry
TARGET_HELP = (f"firmware arithmetic target: {', '.join(target_names())} (any fxW, W {MIN_WORD}..{MAX_WORD}); the "
               "native builds need gcc; fixed point and analog get their formats/scales from a float64 reference "
               "run of the same mission")
#: most ticks (samples) of one run: the node bench's limit, also for in-process runs and studies, whose
#: per-tick records are preallocated
MAX_TICKS = 2_000_000


def ticks_for(duration: float, ts: float) -> int:
    """Number of ticks of a run (``round(duration / ts) + 1``)."""
    return int(round(duration / ts)) + 1


def check_ticks(duration_s: float, ts_s: float, flag="--duration / --ts") -> int:
    """Ticks of a run (:func:`ticks_for`); ValueError past :data:`MAX_TICKS`."""
    n = ticks_for(duration_s, ts_s)
    if n > MAX_TICKS:
        raise ValueError(f"{flag}: {duration_s:g} s at a step of {ts_s:g} s gives {n} ticks; at most {MAX_TICKS}")
    return n


def flag_dest(flag: str) -> str:
    """argparse's attribute name of ``flag`` (``--look-ahead`` -> ``look_ahead``)."""
    return flag.lstrip("-").replace("-", "_")


def flag_params() -> dict:
    """``{flag: ParamDef}`` of the parameters with a CLI flag, in table order."""
    return {d.flag: d for d in PARAMS if d.flag}


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


@dataclass(frozen=True)
class MissionConfig:
    """One mission run, checked when built (ValueError, one line naming the flag).

    Attributes
    ----------
    mission : {"schedule", "waypoints"}
    duration, ts : float
        Mission length and firmware/plant step (s); at most :data:`MAX_TICKS` ticks.
    target : Target
        Firmware arithmetic (a name given is parsed here, once, by the registry's ``get_target``).
    link, sync, time_scale
        ``inproc``, ``can`` or ``mavlink``; ``lockstep`` or ``realtime`` (two-process links) K times the wall clock.
    models : "identified", "thesis", a JSON file name or {channel: (num, den)}
    params : dict
        Parameter-table overrides ``{NAME: value}`` (the path-follower flags, ``--param``), range-checked.
    can_interface, can_channel, can_frames, can_auth : str or None
        CAN bus, frame set (None: the nodes' default, fd) and ``--can-auth`` key file; ``--link can`` only.
    mavlink, signing_key, home, param_file : str or None
        Ground-station endpoint (URL, ``"none"``: off) and its options, checked into ``gcs`` (a dict or None).
    board : str or None
        ``--link pil``: where the C firmware runs, an emulated board of the target
        (:attr:`~firmware_py.targets.registry.Target.boards`) or ``host`` (the host build); None: the target's
        default board. Resolved and checked here (:func:`~firmware_py.targets.registry.check_board`).
    """

    mission: str = "waypoints"
    duration: float = 300.0
    ts: float = 0.1
    target: Target | str = "f64"
    link: str = "inproc"
    sync: str = "lockstep"
    time_scale: float = 1.0
    models: str | dict = "identified"
    params: dict = field(default_factory=dict)
    can_interface: str | None = None
    can_channel: str | None = None
    can_frames: str | None = None
    can_auth: str | None = None
    mavlink: str = "none"
    signing_key: str | None = None
    home: str | None = None
    param_file: str | None = None
    board: str | None = None
    gcs: dict | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.mission not in MISSIONS:
            raise ValueError(f"mission must be one of {', '.join(MISSIONS)}, not {self.mission!r}")
        for name in ("duration", "ts", "time_scale"):
            if not _positive(getattr(self, name)):
                raise ValueError(f"--{name.replace('_', '-')} must be a positive number, got {getattr(self, name)!r}")
        if self.ts > 1.0:
            raise ValueError(f"--ts must be at most 1 s, got {self.ts}")
        check_ticks(self.duration, self.ts)
        object.__setattr__(self, "target", get_target(self.target))
        if self.link not in LINKS:
            raise ValueError(f"--link must be one of {', '.join(LINKS)}, not {self.link!r}")
        if self.sync not in SYNC_MODES:
            raise ValueError(f"--sync must be one of {', '.join(SYNC_MODES)}, not {self.sync!r}")
        if self.link == "inproc" and self.sync != "lockstep":
            raise ValueError("--sync realtime needs --link can or --link mavlink")
        if self.link == PIL_LINK:
            self._check_pil()
        elif self.board is not None:
            raise ValueError("--board needs --link pil (the C firmware on an emulated board or the host build)")
        if self.link != "can" and (self.can_interface or self.can_channel or self.can_frames):
            raise ValueError("--can-interface, --can-channel and --can-frames need --link can")
        if self.can_frames is not None:
            from hil_bridge.can.codec import FRAME_SETS
            if self.can_frames not in FRAME_SETS:
                raise ValueError(f"--can-frames must be one of {', '.join(FRAME_SETS)}, not {self.can_frames!r}")
        if self.can_auth and (self.link != "can" or (self.can_frames or "fd") != "fd"):
            raise ValueError("--can-auth needs --link can and the fd frame set (the authenticated frames are CAN FD)")
        object.__setattr__(self, "params", dict(self.params))
        self.param_table(load_file=False)                  # every override in range
        object.__setattr__(self, "gcs", gcs_options(self.mavlink, self.signing_key, self.home, self.param_file))

    def _check_pil(self) -> None:
        """``--link pil``: lockstep, no ground-station endpoint (the C firmware has none); the target's C build is
        checked where the firmware is built (:func:`hil_bridge.pil.run.check_target`: the plant node has no target)."""
        from hil_bridge.nodes.gcs_host import DEFAULT_GCS_URL

        if self.sync != "lockstep":
            raise ValueError("--link pil runs in lockstep only (the firmware's clock is its own)")
        if self.target.c_shell or self.target.boards or self.board is not None:
            # a target without a C build is refused where the firmware is built (hil_bridge.pil.run.check_target)
            object.__setattr__(self, "board", check_board(self.target, self.board))
        if (self.mavlink not in ("none", DEFAULT_GCS_URL) or self.signing_key or self.home or self.param_file):
            raise ValueError("--mavlink, --signing-key, --home and --param-file are not supported with --link pil "
                             "(the C firmware has no ground-station endpoint)")
        object.__setattr__(self, "mavlink", "none")

    @property
    def ticks(self) -> int:
        """Ticks of the run (tick 0 is the boot)."""
        return ticks_for(self.duration, self.ts)

    def replace(self, **changes) -> "MissionConfig":
        """A copy with ``changes``, checked again."""
        return replace(self, **changes)

    def param_table(self, base: ParamTable | None = None, load_file: bool = True) -> ParamTable:
        """The run's parameter table: ``base`` (default: the defaults), the ``--param-file`` values when the
        file exists (``load_file``), then :attr:`params` on top; ValueError (the table's reason) if refused."""
        import os

        p = base.copy() if base is not None else ParamTable()
        if load_file and self.param_file and os.path.exists(self.param_file):
            try:
                p.load(self.param_file)          # persisted values first, the overrides on top
            except OSError as exc:
                raise ValueError(f"--param-file {self.param_file}: {exc.strerror}") from None
        for name, v in self.params.items():
            ok, why = p.set(name, v)
            if not ok:
                raise ValueError(why)
        return p

    @classmethod
    def from_args(cls, args, **changes) -> "MissionConfig":
        """The configuration of parsed ``mission``, ``plant`` or ``firmware`` arguments (missing flags: defaults).

        The path-follower flags (:func:`flag_params`) and ``--param NAME=VALUE`` become :attr:`params`.
        """
        params = {d.name: getattr(args, flag_dest(f)) for f, d in flag_params().items()
                  if getattr(args, flag_dest(f), None) is not None}
        for item in getattr(args, "param", None) or ():
            name, _, val = item.partition("=")
            params[name.strip()] = float(val)
        names = {f.name for f in fields(cls) if f.init} - {"params"}
        kw = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
        kw["mission"] = getattr(args, "mission", None) or args.name
        return cls(params=params, **{**kw, **changes})
