# Q formats and mode names for the fixed-point targets.
# hopfield-auv, fixedpoint package.
"""Q formats, rounding modes and overflow modes.

A fixed-point number is stored as a raw integer ``r`` (always a numpy ``int64``
here) and means ``r * 2**-frac_bits``.  A :class:`QFormat` fixes signedness,
word length and fraction length; the fraction length may be negative (coarse
steps larger than 1) or larger than the word (all values below 1).

String forms: ``str(QFormat(True, 16, 12)) == "s16.12"`` (sign, word length,
fraction length; ``"u16.12"`` for unsigned) and ``QFormat(True, 16, 12).q_notation
== "Q3.12"`` (ARM/TI notation: integer bits *excluding* the sign, fraction bits;
``"UQ4.12"`` for unsigned).  ``QFormat.parse`` reads both.

Mode names and their counterparts in other tools:

==============  =========================  ===================  =============
name here       behaviour                  MATLAB fimath        apytypes
==============  =========================  ===================  =============
``floor``       toward -inf (truncate)     ``Floor``            ``TRN``
``zero``        toward zero                ``Zero`` (``Fix``)   ``TRN_ZERO``
``nearest``     nearest, ties toward +inf  ``Nearest``          ``RND``
``round``       nearest, ties away from 0  ``Round``            ``RND_INF``
``convergent``  nearest, ties to even      ``Convergent``       ``RND_CONV``
``saturate``    clamp to [min, max]        ``Saturate``         ``SAT``
``wrap``        modulo 2**word_bits        ``Wrap``             ``WRAP``
==============  =========================  ===================  =============

Aliases accepted by :func:`as_rounding` / :func:`as_overflow`: the MATLAB and
apytypes names above (case-insensitive), ``"fix"``, ``"trn"``, ``"ties_up"``,
``"ties_away"``, ``"ties_even"``, ``"sat"``.  Note apytypes counts the sign bit
in ``int_bits`` (q15 is ``int_bits=1, frac_bits=15``), which equals
:attr:`QFormat.int_bits` here; MATLAB's "Nearest" (the ``fi`` default) is ties
toward +inf, *not* ties away from zero.
"""
from __future__ import annotations

import enum
import re
from dataclasses import dataclass

__all__ = ["QFormat", "Rounding", "Overflow", "as_rounding", "as_overflow",
           "INT64_MIN", "INT64_MAX"]

INT64_MIN = -(1 << 63)
INT64_MAX = (1 << 63) - 1

# Frac lengths beyond this are not useful for firmware and keep float scaling exact.
_MAX_ABS_FRAC = 512


class Rounding(str, enum.Enum):
    """Rounding modes (see the module table for MATLAB/apytypes names)."""

    FLOOR = "floor"
    ZERO = "zero"
    NEAREST = "nearest"
    ROUND = "round"
    CONVERGENT = "convergent"


class Overflow(str, enum.Enum):
    """Overflow actions: clamp to the format range, or wrap modulo 2**word."""

    SATURATE = "saturate"
    WRAP = "wrap"


_ROUNDING_ALIASES = {
    "floor": Rounding.FLOOR, "trn": Rounding.FLOOR,
    "zero": Rounding.ZERO, "fix": Rounding.ZERO, "trn_zero": Rounding.ZERO,
    "nearest": Rounding.NEAREST, "rnd": Rounding.NEAREST, "ties_up": Rounding.NEAREST,
    "round": Rounding.ROUND, "rnd_inf": Rounding.ROUND, "ties_away": Rounding.ROUND,
    "convergent": Rounding.CONVERGENT, "rnd_conv": Rounding.CONVERGENT,
    "ties_even": Rounding.CONVERGENT,
}
_OVERFLOW_ALIASES = {
    "saturate": Overflow.SATURATE, "sat": Overflow.SATURATE,
    "wrap": Overflow.WRAP,
}


def _as_mode(mode, cls, aliases: dict, hint: str):
    """``mode`` itself when already a ``cls``, else its alias (case-insensitive) or ValueError."""
    if isinstance(mode, cls):
        return mode
    try:
        return aliases[str(mode).lower()]
    except KeyError:
        raise ValueError(f"unknown {cls.__name__.lower()} mode {mode!r}; {hint}") from None


def as_rounding(mode: "Rounding | str") -> Rounding:
    """Return the :class:`Rounding` for a mode or alias name.

    Parameters
    ----------
    mode : Rounding or str
        Mode or alias (case-insensitive), e.g. ``"nearest"``, ``"Convergent"``, ``"RND_INF"``.

    Returns
    -------
    Rounding
        The canonical mode. Raises ``ValueError`` for unknown names.
    """
    return _as_mode(mode, Rounding, _ROUNDING_ALIASES,
                    f"use one of {sorted(r.value for r in Rounding)}")


def as_overflow(mode: "Overflow | str") -> Overflow:
    """Return the :class:`Overflow` for a mode or alias name.

    Parameters
    ----------
    mode : Overflow or str
        ``"saturate"`` / ``"sat"`` or ``"wrap"`` (case-insensitive).

    Returns
    -------
    Overflow
        The canonical mode. Raises ``ValueError`` for unknown names.
    """
    return _as_mode(mode, Overflow, _OVERFLOW_ALIASES, "use 'saturate' or 'wrap'")


_PARSE_S = re.compile(r"^\s*([su])(\d+)\.(-?\d+)\s*$", re.IGNORECASE)
_PARSE_Q = re.compile(r"^\s*(u?)q(-?\d+)\.(-?\d+)\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class QFormat:
    """A binary fixed-point format: value = raw * 2**-frac_bits.

    Parameters
    ----------
    signed : bool
        Two's complement if True, else unsigned.
    word_bits : int
        Word length, 8..64 (unsigned at most 63, since raw values are int64).
    frac_bits : int
        Fraction length; may be negative or exceed ``word_bits`` (|frac_bits| <= 512).

    Notes
    -----
    ``str()`` gives ``"s16.12"``; :attr:`q_notation` gives ``"Q3.12"``. Raw range is
    [-2**(w-1), 2**(w-1)-1] signed, [0, 2**w-1] unsigned. Nothing rounds or
    saturates here; this only describes the format.
    """

    signed: bool
    word_bits: int
    frac_bits: int

    def __post_init__(self):
        if not isinstance(self.word_bits, int) or not isinstance(self.frac_bits, int):
            raise TypeError("word_bits and frac_bits must be int")
        if not 8 <= self.word_bits <= 64:
            raise ValueError(f"word_bits must be in 8..64, got {self.word_bits}")
        if not self.signed and self.word_bits > 63:
            raise ValueError("unsigned formats are limited to 63 bits (raw values are int64)")
        if abs(self.frac_bits) > _MAX_ABS_FRAC:
            raise ValueError(f"|frac_bits| must be <= {_MAX_ABS_FRAC}, got {self.frac_bits}")
        object.__setattr__(self, "signed", bool(self.signed))

    # ---- derived integers -------------------------------------------------------------
    @property
    def int_bits(self) -> int:
        """Integer bits including the sign bit (apytypes ``int_bits``): word - frac."""
        return self.word_bits - self.frac_bits

    @property
    def min_raw(self) -> int:
        """Smallest raw integer: -2**(w-1) signed, 0 unsigned."""
        return -(1 << (self.word_bits - 1)) if self.signed else 0

    @property
    def max_raw(self) -> int:
        """Largest raw integer: 2**(w-1)-1 signed, 2**w-1 unsigned."""
        return (1 << (self.word_bits - (1 if self.signed else 0))) - 1

    @property
    def lsb(self) -> float:
        """Value of one raw step, 2**-frac_bits (exact float)."""
        return 2.0 ** (-self.frac_bits)

    @property
    def min_value(self) -> float:
        """Smallest representable value (exact as float)."""
        return float(self.min_raw) * self.lsb

    @property
    def max_value(self) -> float:
        """Largest representable value (nearest float for words > 53 bits)."""
        return float(self.max_raw) * self.lsb

    @property
    def q_notation(self) -> str:
        """ARM/TI notation: ``"Q3.12"`` for s16.12, ``"UQ4.12"`` for u16.12."""
        if self.signed:
            return f"Q{self.word_bits - self.frac_bits - 1}.{self.frac_bits}"
        return f"UQ{self.word_bits - self.frac_bits}.{self.frac_bits}"

    def __str__(self) -> str:
        return f"{'s' if self.signed else 'u'}{self.word_bits}.{self.frac_bits}"

    # ---- (de)serialization ------------------------------------------------------------
    @classmethod
    def parse(cls, text: str) -> "QFormat":
        """Parse ``"s16.12"``, ``"u8.8"``, ``"Q3.12"`` or ``"UQ4.12"``.

        Parameters
        ----------
        text : str
            Format string.

        Returns
        -------
        QFormat
            The parsed format; raises ``ValueError`` when the text does not match.
        """
        m = _PARSE_S.match(text)
        if m:
            return cls(m.group(1).lower() == "s", int(m.group(2)), int(m.group(3)))
        m = _PARSE_Q.match(text)
        if m:
            unsigned = bool(m.group(1))
            ib, fb = int(m.group(2)), int(m.group(3))
            return cls(not unsigned, ib + fb + (0 if unsigned else 1), fb)
        raise ValueError(f"cannot parse Q format {text!r} (use e.g. 's16.12' or 'Q3.12')")

    def to_dict(self) -> dict:
        """JSON-ready dict ``{"signed", "word_bits", "frac_bits", "name"}``.

        Returns
        -------
        dict
            Plain types only; :meth:`from_dict` reverses it.
        """
        return {"signed": self.signed, "word_bits": self.word_bits,
                "frac_bits": self.frac_bits, "name": str(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "QFormat":
        """Build a format from :meth:`to_dict` output (``name`` is ignored).

        Parameters
        ----------
        d : dict
            Mapping with ``signed``, ``word_bits``, ``frac_bits``.

        Returns
        -------
        QFormat
            The format.
        """
        return cls(bool(d["signed"]), int(d["word_bits"]), int(d["frac_bits"]))

    def with_word(self, word_bits: int, frac_bits: "int | None" = None) -> "QFormat":
        """Same signedness with another word (and optionally fraction) length.

        Parameters
        ----------
        word_bits : int
            New word length.
        frac_bits : int, optional
            New fraction length; defaults to the current one.

        Returns
        -------
        QFormat
            The new format.
        """
        return QFormat(self.signed, word_bits, self.frac_bits if frac_bits is None else frac_bits)
