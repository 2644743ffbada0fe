# Overflow counters shared by all fixed-point plans.
# hopfield-auv, fixedpoint package.
"""Overflow counters.

Every plan (:class:`~fixedpoint.Quantizer`, the :mod:`fixedpoint.kernels`) takes a
``counter``: an ``int64`` numpy array whose element 0 the plan increments by the
number of elements that saturated or wrapped (NaN inputs to a Quantizer count too);
a Quantizer also accepts ``None`` (no counting).  :class:`OverflowCounters` holds
one such slot per named signal in a single preallocated array, which is what the
firmware targets keep in their state; :meth:`OverflowCounters.slot` returns the
1-element view to pass to a plan.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

__all__ = ["OverflowCounters", "new_counter"]


def new_counter() -> np.ndarray:
    """Return a fresh single counter, ``np.zeros(1, np.int64)``.

    Returns
    -------
    numpy.ndarray
        Shape (1,), int64; pass it as ``counter`` to any plan.
    """
    return np.zeros(1, dtype=np.int64)


class OverflowCounters:
    """Per-signal overflow counts in one preallocated int64 array.

    Parameters
    ----------
    names : iterable of str
        Signal names, unique; the order fixes the index in :attr:`counts`.

    Notes
    -----
    ``slot(name)`` is a view ``counts[i:i+1]``: ops do ``slot[0] += n`` in place, so
    no allocation happens per call. Nothing saturates here; counts are int64.
    """

    def __init__(self, names: Iterable[str]):
        self.names = tuple(names)
        if len(set(self.names)) != len(self.names):
            raise ValueError("signal names must be unique")
        self.counts = np.zeros(len(self.names), dtype=np.int64)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._slots = {n: self.counts[i:i + 1] for n, i in self._index.items()}

    def slot(self, name: str) -> np.ndarray:
        """Return the 1-element counter view of one signal.

        Parameters
        ----------
        name : str
            Signal name given at construction.

        Returns
        -------
        numpy.ndarray
            View into :attr:`counts`, to pass as ``counter=``.
        """
        return self._slots[name]

    def __getitem__(self, name: str) -> int:
        return int(self.counts[self._index[name]])

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return len(self.names)

    def total(self) -> int:
        """Sum over all signals.

        Returns
        -------
        int
            Total number of overflowed elements counted so far.
        """
        return int(self.counts.sum())

    def reset(self) -> None:
        """Zero every count in place (views stay valid)."""
        self.counts[...] = 0

    def as_dict(self) -> dict:
        """Return ``{name: count}`` with Python ints (JSON-ready).

        Returns
        -------
        dict
            One entry per signal.
        """
        return {n: int(self.counts[i]) for n, i in self._index.items()}
