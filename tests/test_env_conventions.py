"""Ecosystem conventions of both envs: one episode length, ``is_success`` and the safety cost."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import shared_env
from shared_env import ConfigError, Obstacle, Scenario, SharedControlEnv, SharedControlVectorEnv
from shared_env.model.allocation import OB_RO
from shared_env.sim.layout import P

QUIET = {"guarantees": "ignore"}
#: Open field: driving straight neither collides, succeeds nor leaves it for thousands of steps.
OPEN = Scenario("open", bounds=(-1e3, 1e3, -1e3, 1e3), start=(0.0, 0.0, 0.0), target=(0.0, 900.0))
INTO_OBSTACLE = Scenario(
    "into-obstacle",
    obstacles=(Obstacle(3.0, 2.0),),
    bounds=(0.0, 8.0, 0.0, 4.0),
    start=(1.0, 2.0, 0.0),
    target=(7.0, 3.5),
)
TO_TARGET = Scenario(
    "to-target", bounds=(0.0, 8.0, 0.0, 4.0), start=(1.0, 2.0, 0.0), target=(3.0, 2.0)
)
STRAIGHT = np.zeros(1)


def episode_length(env: gym.Env) -> tuple[int, bool, bool]:
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(STRAIGHT)
        steps += 1
        if terminated or truncated:
            return steps, terminated, truncated


def test_the_registered_env_has_no_time_limit_of_its_own():
    assert gym.spec(shared_env.ENV_ID).max_episode_steps is None


@pytest.mark.parametrize("max_steps", [50, 1500])
def test_gym_make_episode_length_is_config_max_steps(max_steps):
    env = gym.make(
        shared_env.ENV_ID, scenario=OPEN, filter="none", config={**QUIET, "max_steps": max_steps}
    )
    assert episode_length(env) == (max_steps, False, True)


def test_max_episode_steps_sets_config_max_steps_of_the_single_env():
    env = SharedControlEnv(scenario=OPEN, filter="none", config=QUIET, max_episode_steps=1500)
    assert env.config.max_steps == 1500
    assert episode_length(env) == (1500, False, True)


def test_max_episode_steps_and_a_different_config_max_steps_conflict():
    with pytest.raises(ConfigError, match="max_episode_steps=200 is invalid.*max_steps=100"):
        SharedControlEnv(config={**QUIET, "max_steps": 100}, max_episode_steps=200)
    with pytest.raises(ConfigError, match="max_episode_steps=200"):
        SharedControlVectorEnv(2, config={**QUIET, "max_steps": 100}, max_episode_steps=200)
    with pytest.raises(ConfigError, match="must be an integer"):
        SharedControlEnv(config=QUIET, max_episode_steps=12.5)
    same = SharedControlEnv(config={**QUIET, "max_steps": 100}, max_episode_steps=100)
    assert same.config.max_steps == 100


def test_make_vec_keeps_the_config_max_steps():
    envs = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        scenario=OPEN,
        filter="none",
        config={**QUIET, "max_steps": 1500},
    )
    assert envs.unwrapped.config.max_steps == 1500
    envs.reset(seed=0)
    for step in range(1, 1501):
        _, _, terminated, truncated, _ = envs.step(np.zeros((2, 1)))
        assert not terminated.any()
        assert truncated.all() == (step == 1500)


def test_make_vec_max_episode_steps_sets_the_length_and_conflicts_raise():
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point", "scenario": OPEN}
    envs = gym.make_vec(shared_env.ENV_ID, config=QUIET, max_episode_steps=1500, **kwargs)
    assert envs.unwrapped.config.max_steps == 1500
    with pytest.raises(ConfigError, match="max_episode_steps"):
        gym.make_vec(
            shared_env.ENV_ID, config={**QUIET, "max_steps": 10}, max_episode_steps=20, **kwargs
        )


def run_to_end(env: SharedControlEnv) -> list[dict]:
    env.reset(seed=0)
    infos = []
    while True:
        _, _, terminated, truncated, info = env.step(STRAIGHT)
        infos.append(info)
        if terminated or truncated:
            return infos


def test_is_success_follows_success():
    infos = run_to_end(SharedControlEnv(scenario=TO_TARGET, filter="none", config=QUIET))
    assert infos[-1]["is_success"] is True and infos[-1]["success"] is True
    assert not any(info["is_success"] for info in infos[:-1])
    _, reset_info = SharedControlEnv(scenario=TO_TARGET, config=QUIET).reset(seed=0)
    assert reset_info["is_success"] is False


def test_cost_is_one_on_the_collision_step_only_by_default():
    infos = run_to_end(SharedControlEnv(scenario=INTO_OBSTACLE, filter="none", config=QUIET))
    assert infos[-1]["collision"]
    assert [info["cost"] for info in infos] == [0.0] * (len(infos) - 1) + [1.0]


def test_cost_margin_charges_every_step_closer_than_the_margin():
    margin = 0.5
    config = {**QUIET, "cost_margin": margin}
    infos = run_to_end(SharedControlEnv(scenario=INTO_OBSTACLE, filter="none", config=config))
    costs = np.array([info["cost"] for info in infos])
    near = np.array([info["step_clearance"] < margin for info in infos])
    assert set(costs) == {0.0, 1.0}
    assert np.array_equal(costs == 1.0, near)
    assert near.sum() > 1


def test_cost_margin_is_validated():
    with pytest.raises(ConfigError, match="cost_margin"):
        SharedControlEnv(config={"cost_margin": -1.0})


def test_vector_env_reports_is_success_and_cost():
    envs = SharedControlVectorEnv(2, scenario=INTO_OBSTACLE, filter="none", config=QUIET)
    envs.reset(seed=0)
    while True:
        _, _, terminated, _, infos = envs.step(np.zeros((2, 1)))
        if terminated.any():
            break
    assert infos["cost"].tolist() == [1.0, 1.0]
    assert infos["is_success"].tolist() == [False, False]


def test_gymnasium_record_video_writes_an_episode(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make(
        shared_env.ENV_ID,
        scenario=TO_TARGET,
        filter="none",
        config={**QUIET, "max_steps": 10},
        render_mode="rgb_array",
    )
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda k: k == 0, disable_logger=True)
    episode_length(env)
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


def test_sb3_vec_video_recorder_over_single_envs(tmp_path):
    pytest.importorskip("moviepy")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecVideoRecorder

    def make():
        return gym.make(
            shared_env.ENV_ID,
            filter="none",
            config={**QUIET, "max_steps": 10},
            render_mode="rgb_array",
        )

    folder = tmp_path / "videos"
    envs = VecVideoRecorder(
        DummyVecEnv([make]), str(folder), record_video_trigger=lambda s: s == 0, video_length=8
    )
    envs.reset()
    for _ in range(9):
        envs.step(np.zeros((1, 1)))
    envs.close()
    assert [p.suffix for p in folder.glob("*.mp4")] == [".mp4"]


def test_a_step_whose_arc_grazes_an_obstacle_between_clear_end_points_collides():
    """The clearance along a step is the arc's own (the exact distance, not the end points'):
    the robot drives straight past an obstacle so that its path cuts 20 um into it at the
    middle of a step whose two end points are both clear (by about 36 um)."""
    probe = SharedControlEnv(scenario=INTO_OBSTACLE, filter="none", config=QUIET)
    probe.reset(seed=0)
    a = probe.state.arrays
    radius = float(a.obstacles[0, 0, OB_RO])  # the robot radius included
    step = float(a.params[P.V] * a.params[P.DT])
    depth = 2e-5
    start_x = 3.0 - step / 2 - 100 * step
    graze = Scenario(
        "graze",
        obstacles=(Obstacle(3.0, 2.0),),
        bounds=(0.0, 8.0, 0.0, 4.0),
        start=(start_x, 2.0 - (radius - depth), 0.0),
        target=(7.0, 3.5),
    )
    infos = run_to_end(SharedControlEnv(scenario=graze, filter="none", config=QUIET))
    last = infos[-1]
    assert len(infos) == 101 and last["collision"]
    assert last["step_clearance"] == pytest.approx(-depth, abs=1e-9)
    assert last["clearance"] > 3e-5 and infos[-2]["clearance"] > 3e-5
