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

__all__ = ["Target", "TARGETS", "REFERENCE", "MIN_WORD", "MAX_WORD", "get_target", "target_names", "fixed_target"]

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
    board : str or None
        Emulated MCU board the C build is cross-built for (processor in the loop), if any.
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
    board: str | None = None
    summary: str = ""

    def __str__(self) -> str:
        return self.name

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
    Target("c-f32", "float", dtype=np.float32, channel_module="c_channel", native=True, c_shell=True,
           summary="the f32 step code compiled from C"),
    Target("c-fx32", "fixed", word_bits=32, channel_module="c_channel", native=True, c_shell=True, needs_ranges=True,
           summary="the fx32 step code compiled from C, bit-exact integers"),
)}

#: the reference target every other one is compared with (and the default)
REFERENCE = "f64"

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
