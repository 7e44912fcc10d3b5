"""Configuration and scenario validation: clear errors that name the field and the value."""

from __future__ import annotations

import json
import math

import pytest

import shared_env
from shared_env import EnvConfig, Obstacle, Scenario, SharedControlEnv, load_config, make_scenario
from shared_env.config import ConfigError


def test_defaults_expose_the_paper_names():
    config = EnvConfig()
    assert (config.dt, config.U_h, config.robot.v, config.robot.omega_max) == (
        0.05,
        2.0,
        0.3,
        math.inf,
    )
    c = config.controller
    assert (c.k_a1, c.k_a2, c.alpha, c.beta, c.gamma, c.eps) == (1.5, 1.2, 0.5, 1.0, 1.0, 0.1)
    assert c.k_a2 > config.U_h / 2  # Eq. (23)


def test_nested_dotted_and_leaf_overrides_agree():
    a = EnvConfig.from_mapping({"controller": {"k_a1": 0.7}, "robot": {"omega_max": 1.5}})
    b = EnvConfig.from_mapping({"controller.k_a1": 0.7, "robot.omega_max": 1.5})
    c = EnvConfig.from_mapping({"k_a1": 0.7, "omega_max": 1.5})
    assert a == b == c


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"dt": -0.1}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"U_h": 0}, "U_h"),
        ({"k_a1": 0}, "k_a1"),
        ({"alpha": 1.0}, "alpha"),
        ({"robot": {"v": -1}}, "robot.v"),
        ({"history": 1}, "history"),
        ({"guarantees": "sometimes"}, "guarantees"),
        ({"reward": {"kind": "greedy"}}, "reward.kind"),
        ({"kappa": 3}, "kappa"),
        ({"robot": {"wheels": 2}}, "robot.wheels"),
    ],
)
def test_invalid_configs_name_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        EnvConfig.from_mapping(overrides)


def test_unknown_key_is_rejected_by_the_env():
    with pytest.raises(ValueError, match="unknown configuration key 'k_a3'"):
        SharedControlEnv(config={"k_a3": 1.0})


@pytest.mark.parametrize(
    ("radii", "field"),
    [((0.5, 0.4, 0.6), "r_d"), ((0.5, 0.9, 0.9), "r_h"), ((0.0, 0.9, 1.1), "r_o")],
)
def test_impossible_radii_are_rejected(radii, field):
    with pytest.raises(ValueError, match=field):
        Obstacle(0.0, 0.0, *radii).validate()
    with pytest.raises(ValueError, match=field):
        Scenario("bad", obstacles=(Obstacle(0.0, 0.0, *radii),))


def test_start_inside_an_obstacle_is_rejected():
    scenario = Scenario("s", obstacles=(Obstacle(2.0, 2.0),), start=(2.1, 2.0, 0.0), target=(8, 8))
    env = SharedControlEnv(scenario=scenario)
    with pytest.raises(ValueError, match="start=.*inside an obstacle"):
        env.reset(seed=0)
    env = SharedControlEnv(scenario="paper-room")
    with pytest.raises(ValueError, match="start"):
        env.reset(seed=0, options={"start": (1.4, 4.0, 0.0)})


def test_robot_radius_inflates_the_obstacles():
    env = SharedControlEnv(scenario="paper-single", config={"robot": {"radius": 0.17}})
    env.reset(seed=0)
    assert env.episode.obstacles[0, 2:].tolist() == pytest.approx([0.54, 1.07, 1.27])


def test_config_files_round_trip(tmp_path):
    config = EnvConfig.from_mapping({"k_a1": 0.9, "omega_max": 1.5})
    path = tmp_path / "config.json"
    path.write_text(config.to_json())
    assert load_config(path) == config
    toml = tmp_path / "config.toml"
    toml.write_text('dt = 0.02\n[robot]\nomega_max = "inf"\n')
    assert load_config(toml).dt == 0.02
    assert json.loads(EnvConfig().to_json())["robot"]["omega_max"] == "inf"


def test_scenarios_are_listed_and_values():
    names = shared_env.list_scenarios()
    assert {
        "paper-single",
        "paper-room",
        "overlap-hysteresis",
        "overlap-hysteresis-danger",
        "overlap-danger",
        "random",
    } <= set(names)
    assert make_scenario("paper-room") == make_scenario("paper-room")
    assert hash(make_scenario("paper-single", start="Z2"))
    with pytest.raises(ValueError, match="scenario='nowhere'"):
        make_scenario("nowhere")
    with pytest.raises(ValueError, match="start='Z9'"):
        make_scenario("paper-single", start="Z9")


def test_overlap_scenarios_have_the_geometry_of_fig_16():
    def gap(name):
        a, b = make_scenario(name).obstacles
        return math.dist((a.x, a.y), (b.x, b.y)), a

    d, ob = gap("overlap-hysteresis")
    assert ob.r_h + ob.r_d <= d < 2 * ob.r_h
    d, ob = gap("overlap-hysteresis-danger")
    assert 2 * ob.r_d <= d < ob.r_h + ob.r_d
    d, ob = gap("overlap-danger")
    assert 2 * ob.r_o < d < 2 * ob.r_d


def test_reset_options_are_validated():
    env = SharedControlEnv()
    with pytest.raises(ValueError, match="reset options"):
        env.reset(seed=0, options={"speed": 1})
    obs, info = env.reset(seed=0, options={"start": (2.7, 3.0, 0.5), "target": (5.0, 5.0)})
    assert info["pose"] == (2.7, 3.0, 0.5) and env.episode.target == (5.0, 5.0)
    # The override is for one episode only.
    env.reset()
    assert env.episode.start != (2.7, 3.0, 0.5)


def test_robot_profile_for_an_irobot_create():
    config = EnvConfig.from_mapping({"robot": "irobot-create"})
    assert config.robot.omega_max == pytest.approx(1.54) and config.robot.radius == 0.17
    tuned = EnvConfig.from_mapping({"robot": {"profile": "irobot-create", "omega_max": 2.0}})
    assert tuned.robot.omega_max == 2.0 and tuned.robot.radius == 0.17
    with pytest.raises(ConfigError, match="robot profile 'roomba'"):
        EnvConfig.from_mapping({"robot": "roomba"})


def test_command_line_overrides_from_json_or_file(tmp_path):
    from shared_env.config import overrides_from_text

    assert overrides_from_text('{"k_a1": 0.7}') == {"k_a1": 0.7}
    assert overrides_from_text(None) == {}
    path = tmp_path / "c.toml"
    path.write_text("dt = 0.02\n")
    assert overrides_from_text(str(path))["dt"] == 0.02
    with pytest.raises(ConfigError, match="config='k_a1=3'"):
        overrides_from_text("k_a1=3")
    with pytest.raises(ConfigError, match="must be an object"):
        overrides_from_text("[1, 2]")
