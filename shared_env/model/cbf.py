"""A control-barrier-function (CBF) safety filter for the constant-speed unicycle, in closed form.

The plant is Eq. (1) of Ton, Kan & Mehta (2017) with v fixed, so omega is the only input. A
barrier on the robot's position alone has relative degree 2 in omega (omega only reaches
p'' ), so the barrier is put on a look-ahead point a distance ``l`` ahead of the robot::

    p_l = p + l e,      e = (cos theta, sin theta),   e_perp = (-sin theta, cos theta)
    p_l' = v e + l omega e_perp

For obstacle j (centre c_j, radius r_o,j with the robot radius added) the barrier is::

    h_j = |p_l - c_j|^2 - rho_j^2,      rho_j = r_o,j + l + margin

h_j >= 0 implies |p - c_j| >= |p_l - c_j| - l >= r_o,j + margin, so keeping every h_j >= 0 keeps
the robot itself clear. Its derivative is affine in omega (relative degree 1)::

    h_j' = a_j + b_j omega,     a_j = 2 v (p_l - c_j) . e,     b_j = 2 l (p_l - c_j) . e_perp

and the CBF condition with the linear class-K function kappa h (``gain`` kappa, 1/s) is::

    a_j + b_j omega + kappa h_j >= 0

Each condition is a half-line of omega: omega >= -(a_j + kappa h_j)/b_j when b_j > 0, omega <=
the same bound when b_j < 0, and either every omega (a_j + kappa h_j >= 0) or none when b_j = 0
(heading exactly at or away from the centre). With a finite rate limit omega_max the interval
[-omega_max, omega_max] is intersected as well. With one scalar input the filter's QP::

    min_omega (omega - u_h)^2
    s.t.  a_j + b_j omega + kappa h_j >= 0  for every obstacle j,   |omega| <= omega_max

has the closed form: intersect the intervals into [lo, hi] and clip u_h into it.

When [lo, hi] is empty no command meets every condition; the filter then says so (infeasible)
and applies one of the explicit fallbacks below, each reported as a fallback step:

* ``FALLBACK_NEAREST``: keep only the condition of the most critical obstacle (smallest h_j) and
  the rate limit; if even that is empty, turn at the rate limit to the side the condition asks.
* ``FALLBACK_OPERATOR``: apply the operator's u_h unchanged (no safety action; counted).
* ``FALLBACK_TURN``: turn at ``fallback_rate`` (capped by omega_max) to the side that increases
  the most critical obstacle's h_j (counter-clockwise when b_j = 0).

The condition is the continuous-time one; the kernel holds omega over dt, so h_j can dip below
0 by O(dt^2) per step: ``margin`` absorbs it.
"""

from __future__ import annotations

import math

from shared_env.sim.jit import jit

#: Fallback rules (see the module docstring).
FALLBACK_NEAREST = 0
FALLBACK_OPERATOR = 1
FALLBACK_TURN = 2
FALLBACK_NAMES = ("nearest", "operator", "turn")

#: |b_j| below this (m^2/s per rad/s) counts as b_j = 0: omega cannot change h_j'.
B_FLOOR = 1e-12

#: Obstacle row columns used here (the layout of :mod:`shared_env.model.allocation`).
_OB_X = 0
_OB_Y = 1
_OB_RO = 2


@jit
def barrier_terms(
    px: float,
    py: float,
    theta: float,
    v: float,
    cx: float,
    cy: float,
    r_o: float,
    lookahead: float,
    margin: float,
):
    """(h, a, b) of the look-ahead barrier for one obstacle: h' = a + b omega (module doc)."""
    return _barrier(px, py, math.cos(theta), math.sin(theta), v, cx, cy, r_o, lookahead, margin)


@jit
def _barrier(px, py, ex, ey, v, cx, cy, r_o, lookahead, margin):
    """:func:`barrier_terms` with the heading given as its unit vector (ex, ey)."""
    rx = px + lookahead * ex - cx
    ry = py + lookahead * ey - cy
    rho = r_o + lookahead + margin
    h = rx * rx + ry * ry - rho * rho
    a = 2.0 * v * (rx * ex + ry * ey)
    b = 2.0 * lookahead * (-rx * ey + ry * ex)
    return h, a, b


@jit
def constraint_interval(h: float, a: float, b: float, gain: float):
    """The omega half-line where a + b omega + gain h >= 0, as (lo, hi) (lo > hi if empty)."""
    slack = a + gain * h
    if abs(b) < B_FLOOR:
        if slack >= 0.0:
            return -math.inf, math.inf
        return math.inf, -math.inf
    bound = -slack / b
    if b > 0.0:
        return bound, math.inf
    return -math.inf, bound


@jit
def safe_rate(
    px: float,
    py: float,
    theta: float,
    v: float,
    u_h: float,
    obstacles,
    n_obstacles: int,
    lookahead: float,
    gain: float,
    margin: float,
    omega_max: float,
    fallback: int,
    fallback_rate: float,
):
    """The CBF filter's rate: u_h clipped into the intersection of the conditions (module doc).

    Args:
        px, py, theta, v: the measured pose and the forward speed.
        u_h: the operator's rate (rad/s).
        obstacles: array (n_max, >= 3) of obstacle rows (x, y, r_o, ...).
        n_obstacles: number of valid rows.
        lookahead: l (m), > 0.
        gain: kappa (1/s) of the class-K function kappa h, > 0.
        margin: extra clearance (m) added to every rho_j.
        omega_max: rate limit (rad/s; inf for none).
        fallback: FALLBACK_* rule used when no rate meets every condition.
        fallback_rate: turn rate (rad/s) of FALLBACK_TURN.

    Returns:
        ``(omega, feasible, fallback_used, binding)``: the rate, whether every condition could be
        met, whether a fallback rule produced it, and the obstacle whose condition moved u_h
        (the most critical one on a fallback; -1 when u_h passed unchanged).
    """
    lo = -omega_max
    hi = omega_max
    lo_j = -1
    hi_j = -1
    critical = -1
    critical_h = math.inf
    ex = math.cos(theta)
    ey = math.sin(theta)
    for j in range(n_obstacles):
        h, a, b = _barrier(
            px,
            py,
            ex,
            ey,
            v,
            obstacles[j, _OB_X],
            obstacles[j, _OB_Y],
            obstacles[j, _OB_RO],
            lookahead,
            margin,
        )
        if h < critical_h:
            critical_h = h
            critical = j
        c_lo, c_hi = constraint_interval(h, a, b, gain)
        if c_lo > lo:
            lo = c_lo
            lo_j = j
        if c_hi < hi:
            hi = c_hi
            hi_j = j
    if lo <= hi:
        omega = min(hi, max(lo, u_h))
        binding = -1
        if omega > u_h:
            binding = lo_j
        elif omega < u_h:
            binding = hi_j
        return omega, True, False, binding

    if fallback == FALLBACK_OPERATOR:
        return u_h, False, True, critical
    h, a, b = barrier_terms(
        px,
        py,
        theta,
        v,
        obstacles[critical, _OB_X],
        obstacles[critical, _OB_Y],
        obstacles[critical, _OB_RO],
        lookahead,
        margin,
    )
    side = 1.0 if b >= 0.0 else -1.0
    if fallback == FALLBACK_TURN:
        return side * min(fallback_rate, omega_max), False, True, critical
    c_lo, c_hi = constraint_interval(h, a, b, gain)
    n_lo = max(c_lo, -omega_max)
    n_hi = min(c_hi, omega_max)
    if n_lo <= n_hi:
        return min(n_hi, max(n_lo, u_h)), False, True, critical
    return side * min(fallback_rate, omega_max), False, True, critical
