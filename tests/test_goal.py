"""The goal point of Sec. 3.3: polynomial extrapolation kept in the safe set M_s."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from shared_env.model.goal import MAX_DEGREE, extrapolate, goal_point


def ring(points, m):
    """A full ring buffer of m slots holding the given (x, y, t) rows, newest last."""
    history = np.zeros((m, 3))
    head = 0
    for row in points:
        history[head] = row
        head = (head + 1) % m
    return history, min(len(points), m), head


def work():
    return np.zeros((2, MAX_DEGREE + 1, MAX_DEGREE + 2))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 3),
    st.integers(4, 12),
    st.lists(st.floats(-1, 1), min_size=8, max_size=8),
    st.floats(0.1, 5.0),
    st.integers(0, 7),
)
def test_extrapolation_matches_numpy_polyfit(degree, count, coefficients, horizon, wrap):
    m = 12
    times = 0.05 * np.arange(count + wrap)
    cx, cy = np.array(coefficients[:4]), np.array(coefficients[4:])
    xs, ys = np.polyval(cx, times), np.polyval(cy, times)
    history, n, head = ring(np.column_stack([xs, ys, times]), m)
    n = min(n, count)
    x, y, ok = extrapolate(history, n, head, degree, horizon, work())
    assert ok
    t_used = times[-n:]
    deg = min(degree, n - 1)
    fit_x = np.polyfit(t_used - t_used[-1], xs[-n:], deg)
    fit_y = np.polyfit(t_used - t_used[-1], ys[-n:], deg)
    assert abs(x - np.polyval(fit_x, horizon)) < 1e-6 * (1 + abs(x))
    assert abs(y - np.polyval(fit_y, horizon)) < 1e-6 * (1 + abs(y))


def test_short_history_is_reported():
    history, n, head = ring([(0.0, 0.0, 0.0)], 10)
    assert not extrapolate(history, n, head, 1, 1.0, work())[2]


def test_straight_motion_puts_the_goal_ahead_on_the_line():
    points = [(0.3 * k * 0.05, 0.0, k * 0.05) for k in range(10)]
    history, n, head = ring(points, 10)
    obstacles = np.zeros((1, 5))
    gx, gy = goal_point(0.135, 0.0, 0.0, 0.3, history, n, head, 1, 6.0, obstacles, 0, work(), 0.5)
    assert math.isclose(gx, 0.135 + 0.3 * 6.0, rel_tol=1e-9) and abs(gy) < 1e-9


def test_fallback_uses_the_heading():
    history, n, head = ring([(1.0, 1.0, 0.0)], 10)
    obstacles = np.zeros((1, 5))
    gx, gy = goal_point(
        1.0, 1.0, math.pi / 2, 0.3, history, n, head, 1, 5.0, obstacles, 0, work(), 0.5
    )
    assert math.isclose(gx, 1.0, abs_tol=1e-12) and math.isclose(gy, 2.5)


@settings(max_examples=150, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.05, 0.6),
    st.lists(
        st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.1, 0.5)),
        min_size=1,
        max_size=6,
    ),
    st.floats(0.5, 8.0),
    st.floats(0.0, 1.0),
)
def test_goal_point_always_lies_in_the_safe_set(heading, v, discs, horizon, clearance):
    """Whatever the obstacles, the goal ends outside every hysteresis disc, d >= r_h + clearance."""
    obstacles = np.array([[x, y, r, r + 0.5, r + 0.7] for x, y, r in discs])
    points = [
        (v * k * 0.05 * math.cos(heading), v * k * 0.05 * math.sin(heading), k * 0.05)
        for k in range(10)
    ]
    history, n, head = ring(points, 10)
    px, py, _ = points[-1]
    gx, gy = goal_point(
        px,
        py,
        heading,
        v,
        history,
        n,
        head,
        1,
        horizon,
        obstacles,
        len(obstacles),
        work(),
        clearance,
    )
    for x, y, _, _, r_h in obstacles:
        assert math.hypot(gx - x, gy - y) >= r_h + clearance
    # The goal keeps the operator's direction of travel, as seen from the robot.
    direction = math.atan2(gy - py, gx - px)
    assert abs(math.remainder(direction - heading, 2 * math.pi)) < 1e-6
