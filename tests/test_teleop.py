"""The keyboard operator (Sec. 4.1 ramp), live teleop through pygame events, and session replay."""

from __future__ import annotations

import importlib.util
import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from script_loading import load_script

from agents.keyboard import KeyboardRamp, KeySchedule, PygameKeys, TeleopSession, ramp_value
from shared_env import SharedControlEnv
from shared_env.analysis.rollout import run_episode
from shared_env.analysis.session import Session, replay

pygame = pytest.importorskip("pygame")

DT = 0.05


def make_env(**kwargs) -> SharedControlEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SharedControlEnv(**kwargs)


def expected_ramp(held: int, rate: float, saturation: float = 2.0) -> float:
    """Closed form of Sec. 4.1: |u_h| grows by rate * dt per period held, capped at U_h."""
    return min(rate * held * DT, saturation)


@settings(max_examples=40, deadline=None)
@given(
    rate=st.floats(0.5, 20.0),
    t_start=st.integers(0, 10),
    length=st.integers(1, 40),
    key=st.sampled_from(["left", "right"]),
)
def test_scripted_key_ramps_linearly_saturates_and_releases_to_zero(rate, t_start, length, key):
    operator = KeyboardRamp([(t_start * DT, (t_start + length) * DT, key)], rate=rate, dt=DT)
    operator.reset()
    obs = np.zeros(16)
    sign = 1.0 if key == "left" else -1.0
    for k in range(t_start + length + 5):
        action = operator.act(obs, {"t": k * DT})
        held = k - t_start + 1 if t_start <= k < t_start + length else 0
        expected = sign * expected_ramp(held, rate) / 2.0
        assert action.shape == (1,) and action[0] == pytest.approx(expected, rel=1e-6)


def test_ramp_in_the_env_reaches_u_h_and_left_turns_counter_clockwise():
    env = make_env(scenario="paper-room", filter="none")
    operator = KeyboardRamp([(0.0, 1.0, "left"), (1.5, 2.0, "right")], rate=4.0, dt=DT)
    trajectory = run_episode(env, operator, seed=0, max_steps=45)
    u_h = trajectory.column("u_h")
    expected = [expected_ramp(n, 4.0) for n in range(1, 21)] + [0.0] * 10
    expected += [-expected_ramp(n, 4.0) for n in range(1, 11)] + [0.0] * 5
    assert np.allclose(u_h, expected)
    theta = np.unwrap(np.concatenate([[trajectory.start[2]], trajectory.column("theta")]))
    assert theta[20] > theta[0] and theta[40] < theta[30]  # no filter: omega = u_h


def test_overlapping_keys_latest_press_wins_and_restarts_its_ramp():
    operator = KeyboardRamp([(0.0, 1.0, "left"), (0.5, 0.75, "right")], rate=1.0, dt=DT)
    obs = np.zeros(16)
    u = [operator.act(obs, {"t": k * DT})[0] * 2.0 for k in range(20)]
    assert u[9] == pytest.approx(expected_ramp(10, 1.0))
    assert u[10] == pytest.approx(-expected_ramp(1, 1.0))
    assert u[15] == pytest.approx(expected_ramp(1, 1.0))  # back to left, ramp restarted


def test_a_batch_keeps_one_ramp_per_env_and_restarts_on_a_new_episode():
    operator = KeyboardRamp([(0.0, 10.0, "left")], rate=1.0, dt=DT)
    obs = np.zeros((2, 16))
    operator.act(obs, {"t": np.array([0.0, 0.0])})
    out = operator.act(obs, {"t": np.array([DT, 0.0])})  # env 1 was reset
    assert out.shape == (2, 1)
    assert out[:, 0] * 2.0 == pytest.approx([expected_ramp(2, 1.0), expected_ramp(1, 1.0)])


def test_ramp_value_and_bad_arguments():
    assert ramp_value(3, 4.0, DT, 2.0) == pytest.approx(0.6)
    assert ramp_value(100, 4.0, DT, 2.0) == 2.0
    with pytest.raises(ValueError, match="rate"):
        KeyboardRamp(rate=0.0)
    with pytest.raises(ValueError, match="key"):
        KeySchedule.of([(0.0, 1.0, "up")])
    with pytest.raises(ValueError, match="t_end"):
        KeySchedule.of([(1.0, 0.5, "left")])
    with pytest.raises(ValueError, match="t_start"):
        KeySchedule.of([(-1.0, 0.5, "left")])
    with pytest.raises(ValueError, match="both"):
        KeyboardRamp([(0.0, 1.0, "left")], keys=KeySchedule(()))
    assert KeySchedule.of([(0.0, float("inf"), "left")]).direction(1e6) == 1


def post_key(kind: int, key: int) -> None:
    pygame.event.post(pygame.event.Event(kind, key=key, mod=0, unicode="", scancode=0))


def test_pygame_keys_follow_posted_events():
    env = make_env(render_mode="human")
    env.reset(seed=0)
    keys = PygameKeys()
    post_key(pygame.KEYDOWN, pygame.K_RIGHT)
    post_key(pygame.KEYDOWN, pygame.K_LEFT)
    for event in pygame.event.get():
        keys.handle(event)
    assert keys.direction(0.0) == 1
    post_key(pygame.KEYUP, pygame.K_LEFT)
    for event in pygame.event.get():
        keys.handle(event)
    assert keys.direction(0.0) == -1
    env.close()


@pytest.fixture(scope="module")
def teleop_recording(tmp_path_factory):
    """Hold left for 14 periods, release for 4, hold right for 6, via posted pygame events."""
    env = make_env(scenario="paper-single", render_mode="human")
    session = TeleopSession(env, "harmonic", seed=3, rate=4.0)
    pygame.event.clear()
    post_key(pygame.KEYDOWN, pygame.K_LEFT)
    for _ in range(14):
        assert session.step()
    post_key(pygame.KEYUP, pygame.K_LEFT)
    for _ in range(4):
        session.step()
    post_key(pygame.KEYDOWN, pygame.K_RIGHT)
    for _ in range(6):
        session.step()
    paths = session.save(tmp_path_factory.mktemp("teleop") / "session.json")
    env.close()
    return session, paths


def test_teleop_from_posted_key_events_gives_the_ramp(teleop_recording):
    session, paths = teleop_recording
    u_h = session.trajectory.column("u_h")
    expected = [expected_ramp(n, 4.0) for n in range(1, 15)] + [0.0] * 4
    expected += [-expected_ramp(n, 4.0) for n in range(1, 7)]
    assert np.allclose(u_h, expected)
    assert session.trajectory.column("key").tolist() == ["left"] * 14 + ["none"] * 4 + ["right"] * 6
    assert [p.suffix for p in paths] == [".json", ".csv"]
    assert len(paths[1].read_text().splitlines()) == 1 + 24


def test_teleop_recording_replays_exactly(teleop_recording):
    session, paths = teleop_recording
    loaded = Session.load(paths[0])
    assert loaded.seed == 3 and loaded.filter == "harmonic" and len(loaded.steps) == 24
    assert loaded.meta["source"] == "shared-env teleop"
    result = replay(loaded)
    assert result.matches and result.first_mismatch is None and result.max_pose_error == 0.0
    assert "matches" in result.message
    assert np.array_equal(result.trajectory.column("x"), session.trajectory.column("x"))


def test_replay_detects_a_changed_action_and_a_changed_seed(teleop_recording):
    _, paths = teleop_recording
    loaded = Session.load(paths[0])
    loaded.steps[10]["action"] = -loaded.steps[10]["action"]
    result = replay(loaded)
    assert not result.matches and result.first_mismatch == 10
    assert "does NOT match" in result.message
    reseeded = Session.load(paths[0])
    reseeded.seed = 4
    assert replay(reseeded).matches == (reseeded.make_scenario().start is not None)


def test_session_load_rejects_other_files(tmp_path):
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ValueError, match="format"):
        Session.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="invalid JSON"):
        Session.load(path)
    with pytest.raises(ValueError, match="filter"):
        Session(scenario={}, filter="mine", config={}, seed=0)


def test_rollout_replay_says_it_matches(teleop_recording, tmp_path, capsys):
    _, paths = teleop_recording
    rollout = load_script("rollout")
    assert rollout.main(["--replay", str(paths[0]), "--no-figures", "--out", str(tmp_path)]) == 0
    assert "replay matches the recording: 24 steps" in capsys.readouterr().out
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["replay_matches"] is True


def test_teleop_script_records_a_session(tmp_path, monkeypatch):
    teleop = load_script("teleop")
    real_get = pygame.event.get
    calls = {"n": 0}

    def scripted_events():
        calls["n"] += 1
        if calls["n"] == 1:
            return [pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT)]
        return real_get()

    monkeypatch.setattr(pygame.event, "get", scripted_events)
    out = tmp_path / "teleop"
    argv = ["--scenario", "paper-room", "--max-steps", "12", "--out", str(out), "--seed", "2"]
    assert teleop.main(argv) == 0
    session = Session.load(out / "session.json")
    assert len(session.steps) == 12 and session.meta["ended_by"] == "max_steps"
    assert session.steps[-1]["u_h"] == pytest.approx(-expected_ramp(12, 4.0))
    assert replay(session).matches
    session.seed = 5  # paper-room samples the start from the seed: another seed, another path
    assert not replay(session).matches
    if importlib.util.find_spec("matplotlib") is not None:
        assert (out / "session_trajectory.png").stat().st_size > 0
