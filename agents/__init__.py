"""Simulated operators for SharedControl-v0 (they produce joystick actions from observations).

Every operator acts on one observation (d,) or a batch (N, d) and returns (1,) or (N, 1)
deflections in [-1, 1] (:class:`~agents.base.BaseOperator`). Build one by name with
:func:`make_operator`; the names are the keys of :data:`OPERATORS`. Operators that need U_h or
dt take them as keywords ``u_h_max`` and ``dt`` with the env's defaults (2 rad/s, 0.05 s).
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.adversaries import BangBang, Mirror, PersistentTurn, RandomOperator, TowardObstacle
from agents.base import BaseOperator, Operator, StatefulOperator, Wrapper
from agents.corruptions import (
    Attention,
    Delayed,
    JoystickShaping,
    Laggy,
    Noisy,
    Tremor,
    TremorAliasingWarning,
)
from agents.human import FajenWarren, Waypoints
from agents.keyboard import KeyboardRamp, KeySchedule
from agents.scripted import Crossover, GoalSeeking, Idle, WorstCaseAdversary

#: Folder of the PPO surrogates shipped with the package (``<name>.zip`` + ``<name>.json``).
MODELS_DIR = Path(__file__).resolve().parent / "models"

#: The shipped PPO surrogates: operator name -> model file stem in :data:`MODELS_DIR`.
#: ``ppo-filter-reliant`` is trained like ``ppo-filter-aware`` but with no intervention
#: penalty: the surrogate that learns to lean on the filter.
PPO_MODELS = {
    "ppo-cooperative": "ppo-cooperative",
    "ppo-filter-aware": "ppo-filter-aware",
    "ppo-filter-reliant": "ppo-filter-reliant",
    "ppo-adversary": "ppo-adversary",
    "ppo-adversary-natural": "ppo-adversary-natural",
}


def shipped_model_sha256(stem: str) -> str:
    """The SHA-256 recorded for a shipped model in ``<MODELS_DIR>/<stem>.json``."""
    record_path = MODELS_DIR / f"{stem}.json"
    try:
        digest = json.loads(record_path.read_text()).get("sha256")
    except (OSError, ValueError) as error:
        raise ValueError(f"model record {str(record_path)!r} is unreadable: {error}") from error
    if not isinstance(digest, str):
        raise ValueError(f"model record {str(record_path)!r} is invalid: it records no sha256")
    return digest


def _ppo(stem: str) -> Callable[..., BaseOperator]:
    def factory(path: str | Path | None = None, trust: bool = False, **kwargs: Any) -> BaseOperator:
        from agents.sb3 import PPOOperator

        if path is None:
            return PPOOperator(
                MODELS_DIR / f"{stem}.zip", sha256=shipped_model_sha256(stem), **kwargs
            )
        return PPOOperator(path, trust=trust, **kwargs)

    factory.__doc__ = (
        f"The shipped PPO surrogate {stem!r} (agents/models/{stem}.zip, checked against the "
        "SHA-256 in its record), or the model at ``path``; ``trust=True`` lets a model from "
        "``path`` unpickle entries acting does not need (see agents.sb3.load_sb3_model)."
    )
    return factory


def _wrapping(cls: type[Wrapper]) -> Callable[..., BaseOperator]:
    takes_dt = "dt" in inspect.signature(cls.__init__).parameters

    def factory(
        inner: str | BaseOperator = "goal-seeking",
        inner_kwargs: dict[str, Any] | None = None,
        u_h_max: float | None = None,
        dt: float | None = None,
        **kwargs: Any,
    ) -> BaseOperator:
        if isinstance(inner, str):
            env = {k: v for k, v in (("u_h_max", u_h_max), ("dt", dt)) if v is not None}
            inner = make_operator(inner, **env, **(inner_kwargs or {}))
        if takes_dt and dt is not None:
            kwargs["dt"] = dt
        return cls(inner, **kwargs)

    factory.__doc__ = (
        f"{cls.__name__} around ``inner`` (an operator or a name, default 'goal-seeking'; "
        "``inner_kwargs`` build a named one; ``u_h_max`` and ``dt`` reach both)."
    )
    return factory


#: Operators by the name the scripts accept; each factory takes keyword arguments.
OPERATORS: dict[str, Callable[..., Any]] = {
    # Competent operators
    "idle": Idle,
    "goal-seeking": GoalSeeking,
    "crossover": Crossover,
    "waypoints": Waypoints,
    "fajen-warren": FajenWarren,
    # Input devices
    "joystick": _wrapping(JoystickShaping),
    "keyboard-ramp": KeyboardRamp,
    # Corruptions (wrappers; ``inner`` defaults to goal-seeking)
    "noisy": _wrapping(Noisy),
    "laggy": _wrapping(Laggy),
    "delayed": _wrapping(Delayed),
    "attention": _wrapping(Attention),
    "tremor": _wrapping(Tremor),
    # Adversaries
    "worst-case": WorstCaseAdversary,
    "persistent-turn": PersistentTurn,
    "toward-obstacle": TowardObstacle,
    "bang-bang": BangBang,
    "mirror": _wrapping(Mirror),
    "random": RandomOperator,
    # PPO surrogates (need the ``rl`` extra)
    **{name: _ppo(stem) for name, stem in PPO_MODELS.items()},
}


def make_operator(name: str, **kwargs: Any) -> Operator:
    """An operator by name (see :data:`OPERATORS`); keyword arguments go to its factory.

    The env's ``u_h_max`` and ``dt`` may be passed to any operator: they are dropped for those
    that do not take them.
    """
    if name not in OPERATORS:
        raise ValueError(f"operator={name!r} is invalid: known operators are {sorted(OPERATORS)}")
    factory = OPERATORS[name]
    target = factory.__init__ if inspect.isclass(factory) else factory
    accepted = inspect.signature(target).parameters
    for key in ("u_h_max", "dt"):
        if key in kwargs and key not in accepted:
            kwargs.pop(key)
    return factory(**kwargs)


__all__ = [
    "KeySchedule",
    "KeyboardRamp",
    "MODELS_DIR",
    "OPERATORS",
    "PPO_MODELS",
    "Attention",
    "BangBang",
    "BaseOperator",
    "Crossover",
    "Delayed",
    "FajenWarren",
    "GoalSeeking",
    "Idle",
    "JoystickShaping",
    "Laggy",
    "Mirror",
    "Noisy",
    "Operator",
    "PersistentTurn",
    "RandomOperator",
    "StatefulOperator",
    "TowardObstacle",
    "Tremor",
    "TremorAliasingWarning",
    "Waypoints",
    "WorstCaseAdversary",
    "Wrapper",
    "make_operator",
]
