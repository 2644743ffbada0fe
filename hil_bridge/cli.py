"""The ``hopfield-auv`` command line.

Each subcommand lives in its own module ``hil_bridge/commands/<name>.py`` that provides
``add_parser(subparsers)`` and ``run(args) -> int``. Modules are imported lazily so that
``hopfield-auv study ...`` does not pay for pymavlink or cantools.

Error policy: a bad argument or a bad design input prints one line
``hopfield-auv: error: ...`` on stderr and exits 2, never a traceback. Flags are checked while the
command line is parsed (typed converters of :mod:`hil_bridge.commands._args`), so no run starts on a
bad value; every subcommand parser reports as ``hopfield-auv`` (not ``hopfield-auv mission``).
:func:`main` returns the exit status, also for a parse error (it does not raise ``SystemExit``).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

__all__ = ["main", "CliError", "COMMANDS"]

#: subcommand name -> (module, one-line help)
COMMANDS = {
    "study": ("hil_bridge.commands.study", "run a single-channel thesis study (network, first-order, linear, pendulum)"),
    "sysid": ("hil_bridge.commands.sysid", "identify the AUV channel models (Tables 4-1..4-3)"),
    "trim": ("hil_bridge.commands.trim", "trim and linearize the NPS AUV at a forward speed"),
    "mission": ("hil_bridge.commands.mission", "fly an AUV mission (schedule or waypoints)"),
    "accuracy": ("hil_bridge.commands.accuracy", "compare hardware targets against the f64 reference"),
    "plant": ("hil_bridge.commands.plant", "run the AUV plant node (HIL)"),
    "firmware": ("hil_bridge.commands.firmware", "run the vehicle firmware node (HIL)"),
    "gcs": ("hil_bridge.commands.gcs", "MAVLink ground-station monitor and command"),
    "image": ("hil_bridge.commands.image", "build a firmware image; write it as JSON or a C header"),
    "campaign": ("hil_bridge.commands.campaign", "Monte Carlo campaign of missions on dispersed plants and sensors"),
}


class CliError(Exception):
    """An error to report to the user as one line, exit status 2."""


PROG = "hopfield-auv"


def _one_line(message: str) -> str:
    """argparse's ``argument --ts: why`` as ``--ts: why``, on one line."""
    msg = " ".join(str(message).split())
    return msg[len("argument "):] if msg.startswith("argument ") else msg


class _Parser(argparse.ArgumentParser):
    """argparse parser whose errors are one line ``hopfield-auv: error: ...`` and exit status 2.

    Used for the top-level parser and every subcommand parser, so the line names the program, not
    ``hopfield-auv mission`` (argparse's default prog of a subparser), and prints no usage block.
    """

    def error(self, message):
        sys.stderr.write(f"{PROG}: error: {_one_line(message)}\n")
        raise SystemExit(2)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (modname, help_text) in COMMANDS.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name != modname:
                raise
            continue  # command not built yet
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.add_parser(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hopfield-auv`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Process exit status: 0 success, 1 a run that failed its own checks (or an I/O error mid-run),
        2 bad input (also argparse's errors: this returns, it does not raise ``SystemExit``).
    """
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:       # a parse error (2, already reported on one line) or --help (0)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args._run(args) or 0)
    except (CliError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"{PROG}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{PROG}: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader went away (``| head``): no traceback, and no second one when Python flushes stdout
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 1
    except OSError as exc:
        # the environment failed mid-run (disk full, a file removed under us): the input was checked
        # while parsing, so this is a run that could not finish (1), reported on one line
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"{PROG}: error: {where}{exc.strerror or exc}\n")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
