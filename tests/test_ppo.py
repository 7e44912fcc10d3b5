"""The SB3 adapter, PPO smoke training, and the shipped PPO surrogates."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import shared_env  # noqa: E402
from agents import MODELS_DIR, PPO_MODELS, GoalSeeking, make_operator  # noqa: E402
from agents.sb3 import PPOOperator, SB3VecEnv  # noqa: E402
from agents.training import TrainSpec, load_record, save_record, train  # noqa: E402
from shared_env.env import SharedControlEnv  # noqa: E402

CONFIG = {"guarantees": "ignore"}
torch.set_num_threads(1)


def test_adapter_matches_dummy_vec_env_of_single_envs():
    """Same seeds, same actions: the batched adapter and SB3's DummyVecEnv over single envs
    give the same observations, rewards, dones, terminal observations and truncation flags,
    across autoresets."""
    n = 3
    config = {**CONFIG, "max_steps": 60}
    batched = SB3VecEnv(n, filter="harmonic", config=config, seed=4)
    dummy = DummyVecEnv([lambda: gym.make(shared_env.ENV_ID, config=config) for _ in range(n)])
    dummy.seed(4)
    np.testing.assert_allclose(batched.reset(), dummy.reset(), rtol=1e-6)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(200):
        actions = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        obs_a, rew_a, done_a, info_a = batched.step(actions)
        obs_b, rew_b, done_b, info_b = dummy.step(actions)
        np.testing.assert_allclose(obs_a, obs_b, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rew_a, rew_b, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(done_a, done_b)
        for i in np.flatnonzero(done_a):
            ended += 1
            np.testing.assert_allclose(
                info_a[i]["terminal_observation"], info_b[i]["terminal_observation"], atol=1e-6
            )
            assert info_a[i]["TimeLimit.truncated"] == info_b[i]["TimeLimit.truncated"]
            assert info_a[i]["episode"]["l"] >= 1
    assert ended >= n  # every env truncated at least once


def test_adapter_reports_episodes_and_truncation():
    env = SB3VecEnv(2, config={**CONFIG, "max_steps": 10}, seed=0)
    env.reset()
    for _ in range(10):
        obs, rewards, dones, infos = env.step(np.zeros((2, 1), dtype=np.float32))
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == 10
        assert not np.allclose(info["terminal_observation"], obs[0])
    assert rewards.dtype == np.float32


def test_naturalness_term_is_w_times_squared_gap_times_dt():
    w = 0.7
    plain = SB3VecEnv(4, reward="adversary", config=CONFIG, seed=1)
    natural = SB3VecEnv(
        4, reward="adversary", config=CONFIG, seed=1, reference=GoalSeeking(), naturalness=w
    )
    obs = plain.reset()
    natural.reset()
    actions = np.array([[1.0], [-0.5], [0.2], [0.0]], dtype=np.float32)
    reference = np.clip(GoalSeeking().act_batch(obs.astype(np.float64), {}), -1, 1)
    _, r_plain, _, _ = plain.step(actions)
    _, r_natural, _, _ = natural.step(actions)
    expected = w * (actions[:, 0] - reference) ** 2 * 0.05
    np.testing.assert_allclose(r_plain - r_natural, expected, rtol=1e-5, atol=1e-7)


def test_adapter_rejects_bad_naturalness():
    with pytest.raises(ValueError, match="naturalness=-1"):
        SB3VecEnv(2, naturalness=-1.0)
    with pytest.raises(ValueError, match="reference"):
        SB3VecEnv(2, naturalness=1.0)


def test_ppo_smoke_training_saves_reloads_and_acts(tmp_path):
    spec = TrainSpec(
        kind="filter-aware",
        total_steps=2048,
        num_envs=4,
        seed=0,
        config={"max_steps": 100},
        ppo={"n_steps": 128, "batch_size": 256, "n_epochs": 2},
    )
    record = train(spec, tmp_path, "smoke", progress=False)
    path = save_record(record, tmp_path)
    assert (tmp_path / "smoke.zip").is_file()
    loaded = load_record(path)
    assert loaded["steps_trained"] >= 2048
    assert loaded["env_config"]["reward.intervention"] == spec.intervention
    assert loaded["filter"] == "harmonic" and loaded["reward"] == "operator"
    operator = PPOOperator(tmp_path / "smoke.zip")
    model = PPO.load(tmp_path / "smoke.zip", device="cpu")
    env = SharedControlEnv(config=CONFIG)
    obs, info = env.reset(seed=0)
    action = operator.act(obs, info)
    assert action.shape == (1,) and abs(action[0]) <= 1
    expected, _ = model.predict(obs, deterministic=True)
    assert action[0] == pytest.approx(float(np.clip(expected[0], -1, 1)), abs=1e-6)
    batch = np.stack([obs, obs])
    assert operator.act(batch, None).shape == (2, 1)


def test_training_spec_rejects_bad_values():
    with pytest.raises(ValueError, match="kind='helper'"):
        TrainSpec(kind="helper")
    with pytest.raises(ValueError, match="total_steps=0"):
        TrainSpec(kind="cooperative", total_steps=0)


@pytest.mark.parametrize("name", sorted(PPO_MODELS))
def test_shipped_models_load_and_act(name):
    stem = PPO_MODELS[name]
    record = json.loads((MODELS_DIR / f"{stem}.json").read_text())
    assert record["model"] == f"{stem}.zip"
    operator = make_operator(name, u_h_max=2.0, dt=0.05)
    env = shared_env.SharedControlVectorEnv(8, config=CONFIG)
    obs, info = env.reset(seed=0)
    first = None
    for _ in range(20):
        actions = operator.act(obs, info)
        assert actions.shape == (8, 1) and np.all(np.abs(actions) <= 1)
        first = actions if first is None else first
        obs, _, _, _, info = env.step(actions)
    again = make_operator(name)
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(again.act(obs, info), first)
