"""Shared test settings: no display, no audio, quiet guarantee warnings."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

# The first call of a compiled function loads it from numba's cache: no per-example deadline.
settings.register_profile("shared_env", deadline=None)
settings.load_profile("shared_env")
