"""The batched env: same trajectories as the single env, gymnasium's autoreset semantics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import shared_env
from shared_env import SharedControlEnv, SharedControlVectorEnv

N = 4
STEPS = 400


def vector_rollout(scenario, actions, mode="NextStep", seed=10):
    vec = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=N,
        vectorization_mode="vector_entry_point",
        scenario=scenario,
        autoreset_mode=mode,
        config={"guarantees": "ignore"},
    )
    obs, _ = vec.reset(seed=seed)
    frames = [obs]
    results = []
    for action in actions:
        result = vec.step(action)
        frames.append(result[0])
        results.append(result)
    return frames, results


def single_rollout(scenario, actions, i, seed=10):
    """Env i of the batch as a single env seeded seed + i, reset after each episode."""
    env = SharedControlEnv(scenario=scenario, config={"guarantees": "ignore"})
    obs, _ = env.reset(seed=seed + i)
    frames, rewards, ends = [obs], [], []
    needs_reset = False
    for action in actions:
        if needs_reset:
            obs, _ = env.reset()
            reward, ended = 0.0, False
        else:
            obs, reward, terminated, truncated, _ = env.step(action[i])
            ended = terminated or truncated
        needs_reset = ended
        frames.append(obs)
        rewards.append(reward)
        ends.append(ended)
    return frames, rewards, ends


@pytest.mark.parametrize("scenario", ["paper-room", "random"])
def test_env_i_equals_single_env_seeded_seed_plus_i(scenario):
    actions = np.random.default_rng(0).uniform(-1, 1, (STEPS, N, 1)).astype(np.float32)
    frames, results = vector_rollout(scenario, actions)
    ended_somewhere = False
    for i in range(N):
        single_frames, rewards, ends = single_rollout(scenario, actions, i)
        for t in range(STEPS + 1):
            assert np.array_equal(frames[t][i], single_frames[t]), (i, t)
        for t in range(STEPS):
            assert results[t][1][i] == rewards[t]
            assert bool(results[t][2][i] or results[t][3][i]) == ends[t]
        ended_somewhere |= any(ends)
    assert ended_somewhere, "the rollout should cover at least one autoreset"


def test_same_step_autoreset_hands_over_the_final_observation():
    actions = np.zeros((STEPS, N, 1), dtype=np.float32)
    next_frames, next_results = vector_rollout("paper-room", actions, "NextStep")
    same_frames, same_results = vector_rollout("paper-room", actions, "SameStep")
    # Until the first episode end both modes agree exactly.
    first_end = min(t for t, r in enumerate(next_results) if (r[2] | r[3]).any())
    for t in range(first_end + 1):
        assert np.array_equal(next_frames[t], same_frames[t])
    info = same_results[first_end][4]
    done = same_results[first_end][2] | same_results[first_end][3]
    assert np.array_equal(info["_final_obs"], done)
    for i in np.flatnonzero(done):
        # The final observation is the one NEXT_STEP returned; the returned one is a fresh episode.
        assert np.array_equal(info["final_obs"][i], next_frames[first_end + 1][i])
        assert info["final_info"]["_collision"][i] or info["final_info"]["_out_of_bounds"][i]
        assert same_frames[first_end + 1][i][4] == pytest.approx(0.3)
        assert info["t"][i] == 0.0


def test_next_step_ignores_the_action_of_a_resetting_env():
    vec = SharedControlVectorEnv(num_envs=2, scenario="paper-room", config={"guarantees": "ignore"})
    vec.reset(seed=0)
    straight = np.zeros((2, 1), dtype=np.float32)
    for _ in range(2000):
        _, _, terminated, truncated, _ = vec.step(straight)
        if (terminated | truncated).any():
            break
    done = terminated | truncated
    obs, rewards, terminated, truncated, info = vec.step(straight)
    assert np.all(rewards[done] == 0.0) and not terminated[done].any() and not truncated[done].any()
    assert np.all(info["t"][done] == 0.0)


def test_a_reward_callable_is_not_called_for_a_next_step_reset():
    """The step that only resets an env (NEXT_STEP) made no transition: its reward is 0, as the
    built-in reward's, and a reward callable is not asked for one."""
    seen = []

    def reward(info):
        seen.append(float(info["t"]))
        return 1.0

    config = {"guarantees": "ignore", "max_steps": 2}
    vec = SharedControlVectorEnv(num_envs=2, config=config, reward=reward)
    vec.reset(seed=0)
    rewards = [vec.step(np.zeros((2, 1)))[1] for _ in range(5)]
    assert [r.tolist() for r in rewards] == [[1.0] * 2, [1.0] * 2, [0.0] * 2, [1.0] * 2, [1.0] * 2]
    assert seen == [0.05, 0.05, 0.1, 0.1, 0.05, 0.05, 0.1, 0.1]


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"autoreset_mode": "Disabled"}, r"autoreset_mode='Disabled' is invalid"),
        ({"autoreset_mode": gym.vector.AutoresetMode.DISABLED}, "choose from"),
        ({"parallel": "no"}, r"parallel='no' is invalid"),
        ({"parallel": 1}, r"parallel=1 is invalid"),
    ],
)
def test_vector_env_rejects_bad_arguments(kwargs, expected):
    with pytest.raises(ValueError, match=expected):
        SharedControlVectorEnv(num_envs=2, config={"guarantees": "ignore"}, **kwargs)


@pytest.mark.parametrize("seed", [1.5, "3", object(), True, -1])
def test_vector_reset_rejects_a_seed_that_is_neither_int_nor_sequence(seed):
    vec = SharedControlVectorEnv(num_envs=2, config={"guarantees": "ignore"})
    with pytest.raises(ValueError, match="seed=.* is invalid: expected an int >= 0"):
        vec.reset(seed=seed)


@pytest.mark.parametrize("bad", [3.0, -5, True, "4"])
def test_a_bad_seed_entry_is_named_before_any_env_is_reset(bad):
    vec = SharedControlVectorEnv(num_envs=3, config={"guarantees": "ignore"})
    vec.reset(seed=0)
    for _ in range(4):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"seed\[2\]=.* is invalid: expected an int >= 0 or None"):
        vec.reset(seed=[1, 2, bad])
    assert all(vec.state.time(i) > 0.0 for i in range(3))


def test_numpy_seeds_are_seeds():
    """np.int64 entries, an array of seeds and a 0-d array give what Python ints give."""

    def first_obs(seed):
        vec = SharedControlVectorEnv(num_envs=3, config={"guarantees": "ignore"})
        return vec.reset(seed=seed)[0]

    plain = first_obs([4, 5, 6])
    assert np.array_equal(first_obs([np.int64(4), 5, np.int64(6)]), plain)
    assert np.array_equal(first_obs(np.array([4, 5, 6])), plain)
    assert np.array_equal(first_obs(np.array(4)), plain)
    assert np.array_equal(first_obs(np.int64(4)), plain)


def test_vector_env_rejects_bad_actions():
    vec = SharedControlVectorEnv(num_envs=3, config={"guarantees": "ignore"})
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions shape"):
        vec.step(np.zeros((2, 1)))
    bad = np.zeros((3, 1))
    bad[1] = np.nan
    with pytest.raises(ValueError, match=r"actions\[1\]"):
        vec.step(bad)


def test_vector_infos_follow_gymnasium_format():
    vec = SharedControlVectorEnv(num_envs=3, config={"guarantees": "ignore"})
    vec.reset(seed=0)
    *_, info = vec.step(np.zeros((3, 1)))
    for key in ("u_h", "k_s", "zone", "active_obstacle", "goal_point", "clearance", "collision"):
        assert len(info[key]) == 3 and info["_" + key].all()
    assert set(info["zone"]) <= {"safe", "hysteresis", "danger"}


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_parallel_and_serial_kernels_agree(mode):
    actions = np.random.default_rng(3).uniform(-1, 1, (300, 8, 1))
    runs = []
    for parallel in (False, True):
        vec = SharedControlVectorEnv(
            num_envs=8,
            scenario="random",
            autoreset_mode=mode,
            parallel=parallel,
            config={"guarantees": "ignore"},
        )
        frames = [vec.reset(seed=4)[0]]
        frames += [vec.step(a)[0] for a in actions]
        runs.append(np.array(frames))
    assert np.array_equal(runs[0], runs[1])
