"""Typed argument converters shared by every CLI command (argparse ``type=`` callables).

Every value the user types is checked while the command line is parsed, before anything runs: a bad one
ends the command with one line ``hopfield-auv: error: --flag: why, got 'value'`` and exit status 2 (the
parser in :mod:`hil_bridge.cli` formats it). A converter raises :class:`argparse.ArgumentTypeError` with
the reason; argparse adds the flag.

- :func:`number` a finite float in a range (rejects nan, inf, '' and anything outside the range);
  :func:`param_number` takes the range and unit from the parameter table (:mod:`firmware_py.params`,
  the one source of truth for tunables);
- :func:`integer` a whole number in a range, :data:`port` 1..65535;
- :func:`text` a non-empty string, :func:`existing_file`, :func:`out_dir`
  (created and probe-written at parse time), :func:`out_file` (its directory probe-written);
- domain values: :func:`target`, :func:`targets`, :func:`mavlink_url`, :func:`home`, :func:`signing_key`,
  :func:`param_file`, :func:`param_assignment`, :func:`models`, :func:`wpl_or_builtin`.

Numeric converters carry ``number_kind`` (``"float"``/``"int"``), ``lo``/``hi`` and ``range_text`` so a test
can walk the parsers and a help text can quote the range; ``__name__`` is what argparse calls the value.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import tempfile

from firmware_py.targets.registry import get_target
from hil_bridge.mavlink.loopback import is_loopback_host
from hil_bridge.scenarios.config import MAX_TICKS, check_ticks

__all__ = ["number", "param_number", "param_integer", "integer", "port", "text", "checked_by", "existing_file",
           "can_auth_key", "out_dir", "out_file", "target", "targets", "mavlink_url", "home", "signing_key",
           "param_file", "param_assignment", "models", "wpl_or_builtin", "MAX_TICKS", "check_ticks", "STEP_S",
           "MISSION_S", "TIME_SCALE"]

#: largest file a converter reads to validate it (models, WPL, parameter files are a few kB)
_MAX_READ_BYTES = 1 << 20


def _fail(why: str, value) -> argparse.ArgumentTypeError:
    shown = str(value) if len(str(value)) <= 80 else str(value)[:77] + "..."     # the line stays one line
    return argparse.ArgumentTypeError(f"{why}, got {shown!r}")


def _g(v: float) -> str:
    """Short number text: 0.1, 3.4, 1e6, 1e-4 (not 1e+06)."""
    return f"{v:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _range_text(lo, hi, lo_open, hi_open, unit, fmt=_g) -> str:
    """' in (0, 1] s', ' >= 3', '' (no bounds); unit '1' (dimensionless) is not shown."""
    u = f" {unit}" if unit and unit != "1" else ""
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if lo_open else '>='} {fmt(lo)}{u}"
    if lo is None:
        return f" {'<' if hi_open else '<='} {fmt(hi)}{u}"
    return f" in {'(' if lo_open else '['}{fmt(lo)}, {fmt(hi)}{')' if hi_open else ']'}{u}"


def number(lo=None, hi=None, *, lo_open=False, hi_open=False, unit="", why="", name=None):
    """Converter: a finite float in [lo, hi] (``lo_open``/``hi_open``: strict bound).

    Parameters
    ----------
    lo, hi : float, optional
        Bounds (None: none on that side; a finite float is still required).
    lo_open, hi_open : bool
        Exclude the bound itself (``number(0, lo_open=True)``: positive).
    unit : str
        Shown in the error and in ``--help``.
    why : str
        Short reason for the range, appended to the error.
    name : str, optional
        What argparse calls the value; default from the range.

    Returns
    -------
    callable
        ``conv(text) -> float``; raises :class:`argparse.ArgumentTypeError`.
    """
    return _ranged("float", _finite_float, lo, hi, lo_open, hi_open, unit, why, name, _g)


def _finite_float(s: str) -> float:
    v = float(s)
    if not math.isfinite(v):
        raise ValueError(s)
    return v


def _ranged(kind, parse, lo, hi, lo_open, hi_open, unit, why, name, fmt):
    """The converter of :func:`number` (``kind`` "float") and :func:`integer` ("int"): ``parse`` then the range."""
    rng = _range_text(lo, hi, lo_open, hi_open, unit, fmt)
    what = "finite number" if kind == "float" else "whole number"
    need = f"must be a {what}{rng}" + (f" ({why})" if why else "")

    def conv(text_value: str):
        try:
            v = parse(str(text_value).strip())
        except ValueError:
            raise _fail(need, text_value) from None
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise _fail(need, text_value)
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise _fail(need, text_value)
        return v

    conv.__name__ = name or f"{'number' if kind == 'float' else what}{rng}"
    conv.number_kind, conv.lo, conv.hi = kind, lo, hi
    conv.unit, conv.range_text = unit, rng.strip()
    return conv


def param_number(*names, why=""):
    """Converter: a finite float in the range of the parameters ``names`` of :data:`firmware_py.params.PARAMS`.

    With several names (the same quantity on several channels, e.g. every ``*_LAMBDA``) the range is
    their union. The unit is the first parameter's.
    """
    from firmware_py.params import ParamTable

    table = ParamTable()
    defs = [table.definition(n) for n in names]
    lo, hi = min(d.min for d in defs), max(d.max for d in defs)
    src = ", ".join(names)
    conv = number(lo, hi, unit=defs[0].unit, why=why or f"parameter {src}")
    conv.params = tuple(names)
    return conv


def integer(lo=None, hi=None, *, unit="", why="", name=None):
    """Converter: a whole number (decimal digits, no exponent) in [lo, hi]."""
    return _ranged("int", lambda s: int(s, 10), lo, hi, False, False, unit, why, name, str)


def param_integer(name, why=""):
    """Converter: a whole number in the range of parameter ``name`` (ticks, sub-steps)."""
    from firmware_py.params import ParamTable

    d = ParamTable().definition(name)
    conv = integer(int(math.ceil(d.min)), int(math.floor(d.max)), why=why or f"parameter {name}")
    conv.params = (name,)
    return conv


#: a firmware / plant / study step (s): 0.1 ms (10 kHz) .. 1 s; the thesis uses 0.01..0.1
STEP_S = number(1e-4, 1.0, unit="s")
#: mission length (s) of the in-process and the two-process runs (2e6 ticks at the default 0.1 s)
MISSION_S = number(0.0, 2e5, lo_open=True, unit="s")
#: realtime speed-up against the wall clock
TIME_SCALE = number(0.01, 1000.0, why="times the wall clock")

#: a UDP/TCP port
port = integer(1, 65535, name="port 1..65535")


def text(what="a value", strip=True):
    """Converter: a non-empty string without control characters (returned stripped unless ``strip`` is False)."""
    def conv(text_value: str) -> str:
        s = str(text_value).strip()
        if not s:
            raise _fail(f"needs {what}", text_value)
        if any(ord(c) < 32 for c in s):
            raise _fail("must not contain control characters", text_value)
        return s if strip else str(text_value)

    conv.__name__ = what
    return conv


def _path(text_value, what):
    # a file name is used as typed (a name may end in a space); it must not be blank
    return text(what, strip=False)(text_value)


def existing_file(what="a readable file"):
    """Converter: the path of an existing, readable regular file."""
    def conv(text_value: str) -> str:
        p = _path(text_value, what)
        if not os.path.exists(p):
            raise _fail("no such file", p)
        if not os.path.isfile(p):
            raise _fail("is not a regular file", p)
        try:
            with open(p, "rb") as fh:
                fh.read(1)
        except OSError as exc:
            raise _fail(f"cannot read it: {exc.strerror or exc}", p) from None
        return p

    conv.__name__ = what
    return conv


def _probe_dir(d: str) -> None:
    """Create and remove a file in directory ``d`` (OSError if that is not possible)."""
    fd, probe = tempfile.mkstemp(prefix=".hopfield-auv-probe-", dir=d)
    try:
        os.write(fd, b"x")
    finally:
        os.close(fd)
        os.unlink(probe)


def out_dir(text_value: str) -> str:
    """Converter: a run directory, created if missing and probe-written, so a run never ends on it."""
    p = _path(text_value, "a directory")
    if os.path.exists(p) and not os.path.isdir(p):
        raise _fail("exists and is not a directory", p)
    try:
        os.makedirs(p, exist_ok=True)
    except OSError as exc:
        raise _fail(f"cannot create the directory: {exc.strerror or exc}", p) from None
    try:
        _probe_dir(p)
    except OSError as exc:
        raise _fail(f"cannot write into the directory: {exc.strerror or exc}", p) from None
    return p


out_dir.__name__ = "directory"


def out_file(suffix=None, what=None):
    """Converter: a file to write at the end of a run; its directory must exist and take a file now.

    ``suffix`` (e.g. ``".png"``): the name must end with it (case-insensitive). An existing file is
    opened for append (not changed); a missing one is not created here.
    """
    what = what or (f"a {suffix} file name" if suffix else "a file name")

    def conv(text_value: str) -> str:
        p = _path(text_value, what)
        if suffix and not p.lower().endswith(suffix):
            raise _fail(f"needs {what}", p)
        if os.path.isdir(p):
            raise _fail("is a directory", p)
        d = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(d):
            raise _fail(f"directory {d} does not exist", p)
        try:
            if os.path.exists(p):
                with open(p, "ab"):
                    pass
            else:
                _probe_dir(d)
        except OSError as exc:
            raise _fail(f"cannot write it: {exc.strerror or exc}", p) from None
        return p

    conv.__name__ = what
    return conv


def _lazy(module: str, name: str):
    """``module.name`` imported on the first call (the CLI's start does not pay for what a command does not use)."""
    def call(*args):
        return getattr(importlib.import_module(module), name)(*args)
    return call


def checked_by(check, what: str, read=None, drop: str = ""):
    """Converter: the value read by ``read`` (default :func:`text`) and accepted by ``check(value)``.

    ``check`` raises ValueError with the reason (``drop``, a prefix naming the flag, removed: argparse names
    it) or OSError for a file it cannot read; either becomes one argparse error line.
    """
    read = read or text(what)

    def conv(text_value: str) -> str:
        s = read(text_value)
        try:
            check(s)
        except OSError as exc:
            raise _fail(f"cannot read it: {exc.strerror or exc}", s) from None
        except ValueError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise argparse.ArgumentTypeError(msg.replace(drop, "", 1) if drop else msg) from None
        return s

    conv.__name__ = what
    return conv


def target(text_value: str):
    """Converter: a registry target name -> its :class:`~firmware_py.targets.registry.Target` (parsed once, here)."""
    s = text("a target")(text_value)
    try:
        return get_target(s)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).splitlines()[0]) from None


target.__name__ = "target"


def targets(text_value: str) -> tuple:
    """Converter: a comma list of targets to compare with the f64 reference -> tuple of Target (f64 not allowed)."""
    s = text("a comma list of targets")(text_value)
    items = [t.strip() for t in s.split(",") if t.strip()]
    if not items:
        raise _fail("needs at least one target", text_value)
    if "f64" in items:
        raise _fail("f64 is the reference; list the targets to compare (f32, fx32, fx16, analog)", text_value)
    return tuple(target(t) for t in items)


targets.__name__ = "target list"

#: pymavlink URL schemes the CLI accepts (UDP and TCP on loopback)
_URL_KINDS = ("udpin", "udpout", "udp", "tcp", "tcpin")


def mavlink_url(allow_none=False):
    """Converter: a pymavlink UDP/TCP URL ``kind:host:port`` (port 1..65535; a bound socket on loopback).

    With ``allow_none`` the word ``none`` (any case) is accepted too and returned as ``"none"``.
    """
    example = "udpin:127.0.0.1:14550" if not allow_none else "none or udpout:127.0.0.1:14550"

    def conv(text_value: str) -> str:
        s = text("a URL")(text_value)
        if allow_none and s.lower() == "none":
            return "none"
        kind, sep, rest = s.partition(":")
        host, sep2, port_text = rest.rpartition(":")
        if not (sep and sep2 and kind in _URL_KINDS and host):
            raise _fail(f"must be a pymavlink UDP/TCP URL like {example}", s)
        if not (port_text.isdigit() and 1 <= int(port_text) <= 65535):
            raise _fail("port must be 1..65535", s)
        if not is_loopback_host(host) or host == "::1":     # pymavlink's UDP/TCP sockets are IPv4 only
            raise _fail("talks only on IPv4 loopback (127.0.0.1 or localhost)", s)
        return s

    conv.__name__ = "URL"
    return conv


#: ``LAT,LON[,ALT]`` (deg, deg, m), checked by :func:`hil_bridge.mavlink.geo.parse_home`
home = checked_by(_lazy("hil_bridge.mavlink.geo", "parse_home"), "LAT,LON[,ALT]")


#: a readable MAVLink 2 signing key file (32 bytes or 64 hex digits)
signing_key = checked_by(_lazy("hil_bridge.mavlink.endpoint", "load_signing_key"), "key file",
                         read=existing_file("a key file"))


#: a readable ``--can-auth`` key file (32 bytes or 64 hex digits, :func:`hil_bridge.can.secoc.load_key`)
can_auth_key = checked_by(_lazy("hil_bridge.can.secoc", "load_key"), "key file", read=existing_file("a key file"),
                          drop="--can-auth ")


def param_file(text_value: str) -> str:
    """Converter: a parameter file; loaded and range-checked now when it exists, else its directory must exist."""
    from firmware_py.params import ParamTable

    p = _path(text_value, "a parameter file")
    if os.path.isdir(p):
        raise _fail("is a directory", p)
    if os.path.exists(p):
        if os.path.getsize(p) > _MAX_READ_BYTES:
            raise _fail("is too large for a parameter file", p)
        try:
            ParamTable().load(p)
        except OSError as exc:
            raise _fail(f"cannot read it: {exc.strerror or exc}", p) from None
        except (ValueError, TypeError, AttributeError) as exc:      # bad JSON or an entry out of range
            raise argparse.ArgumentTypeError(str(exc).splitlines()[0]) from None
    elif not os.path.isdir(os.path.dirname(os.path.abspath(p))):
        raise _fail("its directory does not exist", p)
    return p


param_file.__name__ = "parameter file"


def param_assignment(text_value: str) -> str:
    """Converter: ``NAME=VALUE`` for a parameter of the table, VALUE finite and within its range."""
    from firmware_py.params import ParamTable

    s = text("NAME=VALUE")(text_value)
    name, sep, val = s.partition("=")
    if not sep or not name.strip():
        raise _fail("expected NAME=VALUE", s)
    ok, why = ParamTable().set(name.strip(), val.strip())
    if not ok:
        raise argparse.ArgumentTypeError(why)
    return s


param_assignment.__name__ = "NAME=VALUE"


def _builtin_or_file(text_value, builtins, what, kind, file_what=None):
    """``(name, None)`` for one of ``builtins``, else ``(None, path)`` of a readable file of at most 1 MiB."""
    s = _path(text_value, what)
    if s in builtins:
        return s, None
    p = existing_file(file_what or what)(s)
    if os.path.getsize(p) > _MAX_READ_BYTES:
        raise _fail(f"is too large for a {kind} file", p)
    return None, p


def models(text_value: str) -> str:
    """Converter: ``identified``, ``thesis`` or a JSON file ``{channel: [num, den]}`` of first-order models.

    The file needs exactly the channels course, depth and surge, each ``[[b], [1, a]]`` (finite numbers,
    b != 0), as :func:`firmware_py.design.vehicle_image.build_vehicle_image` takes them.
    """
    from firmware_py.design.vehicle_image import CHANNELS, _check_models

    name, p = _builtin_or_file(text_value, ("identified", "thesis"), "identified, thesis or FILE.json", "models")
    if name:
        return name
    try:
        with open(p, encoding="utf-8") as fh:
            raw = json.load(fh)
    except (OSError, ValueError) as exc:
        raise _fail(f"not a JSON file ({type(exc).__name__})", p) from None
    shape = 'a JSON object {"course": [[b], [1, a]], "depth": ..., "surge": ...}'
    if not isinstance(raw, dict) or set(raw) != set(CHANNELS):
        raise _fail(f"needs {shape}", p)
    for ch, nd in raw.items():
        ok = (isinstance(nd, list) and len(nd) == 2 and all(isinstance(x, list) for x in nd)
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for x in nd for v in x))
        if not ok:
            raise _fail(f"{ch}: needs [[b], [1, a]] numbers", p)
    try:
        _check_models({ch: (tuple(nd[0]), tuple(nd[1])) for ch, nd in raw.items()})
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{p}: {exc}") from None
    return p


models.__name__ = "identified|thesis|FILE.json"


def wpl_or_builtin(text_value: str) -> str:
    """Converter: ``waypoints``, ``schedule`` or a QGC WPL 110 file, parsed and range-checked now."""
    from hil_bridge.mavlink.wpl import parse_wpl

    name, p = _builtin_or_file(text_value, ("waypoints", "schedule"), "waypoints, schedule or FILE", "mission",
                               "waypoints, schedule or a QGC WPL file")
    if name:
        return name
    try:
        with open(p, encoding="utf-8") as fh:
            parse_wpl(fh.read(), p)
    except UnicodeDecodeError:
        raise _fail("is not a text file", p) from None
    except OSError as exc:
        raise _fail(f"cannot read it: {exc.strerror or exc}", p) from None
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return p


wpl_or_builtin.__name__ = "mission"
