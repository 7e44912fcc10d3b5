"""The harmonic field (Eq. 3-5, 8) against independent computations."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from shared_env.model.field import (
    desired_heading,
    field_and_jacobian,
    goal_charge,
    heading_from_field,
    heading_rate,
    obstacle_charge,
    saddle_point,
    wrap_angle,
)

coord = st.floats(-3.0, 3.0)
radius = st.floats(0.1, 0.8)


def potential(p, g, c, r_o):
    """phi_j of Eq. (3) with q_g = -1 and q_j of Eq. (4), written out independently."""
    q_j = r_o / (r_o + math.dist(c, g))
    return -1.0 * math.log(1.0 / math.dist(p, g)) + q_j * math.log(1.0 / math.dist(p, c))


def well_posed(p, g, c, r_o):
    return math.dist(p, g) > 0.3 and math.dist(p, c) > 0.3 and math.dist(g, c) > r_o + 0.1


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord, radius)
def test_field_is_minus_gradient_of_potential(px, py, gx, gy, cx, cy, r_o):
    p, g, c = (px, py), (gx, gy), (cx, cy)
    assume(well_posed(p, g, c, r_o))
    h = 1e-6
    grad_x = (potential((px + h, py), g, c, r_o) - potential((px - h, py), g, c, r_o)) / (2 * h)
    grad_y = (potential((px, py + h), g, c, r_o) - potential((px, py - h), g, c, r_o)) / (2 * h)
    fx, fy, *_ = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    scale = max(1.0, math.hypot(fx, fy))
    assert abs(fx + grad_x) < 1e-5 * scale
    assert abs(fy + grad_y) < 1e-5 * scale


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord, radius)
def test_jacobian_matches_finite_differences(px, py, gx, gy, cx, cy, r_o):
    assume(well_posed((px, py), (gx, gy), (cx, cy), r_o))
    h = 1e-6
    _, _, jxx, jxy, jyy = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    fxp, fyp, *_ = field_and_jacobian(px + h, py, gx, gy, cx, cy, r_o)
    fxm, fym, *_ = field_and_jacobian(px - h, py, gx, gy, cx, cy, r_o)
    fxq, fyq, *_ = field_and_jacobian(px, py + h, gx, gy, cx, cy, r_o)
    fxr, fyr, *_ = field_and_jacobian(px, py - h, gx, gy, cx, cy, r_o)
    scale = max(1.0, abs(jxx), abs(jxy), abs(jyy))
    assert abs((fxp - fxm) / (2 * h) - jxx) < 1e-4 * scale
    assert abs((fyp - fym) / (2 * h) - jxy) < 1e-4 * scale
    assert abs((fxq - fxr) / (2 * h) - jxy) < 1e-4 * scale
    assert abs((fyq - fyr) / (2 * h) - jyy) < 1e-4 * scale


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord, radius)
def test_heading_gradient_matches_finite_differences(px, py, gx, gy, cx, cy, r_o):
    assume(well_posed((px, py), (gx, gy), (cx, cy), r_o))
    fx, fy, jxx, jxy, jyy = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    assume(math.hypot(fx, fy) > 1e-2)
    _, dtheta_dx, dtheta_dy = heading_from_field(fx, fy, jxx, jxy, jyy)
    h = 1e-6

    def theta(x, y):
        return desired_heading(x, y, gx, gy, cx, cy, r_o)

    fd_x = wrap_angle(theta(px + h, py) - theta(px - h, py)) / (2 * h)
    fd_y = wrap_angle(theta(px, py + h) - theta(px, py - h)) / (2 * h)
    scale = max(1.0, abs(dtheta_dx), abs(dtheta_dy))
    assert abs(fd_x - dtheta_dx) < 1e-4 * scale
    assert abs(fd_y - dtheta_dy) < 1e-4 * scale


@settings(max_examples=100, deadline=None)
@given(coord, coord, st.floats(-math.pi, math.pi), st.floats(0.05, 1.0))
def test_heading_rate_is_time_derivative_along_motion(px, py, theta, v):
    """Eq. (8): theta_d_dot = grad theta_d . p_dot, checked by differencing theta_d(p(t))."""
    gx, gy, cx, cy, r_o = 4.0, 0.5, 1.5, 0.2, 0.37
    assume(well_posed((px, py), (gx, gy), (cx, cy), r_o))
    fx, fy, jxx, jxy, jyy = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    assume(math.hypot(fx, fy) > 1e-2)
    _, dx, dy = heading_from_field(fx, fy, jxx, jxy, jyy)
    rate = heading_rate(dx, dy, v, theta)
    h = 1e-6
    ahead = desired_heading(
        px + v * h * math.cos(theta), py + v * h * math.sin(theta), gx, gy, cx, cy, r_o
    )
    behind = desired_heading(
        px - v * h * math.cos(theta), py - v * h * math.sin(theta), gx, gy, cx, cy, r_o
    )
    assert abs(wrap_angle(ahead - behind) / (2 * h) - rate) < 1e-4 * max(1.0, abs(rate))


@settings(max_examples=100, deadline=None)
@given(coord, coord, st.floats(0.6, 5.0), st.floats(-math.pi, math.pi), radius)
def test_saddle_lies_on_the_boundary_on_the_singular_line(cx, cy, goal_distance, direction, r_o):
    """With q_j of Eq. (4) the field vanishes exactly at d = r_o on the far side from the goal."""
    assume(goal_distance > r_o + 0.1)
    gx = cx + goal_distance * math.cos(direction)
    gy = cy + goal_distance * math.sin(direction)
    sx, sy = saddle_point(gx, gy, cx, cy, r_o)
    assert math.isclose(math.dist((sx, sy), (cx, cy)), r_o, rel_tol=1e-12)
    # The saddle is on the line through g and c, beyond c as seen from g.
    assert math.isclose(math.dist((sx, sy), (gx, gy)), goal_distance + r_o, rel_tol=1e-12)
    fx, fy, *_ = field_and_jacobian(sx, sy, gx, gy, cx, cy, r_o)
    assert math.hypot(fx, fy) < 1e-9 / r_o
    # Away from the saddle the field is non-zero on the line just outside the boundary.
    ox, oy = cx + 1.2 * (sx - cx), cy + 1.2 * (sy - cy)
    fx, fy, *_ = field_and_jacobian(ox, oy, gx, gy, cx, cy, r_o)
    assert math.hypot(fx, fy) > 1e-6


@settings(max_examples=100, deadline=None)
@given(st.floats(0.6, 5.0), st.floats(-math.pi, math.pi), radius)
def test_field_never_points_into_the_obstacle(goal_distance, angle, r_o):
    """On the boundary F . n >= 0: field lines never enter the obstacle (0 only at the saddle)."""
    assume(goal_distance > r_o + 0.05)
    cx, cy, gx, gy = 0.0, 0.0, -goal_distance, 0.0
    px, py = r_o * math.cos(angle), r_o * math.sin(angle)
    fx, fy, *_ = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    normal = fx * math.cos(angle) + fy * math.sin(angle)
    assert normal >= -1e-12


def test_charge_of_eq_4():
    assert obstacle_charge(0.37, 1.63) == 0.37 / 2.0
    # D_j from the centre and the goal: a 3-4-5 triangle
    assert goal_charge(0.5, 4.0, 1.0, 1.0, -3.0) == 0.5 / 5.5


@given(st.floats(-100.0, 100.0))
def test_wrap_angle_range_and_equivalence(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    assert abs(math.sin(wrapped) - math.sin(angle)) < 1e-9
    assert abs(math.cos(wrapped) - math.cos(angle)) < 1e-9


def test_wrap_angle_boundaries():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == math.pi
    assert np.isclose(wrap_angle(2 * math.pi), 0.0)
