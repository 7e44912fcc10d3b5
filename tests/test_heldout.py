"""The held-out evaluation, mixed-scenario training, the renamed surrogates."""

from __future__ import annotations

import numpy as np
import pytest

from agents import GoalSeeking
from agents.evaluation import HELDOUT_COLUMNS, heldout_rows, markdown_table, training_scenarios


def test_heldout_rows_mark_what_was_held_out():
    config = {"max_steps": 60}
    rows = heldout_rows(
        {"goal-seeking": (GoalSeeking(), False), "trained": (GoalSeeking(), False)},
        ["paper-room", "paper-single"],
        trained_on={"trained": ["paper-room"]},
        episodes=4,
        seed=500,
        progress=False,
        config=config,
    )
    marks = {(r["scenario"], r["operator"]): r["held_out"] for r in rows}
    assert marks[("paper-room", "trained")] == "seeds"
    assert marks[("paper-single", "trained")] == "scenario"
    assert marks[("paper-room", "goal-seeking")] == "-"
    for row in rows:
        for key in ("success", "collision", "out_of_bounds", "timeout", "lean_on_filter_gap"):
            assert row[f"{key}_low"] <= row[key] + 1e-12 <= row[f"{key}_high"] + 2e-12
    table = markdown_table(rows, HELDOUT_COLUMNS)
    assert "paper-single" in table and "| scenario |" in table


def test_training_scenarios_of_records():
    assert training_scenarios({"spec": {"scenario": "paper-room", "mix": ["random"]}}) == [
        "paper-room",
        "random",
    ]
    assert training_scenarios({"spec": {"scenario": "paper-room"}}) == ["paper-room"]
    assert training_scenarios({"scenarios": ["paper-room"]}) == ["paper-room"]


sb3 = pytest.importorskip("stable_baselines3")


def test_mixed_env_seeds_and_steps_like_its_parts():
    from agents.sb3 import SB3VecEnv
    from agents.training import TrainSpec, make_training_env

    config = {"guarantees": "ignore", "max_steps": 30}
    spec = TrainSpec(kind="cooperative", mix=("random",), num_envs=5, seed=3, config=config)
    assert spec.env_counts() == [3, 2]
    mixed = make_training_env(spec)
    room = SB3VecEnv(3, scenario="paper-room", filter="none", config=config, seed=3)
    rand = SB3VecEnv(2, scenario="random", filter="none", config=config, seed=6)
    np.testing.assert_array_equal(mixed.reset(), np.concatenate([room.reset(), rand.reset()]))
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = rng.uniform(-1, 1, size=(5, 1)).astype(np.float32)
        obs, rewards, dones, infos = mixed.step(actions)
        a = room.step(actions[:3])
        b = rand.step(actions[3:])
        np.testing.assert_array_equal(obs, np.concatenate([a[0], b[0]]))
        np.testing.assert_array_equal(rewards, np.concatenate([a[1], b[1]]))
        np.testing.assert_array_equal(dones, np.concatenate([a[2], b[2]]))
        assert len(infos) == 5
    assert mixed.get_attr("num_envs") == [3, 3, 3, 2, 2]


def test_training_spec_rejects_bad_mixes():
    from agents.training import TrainSpec

    with pytest.raises(ValueError, match="given twice"):
        TrainSpec(kind="cooperative", mix=("paper-room",))
    with pytest.raises(ValueError, match="num_envs=1"):
        TrainSpec(kind="cooperative", mix=("random",), num_envs=1)


def test_time_limit_stops_training(tmp_path):
    import torch

    from agents.training import TrainSpec, train

    torch.set_num_threads(1)
    spec = TrainSpec(
        kind="cooperative",
        mix=("random",),
        total_steps=10**6,
        num_envs=4,
        config={"max_steps": 50},
        ppo={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
    )
    record = train(spec, tmp_path, "limited", progress=False, time_limit_s=0.5)
    assert record["stopped_by_time_limit"] is True
    assert record["steps_trained"] < 10**6
    assert (tmp_path / "limited.zip").is_file()


def test_deprecated_surrogate_names_warn_and_give_the_renamed_model():
    from agents import DEPRECATED_NAMES, make_operator

    obs = np.zeros((2, 18))
    obs[:, 2] = 1.0
    obs[:, 5] = 2.0
    for old, new in DEPRECATED_NAMES.items():
        with pytest.warns(FutureWarning, match=new):
            legacy = make_operator(old)
        np.testing.assert_array_equal(legacy.act(obs, None), make_operator(new).act(obs, None))
