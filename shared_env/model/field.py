"""Harmonic potential field of one obstacle and a goal point (Ton, Kan & Mehta 2017, Sec. 3.1).

The field of obstacle ``j`` is the potential of a unit sink at the goal point ``g`` and a source
of charge ``q_j`` at the obstacle centre ``c`` (Eq. 3, 4)::

    phi_j = q_g ln(1/d_g) + q_j ln(1/d_j),   q_g = -1,   q_j = r_o / (r_o + D_j),   D_j = |c - g|

so the desired direction of travel is (Eq. 5)::

    F = -grad phi = (g - p)/|g - p|^2 + q_j (p - c)/|p - c|^2,   theta_d = atan2(F_y, F_x)

With this charge the field's saddle (its unstable equilibrium) lies exactly on the obstacle
boundary, on the far side from the goal, on the singular line through g and c; everywhere else on
the boundary the field points outward, so field lines never enter the obstacle.

The Jacobian of F is available in closed form::

    J = -(I |r_g|^2 - 2 r_g r_g^T)/|r_g|^4 + q_j (I |r_c|^2 - 2 r_c r_c^T)/|r_c|^4,
    r_g = p - g,  r_c = p - c

which gives the analytic heading gradient and the feed-forward term of Eq. (8)::

    grad theta_d = (F_x grad F_y - F_y grad F_x) / |F|^2,   theta_d_dot = grad theta_d . p_dot

All functions are scalar and compiled by :mod:`shared_env.sim.jit`; they are shared by the step
kernel, the filters and the renderer.
"""

from __future__ import annotations

import math

from shared_env.sim.jit import jit

#: Below this |F|^2 the heading is undefined (the saddle or a charge); theta_d_dot is set to 0.
FIELD_FLOOR = 1e-18


@jit
def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi] (the convention of Eq. 5 and Eq. 6)."""
    if -math.pi < angle <= math.pi:
        return angle
    wrapped = (angle + math.pi) % (2.0 * math.pi)
    if wrapped == 0.0:
        return math.pi
    return wrapped - math.pi


@jit
def sgn(value: float) -> float:
    """Sign function with sgn(0) = 0, as used throughout Eq. (12)-(25)."""
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


@jit
def obstacle_charge(r_o: float, goal_distance: float) -> float:
    """Source charge q_j = r_o / (r_o + D_j) of Eq. (4)."""
    return r_o / (r_o + goal_distance)


@jit
def goal_charge(r_o: float, cx: float, cy: float, gx: float, gy: float) -> float:
    """q_j of Eq. (4) for the obstacle of radius r_o centred at c and the goal g: D_j = |c - g|."""
    return obstacle_charge(r_o, math.hypot(cx - gx, cy - gy))


@jit
def sink_terms(px: float, py: float, gx: float, gy: float):
    """Contribution of the unit sink at the goal to F and its Jacobian (Eq. 3, 5).

    Returns ``(F_x, F_y, J_xx, J_xy, J_yy)`` of ``F_g = -r_g/|r_g|^2`` with ``r_g = p - g``;
    the Jacobian of a gradient field is symmetric, so ``J_yx = J_xy``.
    """
    rx = px - gx
    ry = py - gy
    r2 = rx * rx + ry * ry
    r4 = r2 * r2
    fx = -rx / r2
    fy = -ry / r2
    jxx = -(r2 - 2.0 * rx * rx) / r4
    jxy = 2.0 * rx * ry / r4
    jyy = -(r2 - 2.0 * ry * ry) / r4
    return fx, fy, jxx, jxy, jyy


@jit
def source_terms(px: float, py: float, cx: float, cy: float, charge: float):
    """Contribution of a source of charge q at the obstacle centre to F and its Jacobian.

    Returns ``(F_x, F_y, J_xx, J_xy, J_yy)`` of ``F_c = q r_c/|r_c|^2`` with ``r_c = p - c``.
    """
    rx = px - cx
    ry = py - cy
    r2 = rx * rx + ry * ry
    r4 = r2 * r2
    fx = charge * rx / r2
    fy = charge * ry / r2
    jxx = charge * (r2 - 2.0 * rx * rx) / r4
    jxy = -charge * 2.0 * rx * ry / r4
    jyy = charge * (r2 - 2.0 * ry * ry) / r4
    return fx, fy, jxx, jxy, jyy


@jit
def field_and_jacobian(
    px: float, py: float, gx: float, gy: float, cx: float, cy: float, r_o: float
):
    """F = -grad phi_j and its Jacobian for one obstacle of radius r_o and a goal (Eq. 3-5)."""
    charge = goal_charge(r_o, cx, cy, gx, gy)
    fx, fy, jxx, jxy, jyy = sink_terms(px, py, gx, gy)
    sx, sy, sxx, sxy, syy = source_terms(px, py, cx, cy, charge)
    return fx + sx, fy + sy, jxx + sxx, jxy + sxy, jyy + syy


@jit
def heading_from_field(fx: float, fy: float, jxx: float, jxy: float, jyy: float):
    """theta_d (Eq. 5) and its analytic gradient (d theta_d/dx, d theta_d/dy) from F and J.

    grad theta_d = (F_x grad F_y - F_y grad F_x) / |F|^2. Where |F| vanishes (the saddle) the
    heading is undefined; the gradient is then returned as zero.
    """
    theta_d = math.atan2(fy, fx)
    norm2 = fx * fx + fy * fy
    if norm2 < FIELD_FLOOR:
        return theta_d, 0.0, 0.0
    dtheta_dx = (fx * jxy - fy * jxx) / norm2
    dtheta_dy = (fx * jyy - fy * jxy) / norm2
    return theta_d, dtheta_dx, dtheta_dy


@jit
def desired_heading(px: float, py: float, gx: float, gy: float, cx: float, cy: float, r_o: float):
    """theta_d of one obstacle's field at p (Eq. 5)."""
    fx, fy, _, _, _ = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
    return math.atan2(fy, fx)


@jit
def heading_rate(dtheta_dx: float, dtheta_dy: float, v: float, theta: float) -> float:
    """theta_d_dot = grad theta_d . p_dot with p_dot = v (cos theta, sin theta)   (Eq. 8)."""
    return heading_rate_cs(dtheta_dx, dtheta_dy, v, math.cos(theta), math.sin(theta))


@jit
def heading_rate_cs(dtheta_dx: float, dtheta_dy: float, v: float, cos_t: float, sin_t: float):
    """:func:`heading_rate` given cos and sin of the heading (Eq. 8)."""
    return v * (dtheta_dx * cos_t + dtheta_dy * sin_t)


@jit
def saddle_point(gx: float, gy: float, cx: float, cy: float, r_o: float):
    """The field's unstable equilibrium: on the obstacle boundary, on the far side from the goal."""
    dx = cx - gx
    dy = cy - gy
    dist = math.hypot(dx, dy)
    return cx + r_o * dx / dist, cy + r_o * dy / dist
