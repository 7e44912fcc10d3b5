"""Scenario files: the TOML/YAML/JSON format, the shipped scenarios/ folder, and env specs."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import shared_env
from shared_env import Obstacle, Scenario, SharedControlEnv, make_scenario
from shared_env.scenario_files import scenario_toml
from shared_env.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
QUIET = {"guarantees": "ignore", "max_steps": 60}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_shipped_scenario_files_load_back_equal_to_the_built_ins(name):
    path = ROOT / "scenarios" / f"{name}.toml"
    assert Scenario.from_file(path) == SCENARIOS[name]()
    assert path.read_text() == scenario_toml(SCENARIOS[name]().to_dict())


@pytest.mark.parametrize("suffix", [".toml", ".yaml", ".yml", ".json"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_format_round_trips(tmp_path, name, suffix):
    scenario = SCENARIOS[name]()
    path = scenario.to_file(tmp_path / f"s{suffix}")
    assert Scenario.from_file(path) == scenario


def test_a_hand_written_toml_file_with_defaults(tmp_path):
    path = tmp_path / "room.toml"
    path.write_text(
        'name = "two-pillars"\nbounds = [0, 6, 0, 6]\nstart = [0.5, 0.5, 0.0]\n\n'
        "[[obstacles]]\nx = 2\ny = 2\n\n[[obstacles]]\nx = 4\ny = 4\nr_o = 0.3\n"
    )
    scenario = Scenario.from_file(path)
    assert scenario.obstacles == (Obstacle(2, 2), Obstacle(4, 4, r_o=0.3))
    assert scenario.target is None and scenario.random_obstacles == 0


def test_the_env_takes_a_scenario_file_and_runs_the_same_episodes(tmp_path):
    path = SCENARIOS["paper-room"]().to_file(tmp_path / "room.toml")
    by_file = SharedControlEnv(scenario=str(path), config=QUIET)
    by_name = SharedControlEnv(scenario="paper-room", config=QUIET)
    obs_file, _ = by_file.reset(seed=3)
    obs_name, _ = by_name.reset(seed=3)
    np.testing.assert_array_equal(obs_file, obs_name)
    for _ in range(20):
        a = by_file.step(np.array([0.4]))[0]
        b = by_name.step(np.array([0.4]))[0]
        np.testing.assert_array_equal(a, b)
    vector = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        scenario=path,
        config=QUIET,
    )
    assert vector.unwrapped.scenario == SCENARIOS["paper-room"]()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('name = "x"\ncolour = 3\n', "colour"),
        ('name = "x"\nbounds = [0, 1]\n', "bounds"),
        ("bounds = [0, 1, 0, 1]\n", "no 'name'"),
        ('name = "x"\nbounds = [0, 1, 0\n', "unreadable"),
    ],
)
def test_bad_files_name_the_file_and_the_field(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as error:
        Scenario.from_file(path)
    assert "bad.toml" in str(error.value)


def test_missing_file_and_bad_suffix(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        make_scenario(str(tmp_path / "none.toml"))
    with pytest.raises(ValueError, match="suffix"):
        Scenario.from_file(tmp_path / "room.txt")
    with pytest.raises(ValueError, match="known scenarios"):
        make_scenario("no-such-room")


def test_env_spec_round_trips_an_env_made_with_a_scenario():
    scenario = SCENARIOS["paper-single"]().with_start("Z2")
    env = gym.make(shared_env.ENV_ID, scenario=scenario, config=QUIET)
    again = gym.make(env.spec)
    assert again.unwrapped.scenario == scenario
    through_json = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert through_json.unwrapped.scenario == scenario
    assert json.loads(env.spec.to_json())["kwargs"]["scenario"]["name"] == "paper-single"
