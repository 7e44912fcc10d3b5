"""Safety filters behind one interface (:class:`SafetyFilter`), selectable by name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from shared_env.config import EnvConfig
from shared_env.filters.base import FilterStep, RobotState, SafetyFilter
from shared_env.filters.compiled import CompiledFilter
from shared_env.filters.harmonic import HarmonicFilter
from shared_env.filters.none import NoFilter

#: Built-in filters by name; each factory takes the env configuration.
FILTERS: dict[str, Callable[[EnvConfig], Any]] = {
    "harmonic": lambda config: HarmonicFilter(config),
    "none": lambda config: NoFilter(config),
}


def list_filters() -> list[str]:
    """Names accepted by ``filter=`` in the environment."""
    return sorted(FILTERS)


def make_filter(spec: str | SafetyFilter, config: EnvConfig | None = None) -> SafetyFilter:
    """A filter from a name of :data:`FILTERS`, or a filter object as is."""
    config = config or EnvConfig()
    if isinstance(spec, str):
        if spec not in FILTERS:
            raise ValueError(f"filter={spec!r} is invalid: known filters are {list_filters()}")
        return FILTERS[spec](config)
    if isinstance(spec, CompiledFilter):
        return spec
    if not isinstance(spec, SafetyFilter):
        raise ValueError(
            f"filter={spec!r} is invalid: give a name from {list_filters()} or an object with "
            "reset(scenario, state, rng) and __call__(state, u_h, dt)"
        )
    return spec


__all__ = [
    "FILTERS",
    "CompiledFilter",
    "FilterStep",
    "HarmonicFilter",
    "NoFilter",
    "RobotState",
    "SafetyFilter",
    "list_filters",
    "make_filter",
]
