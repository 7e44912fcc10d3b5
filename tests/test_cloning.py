"""Behaviour cloning: keyed demonstrations, observations rebuilt by replay, the supervised fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

from agents import GoalSeeking, make_operator  # noqa: E402
from agents.base import BaseOperator  # noqa: E402
from agents.cloning import (  # noqa: E402
    KeyedOperator,
    dataset,
    fit_policy,
    record_demonstrations,
    session_arrays,
)
from agents.sb3 import PPOOperator  # noqa: E402
from shared_env.analysis.session import Session  # noqa: E402
from shared_env.cli import train as train_command  # noqa: E402

CONFIG = {"guarantees": "ignore", "max_steps": 60}
torch.set_num_threads(1)


class Constant(BaseOperator):
    def __init__(self, values: list[float]) -> None:
        super().__init__()
        self.values = list(values)
        self.k = 0

    def act_batch(self, obs, info):
        value = self.values[min(self.k, len(self.values) - 1)]
        self.k += 1
        return np.full(obs.shape[0], value)


class Recording(BaseOperator):
    """Remembers every observation it acted on."""

    def __init__(self, inner: BaseOperator) -> None:
        super().__init__()
        self.inner = inner
        self.seen: list[np.ndarray] = []

    def reset(self, seed=None):
        self.inner.reset(seed)

    def act_batch(self, obs, info):
        self.seen.append(obs[0].copy())
        return self.inner.act_batch(obs, info)


def test_keyed_operator_ramps_like_the_keyboard():
    """A held key ramps |u_h| by rate dt per period up to U_h (Sec. 4.1); switching keys
    restarts the ramp; a command inside the deadband releases the key."""
    keyed = KeyedOperator(Constant([1.0] * 12 + [-0.5] * 2 + [0.05]), rate=4.0, dt=0.05)
    obs = np.zeros((1, 18))
    out = [float(keyed.act(obs, None)[0, 0]) for _ in range(15)]
    np.testing.assert_allclose(out[:12], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 1, 1])
    np.testing.assert_allclose(out[12:], [-0.1, -0.2, 0.0])


def test_keyed_operator_rejects_bad_settings():
    with pytest.raises(ValueError, match="deadband=1.5"):
        KeyedOperator(GoalSeeking(), deadband=1.5)
    with pytest.raises(ValueError, match="rate=0"):
        KeyedOperator(GoalSeeking(), rate=0)


def test_replay_rebuilds_the_observations_the_operator_saw():
    recorder = Recording(KeyedOperator(GoalSeeking()))
    (session,) = record_demonstrations(recorder, 1, config=CONFIG, seed=3)
    observations, actions = session_arrays(session)
    assert len(observations) == len(session.steps) == len(recorder.seen)
    np.testing.assert_array_equal(observations, np.asarray(recorder.seen, dtype=np.float64))
    np.testing.assert_array_equal(actions, session.actions)
    assert set(session.steps[0]) >= {"t", "u_h", "zone", "action", "x", "y", "theta"}


def test_a_session_that_does_not_replay_is_refused():
    (session,) = record_demonstrations(KeyedOperator(GoalSeeking()), 1, config=CONFIG, seed=3)
    session.steps[5]["x"] += 1e-9
    with pytest.raises(ValueError, match="step 5 does not replay"):
        session_arrays(session)


def test_fit_policy_learns_a_function_of_the_observation():
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(600, 18))
    actions = np.tanh(2 * obs[:, 6])
    model, stats = fit_policy(obs, actions, epochs=60, batch_size=64, seed=0)
    assert stats["validation_mse"] < 0.1 * stats["action_variance"]
    predicted, _ = model.predict(obs[:5].astype(np.float32), deterministic=True)
    np.testing.assert_allclose(predicted.reshape(-1), actions[:5], atol=0.2)


def test_fit_policy_rejects_mismatched_data():
    with pytest.raises(ValueError, match="do not pair up"):
        fit_policy(np.zeros((5, 18)), np.zeros(4))


def test_bc_command_clones_sessions_into_a_loadable_operator(tmp_path):
    """``shared-env train demonstrations`` then ``bc``: the model loads by path through the
    operator registry, its record's SHA-256 matches, and it acts in [-1, 1]."""
    script = train_command
    demos = tmp_path / "demos"
    config = json.dumps(CONFIG)
    assert (
        script.main(["demonstrations", "--episodes", "2", "--out", str(demos), "--config", config])
        == 0
    )
    files = sorted(str(p) for p in demos.glob("*.json"))
    assert len(files) == 2
    assert "not human" in Session.load(files[0]).meta["source"]
    out = tmp_path / "models"
    assert (
        script.main(
            ["bc", "--sessions", *files, "--epochs", "3", "--name", "bc-test", "--out", str(out)]
        )
        == 0
    )
    record = json.loads((out / "bc-test.json").read_text())
    assert record["kind"] == "behaviour-cloning" and record["scenarios"] == ["paper-room"]
    operator = PPOOperator(out / "bc-test.zip", sha256=record["sha256"])
    by_name = make_operator("bc-scripted", path=out / "bc-test.zip")
    obs, _ = dataset([Session.load(files[0])])
    np.testing.assert_array_equal(operator.act(obs, None), by_name.act(obs, None))
    assert np.all(np.abs(operator.act(obs, None)) <= 1)


def test_bc_command_needs_sessions():
    script = train_command
    with pytest.raises(SystemExit, match="--sessions"):
        script.main(["bc"])
