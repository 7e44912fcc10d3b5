"""The safety-filter interface every filter speaks (built-in or a user's own).

A filter sees the map, the robot's measured state and the operator's command u_h; it never sees
the operator's target. It returns the rate to apply and a :class:`FilterStep` of diagnostics with
the same keys for every filter, so metrics and plots treat all filters alike.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from shared_env.scenarios import Episode
from shared_env.sim.layout import FILTER_OUTPUTS


@dataclass(frozen=True)
class RobotState:
    """What a filter measures at the start of a control period."""

    x: float
    y: float
    theta: float
    v: float
    omega: float
    t: float


def _filter_step_class() -> type:
    """FilterStep's fields: omega, u_h, the goal point, and the table's filter diagnostics."""
    types = {"float": float, "flag": bool, "zone": str, "index": int}
    defaults = {"zone": "safe", "theta_d": math.nan, "theta_tilde": math.nan}
    fields: list[tuple[str, type, Any]] = [
        ("omega", float, dataclasses.field()),
        ("u_h", float, dataclasses.field()),
    ]
    doc = [
        "Diagnostics of one filter decision (the keys shared by all filters).",
        "",
        "Attributes:",
        "    omega: commanded rate before actuator limits (rad/s).",
        "    u_h: the operator's rate (rad/s).",
    ]
    for output in FILTER_OUTPUTS:
        if not output.step_field:
            continue
        kind = types[output.kind]
        default = defaults.get(output.info, kind(output.default))
        fields.append((output.info, kind, dataclasses.field(default=default)))
        doc.append(f"    {output.info}: {output.doc}.")
    fields.append(("goal_point", tuple, dataclasses.field(default=(math.nan, math.nan))))
    doc.append("    goal_point: (x, y) of the field's sink, NaN when none is set.")
    cls = dataclasses.make_dataclass("FilterStep", fields, frozen=True)
    cls.__module__ = __name__
    cls.__doc__ = "\n".join(doc)
    return cls


#: One filter decision: ``FilterStep(omega, u_h, u_a=..., k_s=..., zone=..., ...)``. Its fields
#: after omega and u_h are the filter diagnostics of :data:`shared_env.sim.layout.OUTPUTS`.
FilterStep = _filter_step_class()

#: FilterStep's field names, in order.
FILTER_STEP_FIELDS = tuple(f.name for f in dataclasses.fields(FilterStep))


def filter_step_of(values: dict[str, Any]) -> FilterStep:
    """``FilterStep(**values)`` for a dict that holds every field (:data:`FILTER_STEP_FIELDS`),
    made without the frozen class's ``__init__``, which sets each field through
    ``object.__setattr__``: 2.3 us here against 0.4 us, in a direct filter call of 8 us. The
    instance is equal to ``FilterStep(**values)``, has the same repr and hash and stays frozen.
    The values are taken as given, in the types of the fields."""
    step = object.__new__(FilterStep)
    step.__dict__.update(values)
    return step


@runtime_checkable
class SafetyFilter(Protocol):
    """A safety filter: ``reset`` once per episode, then one call per control period."""

    def reset(self, scenario: Episode, state: RobotState, rng: np.random.Generator) -> None:
        """Start an episode on the given map from the given state."""

    def __call__(self, state: RobotState, u_h: float, dt: float) -> tuple[float, FilterStep]:
        """Return the rate to apply over the next dt and the diagnostics."""
