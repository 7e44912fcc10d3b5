"""What the single env and the vector env are built from, assembled in one place.

:func:`assemble` turns the constructor's keywords (scenario, filter, config, reward) into an
:class:`Assembly`: the resolved configuration, the scenario, a private copy of the filter
configured for this env, the observation spec and the spaces, after checking the paper's
guarantees. :class:`~shared_env.env.SharedControlEnv` and
:class:`~shared_env.vector.SharedControlVectorEnv` both call it, so they cannot differ in how
they read their arguments.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from shared_env.config import ConfigError, EnvConfig
from shared_env.filters import SafetyFilter, make_filter
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.theory import check_guarantees, enforce_guarantees
from shared_env.scenarios import Scenario, make_scenario
from shared_env.sim.layout import ObservationSpec

RewardFn = Callable[[dict[str, Any]], float]


def resolve_config(config: EnvConfig | Mapping[str, Any] | None) -> EnvConfig:
    """An EnvConfig from None (defaults), a mapping of overrides, or an EnvConfig."""
    if config is None:
        return EnvConfig()
    if isinstance(config, EnvConfig):
        return config
    if isinstance(config, Mapping):
        return EnvConfig.from_mapping(config)
    raise ValueError(f"config={config!r} is invalid: give a mapping of overrides or an EnvConfig")


def _explicit_max_steps(config: EnvConfig | Mapping[str, Any] | None) -> int | None:
    """The max_steps a caller gave (in an EnvConfig or a mapping of overrides), else None."""
    if isinstance(config, EnvConfig):
        return config.max_steps if config.max_steps != EnvConfig().max_steps else None
    if isinstance(config, Mapping) and "max_steps" in config:
        return config["max_steps"]
    return None


def resolve_episode_length(
    resolved: EnvConfig,
    config: EnvConfig | Mapping[str, Any] | None,
    max_episode_steps: int | None,
) -> EnvConfig:
    """One episode length: ``config.max_steps``, which ``max_episode_steps`` may set.

    The kernel truncates episodes after ``config.max_steps`` steps (``truncated=True``), and
    the env is registered without a TimeLimit, so this is the only limit. ``max_episode_steps``
    (the keyword gymnasium's ``make_vec`` and ``make`` users know) sets it; given together with
    a different ``max_steps`` in ``config`` it raises ConfigError instead of picking one.
    """
    if max_episode_steps is None:
        return resolved
    if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)):
        raise ConfigError(f"max_episode_steps={max_episode_steps!r} is invalid: must be an integer")
    explicit = _explicit_max_steps(config)
    if explicit is not None and explicit != max_episode_steps:
        raise ConfigError(
            f"max_episode_steps={max_episode_steps!r} is invalid: config max_steps={explicit!r} "
            "says otherwise (give one of the two)"
        )
    return resolved.replace({"max_steps": int(max_episode_steps)})


def resolve_reward(
    config: EnvConfig, reward: str | RewardFn | None
) -> tuple[EnvConfig, RewardFn | None]:
    """Apply ``reward=`` ("operator", "adversary", a callable, or None for the config's kind)."""
    if reward is None:
        return config, None
    if isinstance(reward, str):
        return config.replace({"reward.kind": reward}), None
    if callable(reward):
        return config, reward
    raise ValueError(f"reward={reward!r} is invalid: 'operator', 'adversary' or a callable")


def check_filter_guarantees(
    config: EnvConfig, safety_filter: SafetyFilter, scenario: Scenario, context: str
) -> None:
    """Warn or raise (``config.guarantees``) when the paper's guarantees do not hold."""
    if not getattr(safety_filter, "paper_guarantees", False):
        return
    inflate = config.robot.radius
    radii = [(ob.r_o + inflate, ob.r_d + inflate) for ob in scenario.obstacles]
    margins = [ob.r_h - ob.r_o for ob in scenario.obstacles]
    if scenario.random_obstacles:
        low, _ = scenario.radius_range
        radii.append((low + inflate, low + scenario.danger_margin + inflate))
        margins.append(scenario.danger_margin + scenario.hysteresis_margin)
    if not getattr(safety_filter, "step_guard", True):
        config = config.replace({"controller.step_guard": False})
    report = check_guarantees(config, radii, margins)
    enforce_guarantees(report, config.guarantees, context)


@dataclass
class Assembly:
    """The parts of an environment, resolved from its constructor's keywords."""

    config: EnvConfig
    reward_fn: RewardFn | None
    scenario: Scenario
    safety_filter: SafetyFilter
    obs_spec: ObservationSpec
    action_space: spaces.Box
    observation_space: spaces.Box


def assemble(
    scenario: str | Scenario,
    safety_filter: str | SafetyFilter,
    config: EnvConfig | Mapping[str, Any] | None,
    reward: str | RewardFn | None,
    context: str,
    max_episode_steps: int | None = None,
) -> Assembly:
    """Resolve an environment's keywords (see :class:`~shared_env.env.SharedControlEnv`).

    A compiled filter object passed in is copied and the copy configured with this env's
    configuration: the caller's object is never changed. ``max_episode_steps`` sets
    ``config.max_steps`` (:func:`resolve_episode_length`). ``context`` names the env in
    guarantee warnings.
    """
    resolved = resolve_episode_length(resolve_config(config), config, max_episode_steps)
    resolved, reward_fn = resolve_reward(resolved, reward)
    chosen = make_scenario(scenario)
    built = make_filter(safety_filter, resolved)
    if isinstance(built, CompiledFilter):
        if not isinstance(safety_filter, str):
            built = copy.copy(built)
        built.config = resolved
    check_filter_guarantees(resolved, built, chosen, context)
    spec = ObservationSpec(resolved.obstacles_observed)
    low, high = spec.bounds()
    return Assembly(
        config=resolved,
        reward_fn=reward_fn,
        scenario=chosen,
        safety_filter=built,
        obs_spec=spec,
        action_space=spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
        observation_space=spaces.Box(low, high, dtype=np.float32),
    )
