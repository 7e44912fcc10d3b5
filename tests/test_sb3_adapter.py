"""SB3VecEnv against SB3's conventions: reset options, Monitor statistics (rendering:
test_sb3_render.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor  # noqa: E402

from agents.sb3 import SB3VecEnv  # noqa: E402

CONFIG = {"guarantees": "ignore", "max_steps": 15}


class Straight:
    """A policy for evaluate_policy: deflection 0 for every env."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((obs.shape[0], 1), dtype=np.float32), None


def test_set_options_reaches_the_next_reset_only():
    env = SB3VecEnv(3, scenario="paper-room", config=CONFIG, seed=0)
    start = (1.0, 1.5, 0.3)
    env.set_options({"start": start})
    env.reset()
    poses = env.env.state.infos()["pose"]
    for pose in poses:
        np.testing.assert_allclose(pose, start)
    env.reset()
    assert not np.allclose(env.env.state.infos()["pose"][0], start)


def test_per_env_options_that_differ_are_refused():
    env = SB3VecEnv(2, config=CONFIG, seed=0)
    env.set_options([{"start": (1.0, 1.5, 0.3)}, {}])
    with pytest.raises(ValueError, match="same options"):
        env.reset()


def test_evaluate_policy_counts_episodes_without_a_monitor_warning():
    env = SB3VecEnv(2, config=CONFIG, seed=0)
    assert env.env_is_wrapped(Monitor) == [True, True]
    assert env.env_is_wrapped(VecMonitor) == [False, False]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rewards, lengths = evaluate_policy(
            Straight(), env, n_eval_episodes=4, return_episode_rewards=True, warn=True
        )
    assert lengths == [15, 15, 15, 15]
    assert len(rewards) == 4
