"""The reproduction of Sec. 4 and the option to keep stepping after contact."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from shared_env import SharedControlEnv, make_scenario
from shared_env.config import ConfigError, EnvConfig

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _through_the_obstacle(terminate: bool) -> list[dict]:
    """Z1 aimed at the centre with the filter off: the robot drives into the obstacle.

    Returns the info dict of every step until the episode ends or 400 steps pass."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(
            scenario=make_scenario("paper-single", start="Z1"),
            filter="none",
            config={"terminate_on_collision": terminate, "max_steps": 400},
        )
    env.reset(seed=0)
    infos = []
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(1))
        infos.append(info)
        if terminated or truncated:
            return infos


def test_a_collision_ends_the_episode_by_default():
    infos = _through_the_obstacle(True)
    assert infos[-1]["collision"] and infos[-1]["step_clearance"] < 0.0
    assert not any(info["collision"] for info in infos[:-1])


def test_without_termination_the_robot_steps_on_through_the_obstacle():
    infos = _through_the_obstacle(False)
    contact = np.array([info["collision"] for info in infos])
    clearance = np.array([info["step_clearance"] for info in infos])
    assert contact.any() and not contact[-1]
    assert len(infos) > np.flatnonzero(contact)[-1] + 1
    np.testing.assert_array_equal(contact, clearance < 0.0)
    # The robot passed straight through: R_m (Eq. 29) is far below r_o.
    assert min(info["step_center_distance"] for info in infos) < 0.05
    assert clearance.min() < -0.3


def test_terminate_on_collision_is_validated():
    assert EnvConfig().terminate_on_collision is True
    with pytest.raises(ConfigError, match="terminate_on_collision"):
        EnvConfig.from_mapping({"terminate_on_collision": 1})


@pytest.mark.slow
def test_the_committed_report_is_what_the_script_writes(tmp_path):
    from shared_env.analysis.reproduction import write_report

    written = write_report(tmp_path)
    assert written.read_text() == (DOCS / "reproduction.md").read_text()
