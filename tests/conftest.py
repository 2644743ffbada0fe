"""Shared pytest setup."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MAVLINK20", "1")
