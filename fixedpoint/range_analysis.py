# Range analysis of a float64 reference run -> Q formats and analog scales.
# hopfield-auv, fixedpoint package.
"""Range analysis: pick Q formats (fixed-point targets) and volt scales (analog target).

Input is a mapping ``signal name -> array of values`` logged from a float64
reference run.  For each signal the observed min/max are recorded and a format
proposed so that ``margin * max|x|`` is representable: for a word length ``w``
the integer bits (sign included, apytypes convention) are the fewest that cover
it and the remaining ``w - int_bits`` bits are fraction (negative or beyond the
word when the range is very large or very small).  Non-finite samples are
ignored and counted.  An all-zero (or empty) signal gets ``int_bits = 1`` signed
(q15-like, frac = w - 1) or ``0`` unsigned.

The analog target scales each signal so the same margin-scaled range spans the
op-amp rails: ``volts_per_unit = v_rail / (margin * max|x|)`` (default 10 V);
an all-zero signal gets 1 V per unit.  All results are frozen dataclasses with
``to_dict()`` returning plain JSON types.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping, Union

import numpy as np

from .qformat import _MAX_ABS_FRAC, QFormat

__all__ = ["SignalRange", "AnalogScale", "propose_format", "analyze_ranges", "analog_scales",
           "to_json_dict"]


@dataclass(frozen=True)
class SignalRange:
    """Observed range of one signal and the proposed format.

    Attributes
    ----------
    name : str
        Signal name.
    min, max, abs_max : float
        Observed extremes over finite samples (0.0 when there are none).
    n_samples, n_nonfinite : int
        Sample count and how many were NaN/inf (ignored).
    margin : float
        Headroom factor used.
    fmt : QFormat
        Proposed format: covers ``margin * abs_max``.
    """

    name: str
    min: float
    max: float
    abs_max: float
    n_samples: int
    n_nonfinite: int
    margin: float
    fmt: QFormat

    def to_dict(self) -> dict:
        """Plain-type dict (``fmt`` as :meth:`QFormat.to_dict`).

        Returns
        -------
        dict
            JSON-serializable mapping.
        """
        return {"name": self.name, "min": self.min, "max": self.max, "abs_max": self.abs_max,
                "n_samples": self.n_samples, "n_nonfinite": self.n_nonfinite,
                "margin": self.margin, "format": self.fmt.to_dict()}


@dataclass(frozen=True)
class AnalogScale:
    """Voltage scaling of one signal for the analog target.

    Attributes
    ----------
    name : str
        Signal name.
    volts_per_unit : float
        Circuit voltage per signal unit.
    full_scale : float
        Signal value mapped to ``v_rail`` (``margin * abs_max``, or ``v_rail`` volts
        worth at 1 V/unit for an all-zero signal).
    v_rail : float
        Rail voltage (symmetric, +-v_rail).
    min, max : float
        Observed extremes.
    """

    name: str
    volts_per_unit: float
    full_scale: float
    v_rail: float
    min: float
    max: float

    def to_dict(self) -> dict:
        """Plain-type dict.

        Returns
        -------
        dict
            JSON-serializable mapping.
        """
        return {"name": self.name, "volts_per_unit": self.volts_per_unit,
                "full_scale": self.full_scale, "v_rail": self.v_rail,
                "min": self.min, "max": self.max}


def propose_format(abs_max: float, word_bits: int, margin: float = 2.0,
                   signed: bool = True) -> QFormat:
    """Smallest-integer-bits format of ``word_bits`` covering ``margin * abs_max``.

    Parameters
    ----------
    abs_max : float
        Largest observed magnitude (>= 0, finite).
    word_bits : int
        Word length of the format.
    margin : float
        Headroom factor (>= 1 typical; 2.0 covers twice the observed magnitude).
    signed : bool
        Signed (covers +-margin*abs_max) or unsigned (covers [0, margin*abs_max]).

    Returns
    -------
    QFormat
        ``max_value >= margin * abs_max`` with the most fraction bits possible
        (checked exactly with rationals). abs_max == 0 -> int_bits 1 (signed) / 0.
    """
    if not (math.isfinite(abs_max) and abs_max >= 0):
        raise ValueError(f"abs_max must be finite and >= 0, got {abs_max}")
    if not (math.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be finite and > 0, got {margin}")
    target = Fraction(abs_max) * Fraction(margin)
    if target == 0:
        return QFormat(signed, word_bits, word_bits - (1 if signed else 0))
    max_raw = QFormat(signed, word_bits, 0).max_raw
    e = math.frexp(float(target))[1]          # 2**(e-1) <= target < 2**e (about)
    ib = e - 2
    # max_value = max_raw * 2**(ib - w); grow ib until it covers the target
    while Fraction(max_raw) * Fraction(2) ** (ib - word_bits) < target:
        ib += 1
    frac = word_bits - ib
    if abs(frac) > _MAX_ABS_FRAC:
        raise ValueError(f"range {abs_max} x {margin} needs frac_bits {frac}, beyond +-{_MAX_ABS_FRAC}")
    return QFormat(signed, word_bits, frac)


def _stats(values):
    a = np.asarray(values, dtype=np.float64).ravel()
    fin = np.isfinite(a)
    n_bad = int(a.size - np.count_nonzero(fin))
    a = a[fin]
    if a.size == 0:
        return 0.0, 0.0, 0.0, n_bad, n_bad
    lo, hi = float(a.min()), float(a.max())
    return lo, hi, max(abs(lo), abs(hi)), int(a.size + n_bad), n_bad


def analyze_ranges(signals: Mapping[str, "np.ndarray"], word_bits: "int | Mapping[str, int]" = 16,
                   margin: float = 2.0, signed: "bool | None" = True) -> "dict[str, SignalRange]":
    """Per-signal min/max and proposed QFormat from a float64 reference run.

    Parameters
    ----------
    signals : mapping of str to array_like
        Logged values per signal name (any shape; flattened).
    word_bits : int or mapping of str to int
        Word length for all signals, or per signal name.
    margin : float
        Headroom: the format covers ``margin * max|x|``.
    signed : bool or None
        Format signedness; ``None`` picks unsigned for signals never below zero.

    Returns
    -------
    dict of str to SignalRange
        In the input's order. NaN/inf samples are ignored and counted.
    """
    out = {}
    for name, values in signals.items():
        lo, hi, amax, n, n_bad = _stats(values)
        w = word_bits[name] if isinstance(word_bits, Mapping) else word_bits
        s = (lo < 0) if signed is None else bool(signed)
        out[name] = SignalRange(name, lo, hi, amax, n, n_bad, float(margin),
                                propose_format(amax, int(w), margin, s))
    return out


def analog_scales(signals: "Mapping[str, Union[np.ndarray, SignalRange]]", v_rail: float = 10.0,
                  margin: float = 2.0) -> "dict[str, AnalogScale]":
    """Volts-per-unit scale per signal so ``margin * max|x|`` maps to ``+-v_rail``.

    Parameters
    ----------
    signals : mapping of str to array_like or SignalRange
        Reference-run values per signal, or results of :func:`analyze_ranges`.
    v_rail : float
        Rail voltage of the analog circuit (default 10 V).
    margin : float
        Headroom factor (ignored for SignalRange inputs, which carry their own).

    Returns
    -------
    dict of str to AnalogScale
        ``volts_per_unit = v_rail / (margin * abs_max)``; all-zero signals get 1 V/unit.
    """
    if not (v_rail > 0 and math.isfinite(v_rail)):
        raise ValueError("v_rail must be positive and finite")
    out = {}
    for name, item in signals.items():
        if isinstance(item, SignalRange):
            lo, hi, amax, m = item.min, item.max, item.abs_max, item.margin
        else:
            lo, hi, amax, _, _ = _stats(item)
            m = float(margin)
        full = m * amax
        if full > 0:
            vpu = v_rail / full
        else:
            vpu, full = 1.0, float(v_rail)
        out[name] = AnalogScale(name, float(vpu), float(full), float(v_rail), lo, hi)
    return out


def to_json_dict(results: Mapping[str, "SignalRange | AnalogScale"]) -> dict:
    """Map ``name -> result.to_dict()`` for :func:`analyze_ranges` / :func:`analog_scales` output.

    Parameters
    ----------
    results : mapping of str to SignalRange or AnalogScale
        Analysis results.

    Returns
    -------
    dict
        JSON-serializable.
    """
    return {k: v.to_dict() for k, v in results.items()}
