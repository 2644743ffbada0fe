"""The target registry: one :class:`Target` record per arithmetic the firmware runs on.

Every list of targets in the project (CLI choices, node flags, image builders, the C shell, benchmarks) is
derived from :data:`TARGETS`. A name is parsed once, at the edge (CLI flag, file, function argument), with
:func:`get_target`; the :class:`Target` object is what travels inward. Adding a target is one entry here plus
its channel module.

This module imports nothing from the rest of ``firmware_py`` so that every room may import it.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = ["Target", "TARGETS", "REFERENCE", "MIN_WORD", "MAX_WORD", "HOST_BOARD", "get_target", "target_names",
           "fixed_target", "board_names", "check_board"]

#: fixed-point word lengths a ``fxW`` target may have
MIN_WORD, MAX_WORD = 8, 32


@dataclass(frozen=True)
class Target:
    """One firmware target.

    Attributes
    ----------
    name : str
        What the user types (``f64``, ``fx16``, ``c-f32``, ...).
    kind : {'float', 'fixed', 'analog', 'record'}
        Family of its images (:class:`firmware_py.design.target_image.TargetImage`).
    dtype : numpy dtype type or None
        Working precision of a float target.
    word_bits : int or None
        Word length of a fixed-point target.
    channel_module : str
        Module (relative to :mod:`firmware_py.targets`) of the channel step code.
    native : bool
        Step code compiled from ``firmware_py/c/`` (needs a C compiler).
    c_shell : bool
        The whole vehicle step runs in C (``vehicle.c``).
    needs_ranges : bool
        Its image needs the signal ranges of a float64 reference run (fixed point, analog).
    listed : bool
        Offered as a choice in the CLI and the mission runners.
    boards : tuple of str
        Emulated MCU boards (QEMU machines, :data:`hil_bridge.pil.build.BOARDS`) the C build is cross-built for
        and runs on in the processor-in-the-loop link, the default first; empty: no board.
    summary : str
        One line for help texts.
    """

    name: str
    kind: str
    dtype: type | None = None
    word_bits: int | None = None
    channel_module: str = ""
    native: bool = False
    c_shell: bool = False
    needs_ranges: bool = False
    listed: bool = True
    boards: tuple = ()
    summary: str = ""

    def __str__(self) -> str:
        return self.name

    @property
    def board(self) -> str | None:
        """The default emulated board of the C build (the first of :attr:`boards`), or None."""
        return self.boards[0] if self.boards else None

    @property
    def is_float(self) -> bool:
        """Float target (f64, f32 or a C float build)."""
        return self.kind == "float"

    @property
    def is_fixed(self) -> bool:
        """Fixed-point target (fxW or a C fixed-point build)."""
        return self.kind == "fixed"


def fixed_target(word_bits: int) -> Target:
    """The Python fixed-point target ``fx<word_bits>``; ValueError outside MIN_WORD..MAX_WORD."""
    w = int(word_bits)
    if not MIN_WORD <= w <= MAX_WORD:
        raise ValueError(f"fixed-point word length must be {MIN_WORD}..{MAX_WORD} bits, got {w} ('fx{w}')")
    return Target(f"fx{w}", "fixed", word_bits=w, channel_module="fixed", needs_ranges=True,
                  listed=w in (16, 32), summary=f"integer state, {w}-bit words, Q formats from range analysis")


#: every named target, in the order help texts list them (``fxW`` accepts any W in MIN_WORD..MAX_WORD)
TARGETS: dict[str, Target] = {t.name: t for t in (
    Target("f64", "float", dtype=np.float64, channel_module="f64", summary="reference step code, float64"),
    Target("f32", "float", dtype=np.float32, channel_module="f32", summary="reference step code, float32"),
    fixed_target(32),
    fixed_target(16),
    Target("analog", "analog", channel_module="analog", needs_ranges=True,
           summary="the thesis's circuit: integrators, AD534 multipliers, +-10 V rails"),
    Target("record", "record", dtype=np.float64, channel_module="record", listed=False,
           summary="f64 reference logging every signal for range analysis"),
    # the single-precision build needs the M4F's FPU; the integer-only build runs on the M3 and on the M4F
    Target("c-f32", "float", dtype=np.float32, channel_module="c_channel", native=True, c_shell=True,
           boards=("mps2-an386",), summary="the f32 step code compiled from C"),
    Target("c-fx32", "fixed", word_bits=32, channel_module="c_channel", native=True, c_shell=True, needs_ranges=True,
           boards=("mps2-an385", "mps2-an386"), summary="the fx32 step code compiled from C, bit-exact integers"),
)}

#: the reference target every other one is compared with (and the default)
REFERENCE = "f64"
#: the "board" of the host build of the C firmware (an executable on this machine, the same C as the MCU's)
HOST_BOARD = "host"

_FX = re.compile(r"fx(\d+)")


def get_target(target) -> Target:
    """The :class:`Target` named ``target`` (a Target is returned as is).

    Raises
    ------
    ValueError
        Unknown name, or a ``fxW`` word length outside MIN_WORD..MAX_WORD.
    """
    if isinstance(target, Target):
        return target
    name = str(target)
    if name in TARGETS:
        return TARGETS[name]
    m = _FX.fullmatch(name)
    if m:
        return fixed_target(int(m.group(1)))
    raise ValueError(f"target must be {', '.join(target_names())} or fx<{MIN_WORD}..{MAX_WORD}>, not {target!r}")


def target_names(*, kind: str | None = None, native: bool | None = None, listed: bool = True) -> tuple[str, ...]:
    """Names of the registered targets, filtered by ``kind``, ``native`` and ``listed``."""
    return tuple(t.name for t in TARGETS.values()
                 if (not listed or t.listed) and (kind is None or t.kind == kind)
                 and (native is None or t.native == native))


def board_names() -> tuple[str, ...]:
    """Every board a registered target runs on (emulated MCUs in registry order), then :data:`HOST_BOARD`."""
    out = []
    for t in TARGETS.values():
        out += [b for b in t.boards if b not in out]
    return (*out, HOST_BOARD)


def check_board(target, board: str | None) -> str:
    """The board ``target``'s C firmware runs on: ``board``, or the target's default (:attr:`Target.board`).

    Raises
    ------
    ValueError
        One line: the target has no C build on a board, or ``board`` does not fit it (e.g. the f32 build on the
        Cortex-M3, which has no FPU).
    """
    t = get_target(target)
    if not t.c_shell and not t.boards:
        raise ValueError(f"--target {t} has no C build to run on a board")
    if board is None:
        return t.board or HOST_BOARD
    board = str(board)
    if board == HOST_BOARD or board in t.boards:
        return board
    if board not in board_names():
        raise ValueError(f"--board must be one of {', '.join(board_names())}, not {board!r}")
    fits = " or ".join((*t.boards, HOST_BOARD))
    raise ValueError(f"--board {board} does not fit --target {t}: its C build runs on {fits}")
