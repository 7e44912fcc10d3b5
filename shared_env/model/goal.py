"""Goal point of the harmonic field by polynomial extrapolation (Ton, Kan & Mehta 2017, Sec. 3.3).

The controller keeps the robot's last m measured positions p_k (with their times). When the robot
enters an obstacle's danger set, a polynomial of low degree in time is fitted to x(t) and y(t) by
least squares and evaluated ``horizon`` seconds ahead: the point the operator was heading for.
The sink of the field (Eq. 3) is placed there, which keeps the avoidance manoeuvre close to the
operator's intended path.

The paper requires the goal point to lie in the safe set M_s (outside every hysteresis disc).
:func:`goal_point` keeps the direction of the extrapolated point as seen from the robot and moves
it outward along that ray past every hysteresis disc that contains it. Because the ray leaves each
disc once and never re-enters it, the search ends after at most one exit per obstacle; the loop
is bounded by that count, so no input can keep it running.

The paper asks only for g in M_s. A goal on the boundary of M_h is where a robot tracking the
field leaves M_h, so it would arrive at the sink while the field is still on, and theta_d_dot
grows like v/|p - g| there (Eq. 8). The goal is therefore kept ``clearance`` (config
``controller.goal_clearance``, 0.5 m by default) outside every hysteresis disc.

Fallback: with fewer than two stored positions, or an extrapolated point that coincides with the
robot, the goal is placed ``v * horizon`` ahead along the current heading.
"""

from __future__ import annotations

import math

from shared_env.model.allocation import OB_RH, OB_X, OB_Y
from shared_env.sim.jit import jit

#: Highest polynomial degree accepted for the extrapolation.
MAX_DEGREE = 3
#: Distance added past a hysteresis boundary so the goal is strictly inside M_s.
GOAL_MARGIN = 1e-6


@jit
def _solve_augmented(augmented, size: int) -> None:
    """Solve A x = b in place for the augmented matrix [A | b] (size x size+1); x replaces b.

    Gaussian elimination with partial pivoting.
    """
    rhs = size
    for col in range(size):
        pivot = col
        for row in range(col + 1, size):
            if abs(augmented[row, col]) > abs(augmented[pivot, col]):
                pivot = row
        if pivot != col:
            for k in range(size + 1):
                tmp = augmented[col, k]
                augmented[col, k] = augmented[pivot, k]
                augmented[pivot, k] = tmp
        diag = augmented[col, col]
        for row in range(col + 1, size):
            factor = augmented[row, col] / diag
            for k in range(col, size + 1):
                augmented[row, k] -= factor * augmented[col, k]
    for row in range(size - 1, -1, -1):
        acc = augmented[row, rhs]
        for k in range(row + 1, size):
            acc -= augmented[row, k] * augmented[k, rhs]
        augmented[row, rhs] = acc / augmented[row, row]


@jit
def extrapolate(history, count: int, head: int, degree: int, horizon: float, work):
    """Least-squares polynomial fit of the stored positions, evaluated ``horizon`` s ahead.

    Args:
        history: ring buffer (m, 3) of (x, y, t); the newest sample is at ``head - 1``.
        count: number of valid samples (<= m).
        head: next slot to be written.
        degree: polynomial degree; lowered to ``count - 1`` when the history is short.
        horizon: time after the newest sample at which the fit is evaluated.
        work: workspace of shape (2, MAX_DEGREE + 1, MAX_DEGREE + 2) (normal equations of x, y).

    Returns:
        ``(x, y, ok)``; ``ok`` is False when fewer than two samples exist.
    """
    size_m = history.shape[0]
    if count < 2:
        return math.nan, math.nan, False
    deg = min(degree, count - 1, MAX_DEGREE)
    newest = (head - 1) % size_m
    t_ref = history[newest, 2]
    # Time is scaled by the fitted window length for conditioning.
    oldest = (head - count) % size_m
    scale = t_ref - history[oldest, 2]
    if scale <= 0.0:
        return math.nan, math.nan, False
    size = deg + 1
    for axis in range(2):
        for i in range(size):
            for j in range(size + 1):
                work[axis, i, j] = 0.0
    for k in range(count):
        slot = (head - 1 - k) % size_m
        tau = (history[slot, 2] - t_ref) / scale
        power_i = 1.0
        for i in range(size):
            work[0, i, size] += power_i * history[slot, 0]
            work[1, i, size] += power_i * history[slot, 1]
            power_j = 1.0
            for j in range(size):
                work[0, i, j] += power_i * power_j
                power_j *= tau
            power_i *= tau
    for i in range(size):
        for j in range(size):
            work[1, i, j] = work[0, i, j]
    _solve_augmented(work[0], size)
    _solve_augmented(work[1], size)
    tau_eval = horizon / scale
    x = 0.0
    y = 0.0
    power = 1.0
    for i in range(size):
        x += work[0, i, size] * power
        y += work[1, i, size] * power
        power *= tau_eval
    return x, y, True


@jit
def push_into_safe_set(
    px: float, py: float, gx: float, gy: float, obstacles, n_obstacles: int, clearance: float
):
    """Move g outward along the ray from p through g until it lies ``clearance`` outside every
    r_h disc (d >= r_h + clearance; with clearance 0, just inside M_s)."""
    dx = gx - px
    dy = gy - py
    s = math.hypot(dx, dy)
    ux = dx / s
    uy = dy / s
    # s only grows and the ray leaves each disc once, so n_obstacles passes that move g and one
    # that confirms it suffice; the bound also ends the search when rounding (discs far larger
    # than GOAL_MARGIN) would keep g on a disc's boundary.
    for _ in range(n_obstacles + 1):
        moved = False
        for j in range(n_obstacles):
            cx = obstacles[j, OB_X]
            cy = obstacles[j, OB_Y]
            radius = obstacles[j, OB_RH] + clearance
            qx = px + s * ux - cx
            qy = py + s * uy - cy
            if qx * qx + qy * qy < radius * radius:
                # Larger root of |p + s u - c| = radius: where the ray leaves this disc.
                bx = px - cx
                by = py - cy
                half_b = bx * ux + by * uy
                disc = half_b * half_b - (bx * bx + by * by - radius * radius)
                s = -half_b + math.sqrt(max(disc, 0.0)) + GOAL_MARGIN
                moved = True
        if not moved:
            break
    return px + s * ux, py + s * uy


@jit
def goal_point(
    px: float,
    py: float,
    theta: float,
    v: float,
    history,
    count: int,
    head: int,
    degree: int,
    horizon: float,
    obstacles,
    n_obstacles: int,
    work,
    clearance: float,
):
    """The goal point of Sec. 3.3: extrapolated from the stored positions and kept in M_s.

    ``work`` is the workspace of :func:`extrapolate`; the goal ends at least ``clearance``
    outside every hysteresis disc (see the module docstring).
    """
    gx, gy, ok = extrapolate(history, count, head, degree, horizon, work)
    reach = max(v * horizon, 1e-3)
    if not ok or math.hypot(gx - px, gy - py) < 1e-3 * reach:
        gx = px + reach * math.cos(theta)
        gy = py + reach * math.sin(theta)
    return push_into_safe_set(px, py, gx, gy, obstacles, n_obstacles, clearance)
