"""Simulated operators for SharedControl-v1 (they produce joystick actions from observations).

Every operator acts on one observation (d,) or a batch (N, d) and returns (1,) or (N, 1)
deflections in [-1, 1] (:class:`~agents.base.BaseOperator`). Build one by name with
:func:`make_operator`; the names are the keys of :data:`OPERATORS`. An operator is built for the
env it will run in: ``make_operator(name, config=env.config)`` gives it the env's control period
dt and U_h (:data:`ENV_SETTINGS`), and every script and the benchmark build operators this way.
"""

from __future__ import annotations

import inspect
import json
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from agents.adversaries import BangBang, Mirror, PersistentTurn, RandomOperator, TowardObstacle
from agents.base import BaseOperator, Operator, StatefulOperator, Wrapper
from agents.cloning import KeyedOperator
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
from shared_env.assembly import resolve_config
from shared_env.config import EnvConfig

#: Folder of the PPO surrogates shipped with the package (``<name>.zip`` + ``<name>.json``).
MODELS_DIR = Path(__file__).resolve().parent / "models"

#: The shipped PPO surrogates: operator name -> model file stem in :data:`MODELS_DIR`.
#: ``ppo-intervention-penalty`` is trained behind the harmonic filter with the intervention
#: penalty, ``ppo-no-intervention-penalty`` the same without it; on held-out seeds both lean on
#: the filter alike (gap 0.27 vs 0.24, overlapping 95% intervals), so they are named by how they
#: were trained (their former names, see :data:`DEPRECATED_NAMES`, claimed a difference).
#: ``bc-scripted`` is cloned (agents/cloning.py) from the scripted keyboard demonstrations
#: in models/demonstrations/.
PPO_MODELS = {
    "ppo-cooperative": "ppo-cooperative",
    "ppo-intervention-penalty": "ppo-intervention-penalty",
    "ppo-no-intervention-penalty": "ppo-no-intervention-penalty",
    "ppo-adversary": "ppo-adversary",
    "ppo-adversary-natural": "ppo-adversary-natural",
    "bc-scripted": "bc-scripted",
}


#: Former operator names -> the name that replaces them (building one warns).
DEPRECATED_NAMES = {
    "ppo-filter-aware": "ppo-intervention-penalty",
    "ppo-filter-reliant": "ppo-no-intervention-penalty",
}


def _deprecated(old: str, new: str) -> Callable[..., BaseOperator]:
    def factory(**kwargs: Any) -> BaseOperator:
        warnings.warn(
            f"operator {old!r} is deprecated: it is {new!r} (the measured lean-on-the-filter "
            "gaps did not support the old name)",
            FutureWarning,
            stacklevel=3,
        )
        return _ppo(PPO_MODELS[new])(**kwargs)

    factory.wraps = _ppo(PPO_MODELS[new])  # type: ignore[attr-defined]  # its keywords
    factory.__doc__ = f"Deprecated name of {new!r} (warns)."
    return factory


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
    # The keywords are written out (not ``**kwargs``) so that check_operator_spec can refuse an
    # unknown one without importing stable-baselines3; tests/test_operators_batch.py checks that
    # they are PPOOperator's own.
    def factory(
        path: str | Path | None = None,
        trust: bool = False,
        deterministic: bool = True,
        seed: int | None = None,
        algorithm: str = "PPO",
        sha256: str | None = None,
    ) -> BaseOperator:
        from agents.sb3 import PPOOperator

        kwargs = {"deterministic": deterministic, "seed": seed, "algorithm": algorithm}
        if path is None:
            digest = shipped_model_sha256(stem) if sha256 is None else sha256
            return PPOOperator(MODELS_DIR / f"{stem}.zip", sha256=digest, **kwargs)
        return PPOOperator(path, trust=trust, sha256=sha256, **kwargs)

    factory.__doc__ = (
        f"The shipped PPO surrogate {stem!r} (agents/models/{stem}.zip, checked against the "
        "SHA-256 in its record), or the model at ``path``; ``trust=True`` lets a model from "
        "``path`` unpickle entries acting does not need (see agents.sb3.load_sb3_model)."
    )
    return factory


def _wrapping(cls: type[Wrapper]) -> Callable[..., BaseOperator]:
    def factory(
        inner: str | BaseOperator = "goal-seeking",
        inner_kwargs: dict[str, Any] | None = None,
        config: EnvConfig | None = None,
        **kwargs: Any,
    ) -> BaseOperator:
        if isinstance(inner, str):
            inner = make_operator(inner, config=config, **(inner_kwargs or {}))
        elif inner_kwargs:
            raise ValueError(f"inner_kwargs={inner_kwargs!r} is invalid: inner is not a name")
        return _call(cls, config, inner, **kwargs)

    factory.wraps = cls  # type: ignore[attr-defined]  # its keywords, for check_operator_spec
    factory.__doc__ = (
        f"{cls.__name__} around ``inner`` (an operator or a name, default 'goal-seeking'; "
        "``inner_kwargs`` build a named one; the env's configuration reaches both)."
    )
    return factory


def _persistent_turn(
    approach: str | BaseOperator = "goal-seeking",
    approach_kwargs: dict[str, Any] | None = None,
    config: EnvConfig | None = None,
    **kwargs: Any,
) -> BaseOperator:
    """PersistentTurn whose ``approach`` (an operator or a name, default 'goal-seeking') is
    built with the env's configuration."""
    if isinstance(approach, str):
        approach = make_operator(approach, config=config, **(approach_kwargs or {}))
    elif approach_kwargs:
        raise ValueError(f"approach_kwargs={approach_kwargs!r} is invalid: approach is not a name")
    return _call(PersistentTurn, config, approach=approach, **kwargs)


_persistent_turn.wraps = PersistentTurn  # type: ignore[attr-defined]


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
    "keyed": _wrapping(KeyedOperator),
    # Corruptions (wrappers; ``inner`` defaults to goal-seeking)
    "noisy": _wrapping(Noisy),
    "laggy": _wrapping(Laggy),
    "delayed": _wrapping(Delayed),
    "attention": _wrapping(Attention),
    "tremor": _wrapping(Tremor),
    # Adversaries
    "worst-case": WorstCaseAdversary,
    "persistent-turn": _persistent_turn,
    "toward-obstacle": TowardObstacle,
    "bang-bang": BangBang,
    "mirror": _wrapping(Mirror),
    "random": RandomOperator,
    # PPO surrogates (need the ``rl`` extra)
    **{name: _ppo(stem) for name, stem in PPO_MODELS.items()},
    **{old: _deprecated(old, new) for old, new in DEPRECATED_NAMES.items()},
}

#: What an operator may take from the env's configuration: keyword -> how it is read. A factory
#: or class that names one of these keywords gets the value of the env it will run in; one that
#: names ``config`` gets the whole :class:`~shared_env.config.EnvConfig`.
ENV_SETTINGS: dict[str, Callable[[EnvConfig], Any]] = {
    "u_h_max": lambda config: config.U_h,
    "dt": lambda config: config.dt,
}
#: The configuration keys behind :data:`ENV_SETTINGS` (for messages and overrides).
ENV_SETTING_KEYS = {"u_h_max": "U_h", "dt": "dt"}


def _parameters(factory: Callable[..., Any]) -> Mapping[str, inspect.Parameter]:
    target = factory.__init__ if inspect.isclass(factory) else factory
    return inspect.signature(target).parameters


def _keywords(factory: Callable[..., Any]) -> set[str] | None:
    """The keyword arguments ``factory`` takes (a wrapper's and its wrapped class's), or None
    when it takes any."""
    params = _parameters(factory)
    named = {n for n, p in params.items() if p.kind is not p.VAR_KEYWORD and n != "self"}
    if len(named) == len(params) - ("self" in params):
        return named
    wrapped = getattr(factory, "wraps", None)
    if wrapped is None:
        return None
    inner = _keywords(wrapped)
    return None if inner is None else named | inner


def check_operator_spec(spec: str, given: Mapping[str, Any] | None = None) -> None:
    """ValueError unless ``spec`` names a known operator with keyword arguments its factory
    takes and every argument it needs (an inner operator's spec, ``inner=`` or ``approach=``,
    checked the same way, with ``inner_kwargs`` or ``approach_kwargs``); ``given``: the
    keyword arguments passed beside the spec (:func:`make_operator`). No operator is built, so
    this is what a command line checks its ``--operator`` with."""
    given = {} if given is None else given
    base, kwargs = parse_operator_spec(spec)
    if base not in OPERATORS:
        raise ValueError(f"operator={base!r} is invalid: known operators are {sorted(OPERATORS)}")
    accepted = _keywords(OPERATORS[base])
    if accepted is not None:
        accepted |= set(ENV_SETTINGS)
        for key in [*kwargs, *given]:
            if key not in accepted:
                shown = sorted(accepted - {"config", "inner_kwargs", "approach_kwargs"})
                raise ValueError(
                    f"operator {spec!r} is invalid: {base} takes no argument {key!r} "
                    f"(it takes {shown})"
                )
    params = _parameters(OPERATORS[base])
    for name, param in params.items():
        needed = param.default is param.empty and param.kind in (
            param.POSITIONAL_OR_KEYWORD,
            param.KEYWORD_ONLY,
        )
        from_env = name in ("self", "config") or name in ENV_SETTINGS
        if needed and not from_env and name not in kwargs and name not in given:
            raise ValueError(
                f"operator {spec!r} is invalid: {base} needs {name}= "
                f"(for example {base}({name}=...))"
            )
    for key in ("inner", "approach"):
        inner = kwargs.get(key, given.get(key))
        if isinstance(inner, str):
            inner_given = given.get(f"{key}_kwargs")
            try:
                check_operator_spec(
                    inner, inner_given if isinstance(inner_given, Mapping) else None
                )
            except ValueError as error:
                if isinstance(kwargs.get(key), str):
                    raise ValueError(
                        f"operator {spec!r} is invalid: {key}={inner}: {error}"
                    ) from None
                raise


def _call(factory: Callable[..., Any], config: EnvConfig | None, *args: Any, **kwargs: Any) -> Any:
    """``factory(*args, **kwargs)`` with the env settings it names taken from ``config``."""
    config = EnvConfig() if config is None else config
    accepted = _parameters(factory)
    if "config" in accepted:
        kwargs["config"] = config
    for key, read in ENV_SETTINGS.items():
        if key in accepted:
            kwargs[key] = read(config)
    return factory(*args, **kwargs)


def _split_top_level(text: str, spec: str) -> list[str]:
    """``text`` (the argument list of ``spec``) split at the commas outside parentheses and
    brackets, which must pair up (``[(])`` does not)."""
    opening_of = {")": "(", "]": "["}
    parts, open_brackets, current = [], [], []
    for char in text:
        if char in "([":
            open_brackets.append(char)
        elif char in opening_of:
            if not open_brackets or open_brackets[-1] != opening_of[char]:
                raise ValueError(f"operator spec {spec!r} is invalid: unbalanced {char!r}")
            open_brackets.pop()
        if char == "," and not open_brackets:
            parts.append("".join(current))
            current = []
        else:
            current.append(char)
    if open_brackets:
        raise ValueError(f"operator spec {spec!r} is invalid: unbalanced {open_brackets[-1]!r}")
    parts.append("".join(current))
    return [p.strip() for p in parts]


def _spec_value(text: str) -> Any:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered in ("inf", "+inf", "-inf"):
        return float(lowered)
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        if text.startswith("["):
            raise ValueError(f"{text!r} is not a list of numbers") from None
        return text
    if isinstance(value, list):
        if not _numbers_only(value):
            raise ValueError(f"{text!r} is not a list of numbers")
        return value
    return value if isinstance(value, (int, float)) else text


def _numbers_only(value: Any) -> bool:
    """Whether ``value`` is a number, or a (nested) list of numbers (walked without recursion,
    so that any depth json.loads returns is answered)."""
    pending = [value]
    while pending:
        item = pending.pop()
        if isinstance(item, list):
            pending.extend(item)
        elif not isinstance(item, (int, float)) or isinstance(item, bool):
            return False
    return True


def parse_operator_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"name"`` or ``"name(key=value, ...)"`` as (name, keyword arguments).

    Values are numbers, true/false, inf, JSON lists of numbers (``"waypoints(points=[[1, 0.5],
    [2, 1.5]])"``) or text; a value may itself be a spec (an inner operator:
    ``"delayed(inner=worst-case, tau=0.3)"``, ``"noisy(inner=delayed(tau=0.2), eps=0.5)"``).
    """
    text = spec.strip()
    if "(" not in text:
        if ")" in text or "=" in text or "," in text:
            raise ValueError(f"operator spec {spec!r} is invalid: expected name(key=value, ...)")
        return text, {}
    name, _, rest = text.partition("(")
    if not rest.endswith(")"):
        raise ValueError(f"operator spec {spec!r} is invalid: it must end with ')'")
    kwargs: dict[str, Any] = {}
    body = rest[:-1].strip()
    for part in _split_top_level(body, spec) if body else []:
        key, sep, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key.isidentifier() or not value:
            raise ValueError(f"operator spec {spec!r} is invalid: {part!r} is not key=value")
        if key in kwargs:
            raise ValueError(f"operator spec {spec!r} is invalid: {key!r} is given twice")
        try:
            kwargs[key] = _spec_value(value)
        except ValueError as error:
            raise ValueError(f"operator spec {spec!r} is invalid: {key}={error}") from None
    return name.strip(), kwargs


def make_operator(
    name: str, config: EnvConfig | Mapping[str, Any] | None = None, **kwargs: Any
) -> Operator:
    """An operator by name (see :data:`OPERATORS`) for an env with configuration ``config``.

    ``config`` is the env's :class:`~shared_env.config.EnvConfig` (or a mapping of overrides, or
    None for the defaults); every operator takes what it needs from it (:data:`ENV_SETTINGS`: the
    control period dt and U_h), and so do the operators that a wrapper builds by name. ``name``
    may carry keyword arguments, ``"delayed(inner=worst-case, tau=0.3)"`` (see
    :func:`parse_operator_spec`); the other keyword arguments go to the operator's factory.

    ``u_h_max=`` and ``dt=`` are accepted as a shorthand for ``config={"U_h": ..., "dt": ...}``
    when no config is given; given with a config they must agree with it (ValueError otherwise).
    """
    if not isinstance(name, str):
        raise ValueError(f"operator={name!r} is invalid: give an operator name")
    base, spec_kwargs = parse_operator_spec(name)
    check_operator_spec(name, given=kwargs)
    for key in spec_kwargs.keys() & kwargs.keys():
        raise ValueError(f"operator {name!r}: {key!r} is given in the spec and as a keyword")
    kwargs = {**spec_kwargs, **kwargs}
    explicit = {key: kwargs.pop(key) for key in ENV_SETTINGS if key in kwargs}
    resolved = resolve_config(config)
    if explicit and config is None:
        resolved = resolved.replace({ENV_SETTING_KEYS[k]: v for k, v in explicit.items()})
    for key, value in explicit.items():
        if ENV_SETTINGS[key](resolved) != value:
            setting = ENV_SETTING_KEYS[key]
            raise ValueError(
                f"{key}={value!r} is invalid: the env's configuration has "
                f"{setting}={ENV_SETTINGS[key](resolved)!r} (give one of the two)"
            )
    if "config" in kwargs:
        raise ValueError("config is given twice: as the argument and among the keywords")
    return _call(OPERATORS[base], resolved, **kwargs)


__all__ = [
    "KeySchedule",
    "KeyboardRamp",
    "KeyedOperator",
    "ENV_SETTINGS",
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
    "check_operator_spec",
    "make_operator",
    "parse_operator_spec",
]
