"""SB3VecEnv(render_mode="rgb_array"): frames per env, SB3's render and VecVideoRecorder."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("pygame")

from stable_baselines3.common.vec_env import VecVideoRecorder  # noqa: E402
from stable_baselines3.common.vec_env.base_vec_env import tile_images  # noqa: E402

import shared_env  # noqa: E402
from agents.sb3 import SB3VecEnv  # noqa: E402
from shared_env.viz import render as render_module  # noqa: E402
from shared_env.viz.render import FRAME_HEIGHT, FRAME_WIDTH, MAP_SIZE, ROBOT, Renderer  # noqa: E402

#: Short episodes, so that a few dozen steps cross autoresets.
CONFIG = {"guarantees": "ignore", "max_steps": 12}


def turning_actions(steps: int, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, n, 1)).astype(np.float32)


def test_frames_have_the_frame_shape_and_follow_the_robot():
    env = SB3VecEnv(3, config=CONFIG, seed=4, render_mode="rgb_array")
    env.reset()
    first = env.get_images()
    assert len(first) == 3
    for frame in first:
        assert frame.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3)
        assert frame.dtype == np.uint8
    for _ in range(5):
        env.step(np.full((3, 1), 0.5, dtype=np.float32))
    later = env.get_images()
    for before, after in zip(first, later, strict=True):
        assert not np.array_equal(before[:, :MAP_SIZE], after[:, :MAP_SIZE])


def test_the_robot_is_drawn_at_each_envs_pose():
    env = SB3VecEnv(4, config=CONFIG, seed=11, render_mode="rgb_array")
    env.reset()
    for _ in range(3):
        env.step(np.zeros((4, 1), dtype=np.float32))
    frames = env.get_images()
    for i, frame in enumerate(frames):
        x, y, _ = env.env.state.pose(i)
        to_px, _ = Renderer.transform(env.env.state.episode(i).bounds)
        px, py = to_px(x, y)
        assert tuple(frame[py, px]) == ROBOT
    assert not np.array_equal(frames[0], frames[1])


def test_each_frame_is_the_single_envs_frame_for_the_same_seed_across_autoresets():
    n, seed, steps = 3, 7, 30
    env = SB3VecEnv(n, config=CONFIG, seed=seed, render_mode="rgb_array")
    env.reset()
    singles = [
        gym.make(shared_env.ENV_ID, config=CONFIG, render_mode="rgb_array") for _ in range(n)
    ]
    for i, single in enumerate(singles):
        single.reset(seed=seed + i)
    ended = 0
    for actions in turning_actions(steps, n):
        _, _, dones, _ = env.step(actions)
        ended += int(dones.sum())
        frames = env.get_images()
        for i, single in enumerate(singles):
            _, _, terminated, truncated, _ = single.step(actions[i])
            if terminated or truncated:  # what SB3's DummyVecEnv does within the step
                single.reset()
            np.testing.assert_array_equal(frames[i], single.render())
    assert ended >= n  # every env crossed at least one autoreset


def test_render_tiles_the_frames_and_honours_sb3s_mode_checks():
    env = SB3VecEnv(2, config=CONFIG, seed=0, render_mode="rgb_array")
    assert env.render_mode == "rgb_array"
    assert env.get_attr("render_mode") == ["rgb_array", "rgb_array"]
    assert env.metadata["render_fps"] == pytest.approx(20.0)
    env.reset()
    env.step(np.zeros((2, 1), dtype=np.float32))
    np.testing.assert_array_equal(env.render(), tile_images(env.get_images()))
    with pytest.warns(UserWarning, match="render mode"):
        assert env.render(mode="depth") is None


def test_without_a_render_mode_nothing_is_drawn(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a renderer was built without a render mode")

    monkeypatch.setattr(render_module, "Renderer", refuse)
    env = SB3VecEnv(2, config=CONFIG, seed=0)
    assert env.render_mode is None
    env.reset()
    for actions in turning_actions(20, 2):
        env.step(actions)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    with pytest.warns(UserWarning, match="rgb_array"):
        assert env.get_images() == [None, None]


def test_render_modes_other_than_rgb_array_are_refused():
    with pytest.raises(ValueError, match="render_mode='human'"):
        SB3VecEnv(2, config=CONFIG, render_mode="human")


def test_images_before_reset_raise():
    env = SB3VecEnv(2, config=CONFIG, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="reset"):
        env.get_images()


def test_vec_video_recorder_writes_a_video(tmp_path):
    pytest.importorskip(
        "moviepy", reason="moviepy is not installed (the video extra: shared_env[video])"
    )
    env = SB3VecEnv(2, config=CONFIG, seed=3, render_mode="rgb_array")
    recorder = VecVideoRecorder(
        env, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=16
    )
    recorder.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # moviepy's own
        for actions in turning_actions(20, 2):
            recorder.step(actions)
        recorder.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1
    assert videos[0].stat().st_size > 1000
    from moviepy.video.io.VideoFileClip import VideoFileClip

    with VideoFileClip(str(videos[0])) as clip:
        assert tuple(clip.size) == (FRAME_WIDTH, 2 * FRAME_HEIGHT)  # two frames tiled, 2 x 1
        assert clip.fps == pytest.approx(20.0)
        assert clip.duration == pytest.approx(17 / 20.0, abs=0.11)
