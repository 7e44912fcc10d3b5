"""Recorded sessions: every outcome and float64 actions replay exactly; tampered files fail fast."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from script_loading import load_script

from shared_env import Obstacle, Scenario, SharedControlEnv
from shared_env.analysis.rollout import run_episode
from shared_env.analysis.session import Session, replay
from shared_env.config import ConfigError

CONFIG = {"guarantees": "ignore", "max_steps": 400}

ENDINGS = {
    "collision": Scenario(
        "into-obstacle",
        obstacles=(Obstacle(3.0, 2.0),),
        bounds=(0.0, 8.0, 0.0, 4.0),
        start=(1.0, 2.0, 0.0),
        target=(7.0, 3.5),
    ),
    "success": Scenario(
        "straight-to-target", bounds=(0.0, 8.0, 0.0, 4.0), start=(1.0, 2.0, 0.0), target=(3.0, 2.0)
    ),
    "out_of_bounds": Scenario(
        "into-wall", bounds=(0.0, 8.0, 0.0, 4.0), start=(6.0, 2.0, 0.0), target=(1.0, 1.0)
    ),
}


class Constant:
    """Sends the same float64 deflection at every step."""

    def __init__(self, value: float) -> None:
        self.value = value

    def act(self, obs, info=None):
        return np.array([self.value], dtype=np.float64)


class RandomFloat64:
    """Uniform float64 deflections that float32 cannot represent exactly."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info=None):
        return np.array([self.rng.uniform(-0.3, 0.3)], dtype=np.float64)


def record(scenario, operator, tmp_path, filter_name="none", seed=0):
    env = SharedControlEnv(scenario=scenario, filter=filter_name, config=CONFIG)
    trajectory = run_episode(env, operator, seed=seed)
    session = Session.from_trajectory(trajectory, env, filter_name, seed)
    path = tmp_path / "session.json"
    session.save(path)
    return trajectory, Session.load(path)


@pytest.mark.parametrize("ending", sorted(ENDINGS))
def test_sessions_ending_by_each_outcome_replay(ending, tmp_path):
    trajectory, session = record(ENDINGS[ending], Constant(0.0), tmp_path)
    assert trajectory.last_info[ending]
    assert session.steps[-1][ending] is True
    assert not any(row[ending] for row in session.steps[:-1])
    result = replay(session)
    assert result.matches, result.message


def test_float64_actions_replay_exactly(tmp_path):
    trajectory, session = record("paper-room", RandomFloat64(1), tmp_path, "harmonic", seed=2)
    actions = session.actions
    assert np.any(actions.astype(np.float32).astype(np.float64) != actions)
    result = replay(session)
    assert result.matches, result.message
    assert result.max_pose_error == 0.0


def test_replay_still_detects_a_changed_outcome(tmp_path):
    _, session = record(ENDINGS["collision"], Constant(0.0), tmp_path)
    session.steps[-1]["collision"] = False
    assert not replay(session).matches


def _tampered(tmp_path, edit) -> str:
    _, session = record(ENDINGS["success"], Constant(0.0), tmp_path)
    data = session.to_dict()
    edit(data)
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(data))
    return str(path)


TAMPERINGS = {
    "random_obstacles": (lambda d: d["scenario"].update(random_obstacles=10**9), ValueError),
    "obstacles": (lambda d: d["scenario"].update(obstacles=[{"x": 1}]), ValueError),
    "target": (lambda d: d["scenario"].update(target=[math.nan, 1.0]), ValueError),
    "config_value": (lambda d: d["config"].update(dt=1e300), ConfigError),
    "obstacles_observed": (lambda d: d["config"].update(obstacles_observed=10**9), ConfigError),
    "config_type": (lambda d: d.update(config=[1, 2]), ValueError),
    "scenario_type": (lambda d: d.update(scenario="paper-room"), ValueError),
    "seed": (lambda d: d.update(seed="zero"), ValueError),
    "seed_bool": (lambda d: d.update(seed=True), ValueError),
    "seed_negative": (lambda d: d.update(seed=-1), ValueError),
    "filter_type": (lambda d: d.update(filter=["harmonic"]), ValueError),
    "steps_type": (lambda d: d.update(steps={"a": 1}), ValueError),
    "step_type": (lambda d: d["steps"].__setitem__(0, 5), ValueError),
    "missing_pose": (lambda d: d["steps"][0].pop("x"), ValueError),
    "missing_action": (lambda d: d["steps"][0].pop("action"), ValueError),
    "action_type": (lambda d: d["steps"][0].update(action="left"), ValueError),
    "flag_type": (lambda d: d["steps"][0].update(collision="no"), ValueError),
    "too_many_steps": (lambda d: d["steps"].extend(d["steps"] * 400), ValueError),
    "missing_key": (lambda d: d.pop("config"), ValueError),
}


@pytest.mark.parametrize("name", sorted(TAMPERINGS))
def test_tampered_sessions_raise_a_clear_error(name, tmp_path):
    edit, error = TAMPERINGS[name]
    path = _tampered(tmp_path, edit)
    with pytest.raises(error, match="session file"):
        Session.load(path)


def test_rollout_replay_of_a_tampered_session_is_one_line(tmp_path):
    path = _tampered(tmp_path, lambda d: d["scenario"].update(random_obstacles=10**9))
    rollout = load_script("rollout")
    with pytest.raises(SystemExit, match="random_obstacles=1000000000 is invalid"):
        rollout.main(["--replay", path, "--no-figures", "--out", str(tmp_path / "out")])


def test_replay_writes_to_its_own_folder(tmp_path, monkeypatch, capsys):
    _, session = record(ENDINGS["collision"], Constant(0.0), tmp_path)
    monkeypatch.chdir(tmp_path)
    rollout = load_script("rollout")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert rollout.main(["--replay", str(tmp_path / "session.json"), "--no-figures"]) == 0
    assert "replay matches the recording" in capsys.readouterr().out
    assert (tmp_path / "runs" / "replay" / "config.json").is_file()
    assert not (tmp_path / "runs" / "rollout").exists()
