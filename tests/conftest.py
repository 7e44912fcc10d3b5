"""Shared test settings: no display or audio, headless matplotlib, hypothesis profiles."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

# The first call of a compiled function loads it from numba's cache: no per-example deadline.
settings.register_profile("shared_env", deadline=None)
# CI draws the same examples on every run, so that a result is reproducible from its log.
settings.register_profile("ci", deadline=None, derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "shared_env")
