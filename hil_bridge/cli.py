"""The ``hopfield-auv`` command line.

Each subcommand lives in its own module ``hil_bridge/commands/<name>.py`` that provides
``add_parser(subparsers)`` and ``run(args) -> int``. Modules are imported lazily so that
``hopfield-auv study ...`` does not pay for pymavlink or cantools.

Error policy: a bad argument or a bad design input prints one line
``hopfield-auv: error: ...`` on stderr and exits 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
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
}


class CliError(Exception):
    """An error to report to the user as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage too; keep it short)
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hopfield-auv", description=__doc__.splitlines()[0])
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
        Process exit status: 0 success, 1 a run that failed its own checks, 2 bad input.
    """
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (CliError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"hopfield-auv: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("hopfield-auv: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
