"""Guidance: the 3-D Kanayama path follower (eq. 4-8, 4-9) and the reference-point generators."""
from .path_follower import ERR_PSI, ERR_X, ERR_Y, ERR_Z, commands, error_posture, wrap_pi
from .reference import SEG_COLS, build_segments, reference_at

__all__ = ["error_posture", "commands", "wrap_pi", "ERR_X", "ERR_Y", "ERR_PSI", "ERR_Z", "build_segments",
           "reference_at", "SEG_COLS"]
