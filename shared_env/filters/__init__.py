"""Safety filters behind one interface (:class:`SafetyFilter`), selectable by name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from shared_env.config import EnvConfig
from shared_env.filters.base import FilterStep, RobotState, SafetyFilter
from shared_env.filters.cbf import CBFFilter
from shared_env.filters.compiled import CompiledFilter
from shared_env.filters.harmonic import HarmonicFilter
from shared_env.filters.none import NoFilter

#: Built-in filters by name; each factory takes the env configuration.
#:
#: * ``harmonic``: the paper's shared controller (Eq. 2, 12-16, Sec. 3.4) with the singular-line
#:   offset and the discrete-time step guard (docs/guarantees.md).
#: * ``harmonic-no-guard``: the same without the step guard (the continuous-time design).
#: The ablations below run without the step guard too.
#: * ``harmonic-no-hysteresis``: no hysteresis set (r_h = r_d): the field switches off on leaving
#:   M_d.
#: * ``harmonic-no-robust``: the robust term of Eq. (12) removed (k_a2 = 0).
#: * ``harmonic-fixed-allocation``: k_s = 0.5 wherever the field is on instead of Eq. (13)-(16).
#: * ``harmonic-superposed``: all obstacles' charges in the field at once instead of switching.
#: * ``traded``: switched control: k_s = 1 in M_d and 0 elsewhere, and no robust term, so inside
#:   M_d the rate does not depend on u_h at all (the traded schemes the paper contrasts with).
#: * ``cbf``: the control-barrier-function baseline (:class:`CBFFilter`: look-ahead barrier with
#:   l = 0.2 m, class-K gain kappa = 1/s, margin 0.02 m, |omega| <= 4 rad/s, fallback "nearest").
#: * ``none``: the operator alone (omega = u_h).
FILTERS: dict[str, Callable[[EnvConfig], Any]] = {
    "harmonic": lambda config: HarmonicFilter(config),
    "harmonic-no-guard": lambda config: HarmonicFilter(
        config, step_guard=False, name="harmonic-no-guard"
    ),
    "harmonic-no-hysteresis": lambda config: HarmonicFilter(
        config, hysteresis=False, step_guard=False, name="harmonic-no-hysteresis"
    ),
    "harmonic-no-robust": lambda config: HarmonicFilter(
        config, robust=False, step_guard=False, name="harmonic-no-robust"
    ),
    "harmonic-fixed-allocation": lambda config: HarmonicFilter(
        config,
        allocation="fixed",
        allocation_constant=0.5,
        step_guard=False,
        name="harmonic-fixed-allocation",
    ),
    "harmonic-superposed": lambda config: HarmonicFilter(
        config, superpose=True, step_guard=False, name="harmonic-superposed"
    ),
    "traded": lambda config: HarmonicFilter(
        config, allocation="traded", robust=False, step_guard=False, name="traded"
    ),
    "cbf": lambda config: CBFFilter(config),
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
    "CBFFilter",
    "CompiledFilter",
    "FilterStep",
    "HarmonicFilter",
    "NoFilter",
    "RobotState",
    "SafetyFilter",
    "list_filters",
    "make_filter",
]
