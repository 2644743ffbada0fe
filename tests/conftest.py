"""Shared pytest setup."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MAVLINK20", "1")

from hypothesis import settings  # noqa: E402

# CI (CI=true, as .ci/run runs): the examples are derived from each test, so a run is reproducible and a
# red CI is a real regression, not a new random draw; no per-example deadline on a loaded 2-core machine.
# A developer's run keeps drawing new examples (the default profile).
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
