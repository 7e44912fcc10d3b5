"""Paper-style figures and videos of recorded episodes, and the rollout script that writes them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from script_loading import load_script

from agents import make_operator
from shared_env import SharedControlEnv
from shared_env.analysis.rollout import run_episode

matplotlib = pytest.importorskip("matplotlib")
imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("imageio_ffmpeg")


from shared_env.viz.figures import (  # noqa: E402
    BOUNDARY_COLOUR,
    HYSTERESIS_COLOUR,
    compact_numbers,
    decision_times,
    label_position,
    mark_outliers,
    merge_points,
    poses_before_steps,
    save_figure,
    theta_tilde_figure,
    thin_arrows,
    trajectory_figure,
    visits,
    write_episode_figures,
)
from shared_env.viz.video import RecordEpisodeVideo, VideoWriter  # noqa: E402


def make_env(**kwargs) -> SharedControlEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SharedControlEnv(**kwargs)


@pytest.fixture(scope="module")
def adversarial_episode():
    env = make_env(scenario="paper-room")
    return run_episode(env, make_operator("worst-case"), seed=0, max_steps=300), env.config


def test_episode_figures_are_written_as_png_and_svg(adversarial_episode, tmp_path):
    trajectory, config = adversarial_episode
    paths = write_episode_figures(
        trajectory, tmp_path, "ep", u_h_max=config.U_h, target_radius=config.target_radius
    )
    names = sorted(p.name for p in paths)
    expected = sorted(
        f"ep_{kind}.{fmt}"
        for kind in ("trajectory", "goal_points", "theta_tilde", "signals")
        for fmt in ("png", "svg")
    )
    assert names == expected
    for path in paths:
        data = path.read_bytes()
        assert len(data) > 5000
        if path.suffix == ".png":
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert b"<svg" in data[:2000]
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temporary files


def test_trajectory_figure_draws_paper_elements(adversarial_episode):
    trajectory, config = adversarial_episode
    fig = trajectory_figure(trajectory, config.U_h, goal_points=True)
    ax = fig.axes[0]
    yellow = [p for p in ax.patches if p.get_facecolor()[:3] == matplotlib.colors.to_rgb("#f0c81e")]
    assert len(yellow) == len(trajectory.obstacles)
    to_rgb = matplotlib.colors.to_rgb
    dashed = [p for p in ax.patches if p.get_linestyle() == "--"]
    dotted = [p for p in ax.patches if p.get_linestyle() == ":"]
    assert len(dashed) == len(dotted) == len(trajectory.obstacles)  # M_d and M_h, one each
    assert {p.get_edgecolor()[:3] for p in dashed} == {to_rgb(BOUNDARY_COLOUR)}
    assert {p.get_edgecolor()[:3] for p in dotted} == {to_rgb(HYSTERESIS_COLOUR)}
    (quiver,) = ax.collections
    bases = quiver.get_offsets()
    assert len(bases) > 3  # u_h arrows along the path
    gaps = np.hypot(*(bases[:, None, :] - bases[None, :, :]).transpose(2, 0, 1))
    assert gaps[np.triu_indices(len(bases), 1)].min() >= 0.3  # thinned: none piled up
    boxes = [t for t in ax.texts if t.get_bbox_patch() is not None]
    assert 0 < len(boxes) <= 2 * len(trajectory.goal_events)
    numbers = " ".join(t.get_text() for t in boxes)
    for n in range(1, len(trajectory.goal_events) + 1):
        assert str(n) in numbers
    labels = [t for t in ax.texts if t.get_bbox_patch() is None]
    path = np.column_stack([trajectory.column("x"), trajectory.column("y")])
    for text in labels:  # obstacle numbers are clear of the path
        x, y = text.get_position()
        assert np.min(np.hypot(path[:, 0] - x, path[:, 1] - y)) > 0.1


def test_thin_arrows_keeps_bases_apart_in_order():
    rows = np.array([[0, 0, 1, 0], [0.1, 0, 1, 0], [0.5, 0, 1, 0], [0.05, 0.05, 1, 0.0]])
    assert thin_arrows(rows, 0.3).tolist() == [[0, 0, 1, 0], [0.5, 0, 1, 0]]
    assert len(thin_arrows(rows[:0], 0.3)) == 0


def test_goal_markers_merge_when_they_coincide():
    points = [(0.0, 0.0), (2.0, 0.0), (0.05, 0.0), (2.0, 0.1), (0.0, 0.02)]
    assert merge_points(points, 0.2) == [[0, 2, 4], [1, 3]]
    assert compact_numbers([4]) == "4"
    assert compact_numbers([1, 3, 5]) == "1,3,5"
    assert compact_numbers([1, 3, 5, 7, 9]) == "1..9 (5)"


def test_obstacle_label_moves_off_a_path_through_the_centre():
    far = np.array([[5.0, 5.0], [6.0, 5.0]])
    assert label_position((0.0, 0.0), 0.4, 1.0, far) == (0.0, 0.0)
    through = np.column_stack([np.linspace(-2, 2, 50), np.zeros(50)])
    x, y = label_position((0.0, 0.0), 0.4, 1.0, through)
    assert np.hypot(x, y) > 1.0 and abs(y) > 0.5


def test_theta_tilde_figure_plots_only_time_in_danger(adversarial_episode):
    trajectory, _ = adversarial_episode
    fig = theta_tilde_figure(trajectory)
    ax = fig.axes[0]
    lines = [line for line in ax.lines if str(line.get_gid()).startswith("stay")]
    zone = trajectory.column("zone")
    runs = visits(zone == "danger")
    assert sum(len(line.get_xdata()) for line in lines) == int(np.sum(zone == "danger"))
    assert len(lines) == len(runs)
    obstacles = {int(trajectory.column("active_obstacle")[a]) for a, _ in runs}
    entries = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(entries) == len(obstacles)  # one legend entry per obstacle, not per stay
    assert all(e.startswith("obstacle ") for e in entries)
    assert "Fig" not in ax.get_title()


def test_theta_tilde_figure_says_when_the_robot_never_entered_danger(tmp_path):
    env = make_env(scenario="paper-room")
    trajectory = run_episode(env, make_operator("idle"), seed=0, max_steps=3)
    fig = theta_tilde_figure(trajectory)
    assert any("never entered" in t.get_text() for t in fig.axes[0].texts)
    assert save_figure(fig, tmp_path / "tt", ("png",))[0].stat().st_size > 0
    with pytest.raises(ValueError, match="format"):
        save_figure(fig, tmp_path / "tt", ("bmp",))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), max_size=40))
def test_visits_are_the_maximal_true_runs(mask):
    runs = visits(np.array(mask, dtype=bool))
    covered = [k for a, b in runs for k in range(a, b)]
    assert covered == [k for k, value in enumerate(mask) if value]
    for a, b in runs:
        assert a < b and (a == 0 or not mask[a - 1]) and (b == len(mask) or not mask[b])


def test_decision_times_and_poses_before_steps(adversarial_episode):
    trajectory, config = adversarial_episode
    t = decision_times(trajectory)
    assert t[0] == 0.0 and np.allclose(np.diff(t), config.dt)
    poses = poses_before_steps(trajectory)
    assert tuple(poses[0]) == trajectory.start
    assert poses[5, 0] == trajectory.records[4]["x"]


def test_outliers_are_marked_not_hidden():
    fig = matplotlib.figure.Figure()
    ax = fig.add_subplot()
    t = np.arange(100) * 0.05
    values = np.sin(t)
    values[40] = -2000.0
    mark_outliers(ax, t, values)
    low, high = ax.get_ylim()
    assert -10 < low < -1 and 1 < high < 10
    assert "-2e+03" in ax.get_title(loc="right") and "1 samples" in ax.get_title(loc="right")
    plain = fig.add_subplot(2, 1, 2)
    mark_outliers(plain, t, np.sin(t))
    assert not plain.get_title(loc="right")


# --- video ------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_writer_writes_every_frame(tmp_path, suffix):
    frames = [np.full((64, 80, 3), 20 * k, dtype=np.uint8) for k in range(6)]
    path = tmp_path / f"clip{suffix}"
    with VideoWriter(path, fps=20) as writer:
        for frame in frames:
            writer.append(frame)
    assert path.stat().st_size > 0
    reader = imageio.get_reader(path)
    count = reader.count_frames() if suffix == ".mp4" else len(reader)
    assert count == len(frames)
    assert list(tmp_path.iterdir()) == [path]


def test_video_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="video path"):
        VideoWriter(tmp_path / "clip.avi", fps=20)
    with pytest.raises(ValueError, match="fps"):
        VideoWriter(tmp_path / "clip.mp4", fps=0)
    writer = VideoWriter(tmp_path / "clip.mp4", fps=20)
    with pytest.raises(ValueError, match="frame shape"):
        writer.append(np.zeros((8, 8), dtype=np.uint8))
    writer.abort()
    assert not list(tmp_path.iterdir())


def test_record_episode_video_writes_one_short_episode(tmp_path):
    env = make_env(scenario="paper-single", config={"max_steps": 24}, render_mode="rgb_array")
    recorder = RecordEpisodeVideo(env, tmp_path, episodes=(0,), fmt="mp4", stride=2)
    operator = make_operator("idle")
    run_episode(recorder, operator, seed=0)
    run_episode(recorder, operator, seed=1)
    recorder.close()
    assert [p.name for p in recorder.paths] == ["episode0.mp4"]
    reader = imageio.get_reader(recorder.paths[0])
    assert reader.count_frames() == 1 + 24 // 2
    assert reader.get_meta_data()["fps"] == pytest.approx(10.0)
    with pytest.raises(ValueError, match="render_mode"):
        RecordEpisodeVideo(make_env(), tmp_path)


# --- the rollout script -----------------------------------------------------------------------


def test_rollout_script_writes_figures_video_table_and_config(tmp_path, capsys):
    rollout = load_script("rollout")
    out = tmp_path / "run"
    argv = ["--scenario", "paper-single", "--start", "Z2", "--operator", "idle", "--episodes", "2"]
    argv += ["--config", '{"max_steps": 30}', "--video", "gif", "--out", str(out)]
    assert rollout.main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {"episodes.csv", "config.json", "episode0.gif", "episode0_trajectory.png"} <= names
    assert {"episode0_trajectory.svg", "episode0_signals.png", "episode0_theta_tilde.svg"} <= names
    assert (out / "episode0.gif").stat().st_size > 0
    assert len((out / "episodes.csv").read_text().splitlines()) == 3
    assert "wrote" in capsys.readouterr().out
