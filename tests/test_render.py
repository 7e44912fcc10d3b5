"""The pygame renderer and the drawing geometry it shares with the figures."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from script_loading import load_script

from agents import make_operator
from shared_env import SharedControlEnv
from shared_env.sim.layout import I, S
from shared_env.viz.drawing import arrow_stride, dash_segments, input_arrows, streamlines
from shared_env.viz.render import (
    FRAME_HEIGHT,
    FRAME_WIDTH,
    GOAL,
    OBSTACLE,
    STREAMLINE,
    Renderer,
    renderer_of,
    save_frame_png,
)

pygame = pytest.importorskip("pygame")


def make_env(**kwargs) -> SharedControlEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SharedControlEnv(**kwargs)


def centre_pixels(env: SharedControlEnv) -> list[tuple[int, int]]:
    to_px, _ = Renderer.transform(env.episode.bounds)
    return [to_px(row[0], row[1]) for row in env.episode.obstacles]


def test_import_opens_no_window_and_imports_no_gui():
    code = (
        "import sys, shared_env, agents, agents.keyboard, shared_env.viz.render,"
        " shared_env.viz.drawing,"
        " shared_env.analysis.session, shared_env.viz.video;"
        "print('pygame' in sys.modules, 'matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.parametrize("scenario", ["paper-room", "overlap-danger", "random"])
def test_rgb_frame_shape_and_obstacle_colour_at_centres(scenario):
    env = make_env(scenario=scenario, render_mode="rgb_array")
    for seed in range(3):
        env.reset(seed=seed)
        frame = env.render()
        assert frame.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3) and frame.dtype == np.uint8
        for px, py in centre_pixels(env):
            assert tuple(frame[py, px]) == OBSTACLE
    env.close()


def test_frames_change_as_the_robot_moves_and_are_fresh_arrays():
    env = make_env(scenario="paper-room", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(20):
        env.step(np.array([0.5], dtype=np.float32))
    second = env.render()
    assert second.shape == first.shape
    assert np.any(first != second)
    first[:] = 0
    assert np.any(env.render() != 0)
    for px, py in centre_pixels(env):
        assert tuple(second[py, px]) == OBSTACLE


def test_human_mode_opens_and_closes_a_window():
    env = make_env(scenario="paper-room", render_mode="human")
    env.reset(seed=0)
    env.step(np.array([0.0], dtype=np.float32))
    assert env.render() is None
    surface = pygame.display.get_surface()
    assert surface is not None and surface.get_size() == (FRAME_WIDTH, FRAME_HEIGHT)
    env.close()
    assert not pygame.display.get_init()


def test_render_without_mode_warns_and_renderer_of_refuses():
    env = make_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert env.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        renderer_of(env)


def run_until_goal(env: SharedControlEnv, operator: str = "worst-case", steps: int = 400):
    op = make_operator(operator)
    obs, info = env.reset(seed=0)
    switches = 0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(op.act(obs, info))
        switches += int(info["goal_switched"])
        if terminated or truncated:
            break
    return info, switches


def test_goal_points_are_recorded_with_their_entry_points_and_drawn():
    env = make_env(scenario="paper-room", render_mode="rgb_array")
    info, switches = run_until_goal(env)
    renderer = renderer_of(env)
    assert switches >= 1 and len(renderer.goal_events) == switches
    ex, ey, gx, gy, obstacle = renderer.goal_events[-1]
    f = env.state.fstate[0]
    assert (ex, ey) == (f[S.ENTRY_X], f[S.ENTRY_Y])
    assert (gx, gy) == (f[S.GOAL_X], f[S.GOAL_Y])
    row = env.episode.obstacles[obstacle]
    assert math.hypot(ex - row[0], ey - row[1]) <= row[3] + 1e-9  # generated on entering M_d
    frame = env.render()
    to_px, _ = Renderer.transform(env.episode.bounds)
    px, py = to_px(gx, gy)
    box = frame[py - 6 : py + 7, px - 6 : px + 7].reshape(-1, 3)
    assert (box == np.array(GOAL)).all(axis=1).sum() > 20


def test_streamlines_are_drawn_only_when_asked():
    env = make_env(scenario="paper-room", render_mode="rgb_array")
    run_until_goal(env, steps=120)
    assert env.state.istate[0, I.ACTIVE] >= 0
    colour = np.array(STREAMLINE)
    plain = env.render()
    renderer_of(env).show_streamlines = True
    lined = env.render()
    assert (plain == colour).all(axis=2).sum() == 0
    assert (lined == colour).all(axis=2).sum() > 500


def test_world_to_pixel_transform_is_uniform_and_centred():
    bounds = (-1.0, 6.5, -3.0, 3.5)
    to_px, scale = Renderer.transform(bounds)
    x0, y0 = to_px(-1.0, -3.0)
    x1, y1 = to_px(6.5, 3.5)
    assert x1 - x0 == pytest.approx(7.5 * scale, abs=1) and y0 - y1 == pytest.approx(
        6.5 * scale, abs=1
    )
    assert (x0 + x1) / 2 == pytest.approx(FRAME_HEIGHT / 2, abs=1)
    points = np.array([[0.3, 0.2], [6.0, -2.5], [-1.0, 3.5]])
    assert Renderer.points_to_px(bounds, points).tolist() == [list(to_px(*p)) for p in points]


def test_save_frame_png_round_trips(tmp_path):
    env = make_env(scenario="paper-room", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    path = save_frame_png(frame, tmp_path / "frame.png")
    loaded = pygame.surfarray.array3d(pygame.image.load(str(path))).transpose(1, 0, 2)
    assert np.array_equal(loaded, frame)
    with pytest.raises(ValueError, match="frame shape"):
        save_frame_png(frame[:, :, 0], tmp_path / "bad.png")


# --- drawing geometry ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    theta=st.floats(-math.pi, math.pi),
    u_h=st.floats(-2.0, 2.0).filter(lambda u: abs(u) >= 0.05),
)
def test_input_arrow_is_perpendicular_left_for_ccw_and_proportional(theta, u_h):
    (row,) = input_arrows([1.0], [2.0], [theta], [u_h], u_h_max=2.0, max_length=0.3)
    x0, y0, dx, dy = row
    assert (x0, y0) == (1.0, 2.0)
    assert math.hypot(dx, dy) == pytest.approx(0.3 * abs(u_h) / 2.0)
    heading = (math.cos(theta), math.sin(theta))
    assert dx * heading[0] + dy * heading[1] == pytest.approx(0.0, abs=1e-12)
    cross = heading[0] * dy - heading[1] * dx  # > 0: the arrow points left of the motion
    assert math.copysign(1.0, cross) == math.copysign(1.0, u_h)


def test_input_arrows_skip_small_inputs_and_take_every_kth():
    u_h = np.array([2.0, 0.0, -1.0, 0.01, 1.0, 2.0, -2.0])
    zeros = np.zeros_like(u_h)
    rows = input_arrows(np.arange(7.0), zeros, zeros, u_h, 2.0, 0.4, every=2)
    assert rows[:, 0].tolist() == [0.0, 2.0, 4.0, 6.0]
    assert rows[:, 3].tolist() == [0.4, -0.2, 0.2, -0.4]
    with pytest.raises(ValueError, match="every"):
        input_arrows([0.0], [0.0], [0.0], [1.0], 2.0, 0.3, every=0)
    with pytest.raises(ValueError, match="u_h_max"):
        input_arrows([0.0], [0.0], [0.0], [1.0], 0.0, 0.3)


def potential(px, py, goal, centre, r_o):
    """phi = q_g ln(1/d_g) + q_j ln(1/d_j), q_g = -1, q_j = r_o/(r_o + D) (Eq. 3, 4)."""
    charge = r_o / (r_o + math.hypot(centre[0] - goal[0], centre[1] - goal[1]))
    d_g = math.hypot(px - goal[0], py - goal[1])
    d_c = math.hypot(px - centre[0], py - centre[1])
    return math.log(d_g) - charge * math.log(d_c)


@pytest.mark.parametrize("goal", [(4.0, 1.0), (0.5, 4.5), (2.6, -0.4)])
def test_streamlines_follow_minus_grad_phi_by_finite_differences(goal):
    centre, r_o, bounds = (2.0, 2.0), 0.4, (0.0, 5.0, -1.0, 5.0)
    lines = streamlines(goal, centre, r_o, bounds, n_lines=12)
    assert len(lines) == 12
    h = 1e-6
    checked = 0
    for line in lines:
        end = line[-1]
        assert math.hypot(end[0] - goal[0], end[1] - goal[1]) < 0.05  # every line ends at g
        for a, b in zip(line[1:-2:7], line[2:-1:7], strict=True):
            mx, my = 0.5 * (a + b)
            gx = potential(mx + h, my, goal, centre, r_o) - potential(mx - h, my, goal, centre, r_o)
            gy = potential(mx, my + h, goal, centre, r_o) - potential(mx, my - h, goal, centre, r_o)
            fx, fy = -gx / (2 * h), -gy / (2 * h)
            sx, sy = b - a
            cosine = (fx * sx + fy * sy) / (math.hypot(fx, fy) * math.hypot(sx, sy))
            assert cosine > 0.999
            checked += 1
        inside = np.hypot(line[:, 0] - centre[0], line[:, 1] - centre[1]) < r_o - 1e-9
        assert inside.sum() <= 1  # only a line's first point, coming from the source
    assert checked > 100


def test_dash_segments_and_stride():
    segments = dash_segments((0.0, 0.0), (1.0, 0.0), 0.1)
    assert len(segments) == 5
    assert segments[0] == ((0.0, 0.0), (0.1, 0.0))
    assert segments[-1][0][0] == pytest.approx(0.8)
    assert dash_segments((1.0, 1.0), (1.0, 1.0), 0.1) == []
    assert arrow_stride(0.12, 0.3, 0.05) == 8
    assert arrow_stride(0.001, 0.3, 0.05) == 1
    with pytest.raises(ValueError, match="dash"):
        dash_segments((0.0, 0.0), (1.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="spacing"):
        arrow_stride(-1.0, 0.3, 0.05)


def test_rollout_without_matplotlib_writes_the_final_frame(tmp_path, monkeypatch):
    rollout = load_script("rollout")
    monkeypatch.setattr("shared_env.cli.rollout.has_figures_extra", lambda: False)
    argv = ["--scenario", "paper-room", "--operator", "idle", "--episodes", "1"]
    argv += ["--config", '{"max_steps": 20}', "--out", str(tmp_path)]
    assert rollout.main(argv) == 0
    frame = pygame.image.load(str(tmp_path / "episode0_final_frame.png"))
    assert frame.get_size() == (FRAME_WIDTH, FRAME_HEIGHT)
    assert not list(tmp_path.glob("*.svg"))
