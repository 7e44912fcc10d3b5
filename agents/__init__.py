"""Simulated operators for SharedControl-v0 (they produce joystick actions from observations)."""

from __future__ import annotations

from agents.base import BaseOperator, Operator
from agents.scripted import GoalSeeking, Idle, WorstCaseAdversary

#: Operators by the name the scripts accept; each factory takes keyword arguments.
OPERATORS = {
    "idle": Idle,
    "goal-seeking": GoalSeeking,
    "worst-case": WorstCaseAdversary,
}


def make_operator(name: str, **kwargs) -> Operator:
    """An operator by name (see :data:`OPERATORS`)."""
    if name not in OPERATORS:
        raise ValueError(f"operator={name!r} is invalid: known operators are {sorted(OPERATORS)}")
    return OPERATORS[name](**kwargs)


__all__ = [
    "OPERATORS",
    "BaseOperator",
    "GoalSeeking",
    "Idle",
    "Operator",
    "WorstCaseAdversary",
    "make_operator",
]
