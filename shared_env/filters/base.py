"""The safety-filter interface every filter speaks (built-in or a user's own).

A filter sees the map, the robot's measured state and the operator's command u_h; it never sees
the operator's target. It returns the rate to apply and a :class:`FilterStep` of diagnostics with
the same keys for every filter, so metrics and plots treat all filters alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from shared_env.scenarios import Episode


@dataclass(frozen=True)
class RobotState:
    """What a filter measures at the start of a control period."""

    x: float
    y: float
    theta: float
    v: float
    omega: float
    t: float


@dataclass(frozen=True)
class FilterStep:
    """Diagnostics of one filter decision (the keys shared by all filters).

    Attributes:
        omega: commanded rate before actuator limits (rad/s).
        u_h: the operator's rate (rad/s).
        u_a: the autonomy's rate (rad/s), 0 where it has no authority.
        k_s: the autonomy's share of authority in [0, 1] (Eq. 2).
        zone: "safe", "hysteresis" or "danger".
        active_obstacle: index of the obstacle the filter acts on, -1 if none.
        goal_point: (x, y) of the field's sink, NaN when none is set.
        theta_d: desired heading (rad); reported as 0 when no field is active.
        theta_tilde: heading error theta - theta_d (rad); reported as 0 when no field is active.
        adversarial: sgn(u_h) == sgn(theta_tilde) != 0.
        feasible: the filter found a command meeting its own constraints.
        fallback: the command came from the filter's fallback rule.
    """

    omega: float
    u_h: float
    u_a: float = 0.0
    k_s: float = 0.0
    zone: str = "safe"
    active_obstacle: int = -1
    goal_point: tuple[float, float] = (math.nan, math.nan)
    theta_d: float = math.nan
    theta_tilde: float = math.nan
    adversarial: bool = False
    feasible: bool = True
    fallback: bool = False


@runtime_checkable
class SafetyFilter(Protocol):
    """A safety filter: ``reset`` once per episode, then one call per control period."""

    def reset(self, scenario: Episode, state: RobotState, rng: np.random.Generator) -> None:
        """Start an episode on the given map from the given state."""

    def __call__(self, state: RobotState, u_h: float, dt: float) -> tuple[float, FilterStep]:
        """Return the rate to apply over the next dt and the diagnostics."""
