"""Scenario fields: finite, inside the workspace where required, counts and radii in range."""

from __future__ import annotations

import math
import warnings

import pytest

from shared_env import Obstacle, Scenario, SharedControlEnv
from shared_env.scenarios import ScenarioWarning, scenario_from_mapping

NAN = math.nan
INF = math.inf


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"start": (NAN, 1.0, 0.0)}, "start="),
        ({"start": (1.0, 1.0, INF)}, "start="),
        ({"target": (NAN, NAN)}, "target="),
        ({"target": (1.0, INF)}, "target="),
        ({"start": (20.0, 1.0, 0.0)}, "start=.*outside bounds"),
        ({"target": (5.0, -0.5)}, "target=.*outside bounds"),
        ({"start": (1.0, 1.0)}, "start="),
        ({"start": (True, 1.0, 0.0)}, "start="),
        ({"bounds": (0.0, NAN, 0.0, 10.0)}, "bounds="),
        ({"bounds": (0.0, 1e300, 0.0, 10.0)}, "bounds="),
        ({"bounds": (0.0, 10.0, 0.0)}, "bounds="),
        ({"random_obstacles": 10**9}, "random_obstacles=1000000000"),
        ({"random_obstacles": True}, "random_obstacles=True"),
        ({"random_obstacles": 2.5}, "random_obstacles=2.5"),
        ({"random_obstacles": -1}, "random_obstacles=-1"),
        ({"radius_range": (NAN, 0.5)}, "radius_range="),
        ({"radius_range": (0.5, 0.2)}, "radius_range="),
        ({"danger_margin": NAN}, "danger_margin=nan"),
        ({"hysteresis_margin": -0.1}, "hysteresis_margin=-0.1"),
        ({"wall_margin": NAN}, "wall_margin=nan"),
        ({"wall_margin": -1.0}, "wall_margin=-1.0"),
        ({"min_target_distance": INF}, "min_target_distance=inf"),
        ({"obstacle_gap": NAN}, "obstacle_gap=nan"),
        ({"named_starts": (("Z", (NAN, 0.0, 0.0)),)}, "named_starts"),
        ({"named_starts": (("Z", (50.0, 0.0, 0.0)),)}, "named_starts.*outside bounds"),
        ({"obstacles": (Obstacle(NAN, 1.0),)}, r"obstacles\[0\].x=nan"),
        ({"obstacles": (Obstacle(1.0, 1e300),)}, r"obstacles\[0\].y=1e\+300"),
        ({"obstacles": (Obstacle(1.0, 1.0, 0.5, 0.5, 0.9),)}, r"obstacles\[0\].r_d"),
        ({"obstacles": (Obstacle(1.0, 1.0, 0.5, 0.9, 0.8),)}, r"obstacles\[0\].r_h"),
        ({"obstacles": (Obstacle(1.0, 1.0, 0.5, 0.9, INF),)}, r"obstacles\[0\].r_h=inf"),
        ({"obstacles": ((1.0, 1.0),)}, "obstacles="),
        ({"name": 3}, "name=3"),
    ],
)
def test_invalid_scenario_fields_are_rejected(fields, named):
    with pytest.raises(ValueError, match=named):
        Scenario(**{"name": "s", **fields})


def test_target_inside_an_obstacle_warns():
    with pytest.warns(ScenarioWarning, match=r"target=\(5.0, 5.0\) lies inside obstacles\[0\]"):
        Scenario("s", obstacles=(Obstacle(5.0, 5.1),), start=(1.0, 1.0, 0.0), target=(5.0, 5.0))


def test_obstacle_outside_the_workspace_warns():
    with pytest.warns(ScenarioWarning, match=r"obstacles\[0\] .* wholly outside"):
        Scenario("s", obstacles=(Obstacle(12.0, 5.0),), bounds=(0.0, 10.0, 0.0, 10.0))


def test_a_wall_obstacle_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        Scenario("s", obstacles=(Obstacle(10.2, 5.0),), bounds=(0.0, 10.0, 0.0, 10.0))


def test_reset_overrides_outside_the_workspace_are_rejected():
    env = SharedControlEnv(scenario="paper-room")
    with pytest.raises(ValueError, match="start=.*outside bounds"):
        env.reset(seed=0, options={"start": (-3.0, 1.0, 0.0)})
    with pytest.raises(ValueError, match="target=.*outside bounds"):
        env.reset(seed=0, options={"target": (1.0, 9.0)})
    with pytest.raises(ValueError, match="target="):
        env.reset(seed=0, options={"target": {"x": 1}})


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"name": "s", "obstacles": 5}, "obstacles=5"),
        ({"name": "s", "obstacles": [[1, 2]]}, r"obstacles\[0\]"),
        ({"name": "s", "obstacles": [{"x": 1, "y": 2, "colour": 3}]}, r"obstacles\[0\]"),
        ({"name": "s", "bounds": 3}, "bounds=3"),
        ({"name": "s", "start": "Z1"}, "start='Z1'"),
        ({"name": "s", "named_starts": [["Z", 1]]}, "named_starts"),
        ({"name": "s", "speed": 1}, r"keys \['speed'\]"),
        ({"bounds": [0, 1, 0, 1]}, "no 'name'"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_scenario_mappings_of_the_wrong_shape_are_value_errors(data, named):
    with pytest.raises(ValueError, match=named):
        scenario_from_mapping(data)


def test_a_scenario_name_or_file_takes_a_named_start(tmp_path):
    import gymnasium as gym

    import shared_env
    from shared_env.scenarios import make_scenario, paper_single

    z2 = paper_single().with_start("Z2")
    assert make_scenario("paper-single:Z2") == z2
    path = paper_single().to_file(tmp_path / "single.toml")
    assert make_scenario(f"{path}:Z2").start == z2.start
    env = gym.make(shared_env.ENV_ID, scenario="paper-single:Z2", config={"guarantees": "ignore"})
    obs, _ = env.reset(seed=0)
    assert obs[:2].tolist() == pytest.approx(z2.start[:2], abs=1e-6)
    env.close()
    with pytest.raises(shared_env.ScenarioError, match="named starts are"):
        make_scenario("paper-single:Z9")
    with pytest.raises(shared_env.ScenarioError, match="known scenarios"):
        make_scenario("moon:Z1")
