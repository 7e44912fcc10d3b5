"""shared_env: a Gymnasium environment for shared-autonomy research on mobile robots.

``import shared_env`` registers ``shared_env/SharedControl-v1`` (single env, and a vector entry
point for ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from shared_env.config import ConfigError, EnvConfig, ScenarioError, load_config
from shared_env.env import SharedControlEnv
from shared_env.filters import FilterStep, RobotState, SafetyFilter, list_filters, make_filter
from shared_env.model.theory import GuaranteeWarning, check_guarantees
from shared_env.scenarios import Obstacle, Scenario, list_scenarios, make_scenario
from shared_env.vector import SharedControlVectorEnv

__version__ = "0.1.0"

ENV_ID = "shared_env/SharedControl-v1"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="shared_env.env:SharedControlEnv",
        vector_entry_point="shared_env.vector:SharedControlVectorEnv",
        # No TimeLimit: the kernel truncates after config.max_steps (the one episode length;
        # max_episode_steps= sets it, see shared_env.assembly.resolve_episode_length).
        max_episode_steps=None,
    )

__all__ = [
    "ENV_ID",
    "ConfigError",
    "ScenarioError",
    "EnvConfig",
    "FilterStep",
    "GuaranteeWarning",
    "Obstacle",
    "RobotState",
    "SafetyFilter",
    "Scenario",
    "SharedControlEnv",
    "SharedControlVectorEnv",
    "check_guarantees",
    "list_filters",
    "list_scenarios",
    "load_config",
    "make_filter",
    "make_scenario",
]
