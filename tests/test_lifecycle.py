"""The env's life cycle: reset before use, stepping after the end, the vector env's first reset."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from shared_env import Obstacle, Scenario, SharedControlEnv, SharedControlVectorEnv

HEAD_ON = Scenario(
    "head-on",
    obstacles=(Obstacle(3.0, 2.0),),
    bounds=(0.0, 8.0, 0.0, 4.0),
    start=(1.0, 2.0, 0.0),
    target=(7.0, 2.0),
)


def test_step_after_the_episode_ended_warns_once():
    env = SharedControlEnv(scenario=HEAD_ON, filter="none", config={"guarantees": "ignore"})
    env.reset(seed=0)
    terminated = False
    for _ in range(200):
        _, _, terminated, _, info = env.step(np.zeros(1))
        if terminated:
            break
    assert terminated and info["collision"]
    with pytest.warns(UserWarning, match="step\\(\\) after the episode ended"):
        env.step(np.zeros(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(np.zeros(1))  # once per episode
        env.reset(seed=0)
        env.step(np.zeros(1))


def test_render_before_reset_is_a_clear_error():
    env = SharedControlEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="call reset\\(\\) before render\\(\\)"):
        env.render()
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def test_first_vector_reset_with_a_partial_mask_starts_every_env():
    env = SharedControlVectorEnv(3)
    obs, _ = env.reset(seed=0, options={"reset_mask": np.array([True, False, True])})
    reference = SharedControlVectorEnv(3)
    expected, _ = reference.reset(seed=0)
    np.testing.assert_array_equal(obs, expected)
    assert np.all(obs[:, 4] > 0)  # the forward speed of every env
    _, _, terminated, truncated, _ = env.step(np.zeros((3, 1)))
    assert not terminated.any() and not truncated.any()


@pytest.mark.parametrize("num_envs", [np.int64(3), np.int32(3), 3])
def test_num_envs_accepts_numpy_integers(num_envs):
    env = SharedControlVectorEnv(num_envs)
    assert env.num_envs == 3 and type(env.num_envs) is int
    obs, _ = env.reset(seed=0)
    assert obs.shape[0] == 3


@pytest.mark.parametrize("num_envs", [True, 0, 2.0, "3"])
def test_num_envs_rejects_non_integers(num_envs):
    with pytest.raises(ValueError, match="num_envs="):
        SharedControlVectorEnv(num_envs)
