"""The gymnasium contract: checkers, spaces, determinism, bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import shared_env
from shared_env import SharedControlEnv


def test_check_env_passes_without_warnings():
    env = gym.make(shared_env.ENV_ID, config={"guarantees": "ignore"}).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_sb3_check_env_passes():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", category=shared_env.GuaranteeWarning)
        sb3_checker.check_env(SharedControlEnv())


def test_same_seed_same_episode():
    a, b = SharedControlEnv(scenario="random"), SharedControlEnv(scenario="random")
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    assert np.array_equal(obs_a, obs_b)
    actions = np.random.default_rng(1).uniform(-1, 1, (200, 1)).astype(np.float32)
    for action in actions:
        ra = a.step(action)
        rb = b.step(action)
        assert np.array_equal(ra[0], rb[0]) and ra[1] == rb[1]
        if ra[2] or ra[3]:
            break


@pytest.mark.parametrize(
    "bad", [np.array([np.nan]), np.array([np.inf]), np.zeros(2), np.zeros((1, 2))]
)
def test_bad_actions_raise_value_error(bad):
    env = SharedControlEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_out_of_range_action_is_clipped():
    env = SharedControlEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0], dtype=np.float32))
    assert info["u_h"] == pytest.approx(env.config.U_h)


def test_the_former_env_id_points_to_the_current_one():
    """v0's trajectories are not reproduced (the singular-line treatment and the step guard
    changed them), so gymnasium refuses v0 and names v1."""
    import gymnasium as gym
    import pytest

    import shared_env

    assert shared_env.ENV_ID == "shared_env/SharedControl-v1"
    with pytest.raises(gym.error.DeprecatedEnv, match="SharedControl-v1"):
        gym.make("shared_env/SharedControl-v0")
