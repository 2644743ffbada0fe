"""Counter of failed log writes: a log that cannot be written (disk full, file gone) must not stop control.

One :class:`LogErrors` per log (per-tick CSV, candump, tlog): the count, the first reason, and one warning
line on stderr for the first failure; the node reports :meth:`LogErrors.to_dict` in its result JSON.
"""
from __future__ import annotations

import sys

__all__ = ["LogErrors"]


class LogErrors:
    """Failed writes of one log: ``count``, ``first`` (the first one's reason); one stderr line for the first."""

    def __init__(self, what: str):
        self.what = what
        self.count = 0
        self.first = None

    def add(self, exc) -> None:
        """Count one failed write (``exc`` the error it raised)."""
        self.count += 1
        if self.first is None:
            self.first = f"{type(exc).__name__}: {exc}"
            try:
                sys.stderr.write(f"hopfield-auv: warning: cannot write {self.what}: {self.first} "
                                 f"(counted; the vehicle keeps flying)\n")
                sys.stderr.flush()
            except (OSError, ValueError):
                pass                      # stderr gone too: the count still says it

    def to_dict(self) -> dict:
        return {"count": self.count, "first": self.first}
